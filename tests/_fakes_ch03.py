"""Small stand-ins for the basic model and the RHO, used by the chapter-3/6 plumbing tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


class FakeBasicModel(nn.Module):
    """A frozen linear map 259 -> [v_f, d_f] with the basic model's ``predict`` interface."""

    def __init__(self) -> None:
        super().__init__()
        with torch.random.fork_rng(devices=[]):  # fixed weights, like a loaded checkpoint
            torch.manual_seed(1234)
            self.lin = nn.Linear(259, 2)
        with torch.no_grad():
            self.lin.weight.mul_(0.01)
            self.lin.bias.copy_(torch.tensor([10.0, 4.0]))
        self.eval()
        self.requires_grad_(False)

    def predict(self, obs):
        o = torch.as_tensor(np.asarray(obs, np.float32)).reshape(-1, 259)
        with torch.inference_mode():
            out = self.lin(o).numpy()
        return out[0] if np.ndim(obs) == 1 else out


@dataclass
class FakePlan:
    """A plan with the fields :class:`selfevo_lite.mixing.PlanLike` asks for."""

    controls: np.ndarray
    fallback: bool = False
    status: str = "fake"
    solver_status: str = "fake"
    solve_time_ms: float = 0.0
    detour_m: float = 0.0
    states: np.ndarray | None = None  # the fake predicts no states: the recorder rolls the controls out


@dataclass
class FakePlannerCfg:
    recheck: bool = False


class PlannerFakeBase:
    """The parts of :class:`selfevo_lite.mixing.PlannerLike` a test planner does not care about: open loop
    (``cfg.recheck`` off), no state between episodes. Subclasses define ``solve``."""

    cfg = FakePlannerCfg()

    def reset(self) -> None:
        """No state to forget between episodes."""

    def plan_still_safe(self, scene, controls) -> bool:
        return True


class FakePlanner(PlannerFakeBase):
    """'RHO' that keeps speed v_f and steers proportionally towards the target lateral y (no optimisation);
    a :class:`selfevo_lite.mixing.PlannerLike` (open loop: ``cfg.recheck`` off)."""

    def __init__(self, n_p: int = 20) -> None:
        self.n_p = n_p
        self.cfg = FakePlannerCfg()
        self.calls = []

    def solve(self, scene, v_f, d_f):
        self.calls.append((float(v_f), float(d_f)))
        e = scene.ego
        delta = float(np.clip(0.05 * (d_f - e.y) - 0.5 * e.heading, -0.3, 0.3))
        return FakePlan(np.tile([float(v_f), delta], (self.n_p, 1)))
