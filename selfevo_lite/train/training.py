"""Chapter 6: resumable SAC training of the learned methods (paper section VI.A).

Commands (``python -m selfevo_lite <cmd> --help`` for options; ``train`` and ``train-all`` read their command
lines in :mod:`selfevo_lite.train.training_cli`, ``train-status`` in :mod:`selfevo_lite.train.train_status`):

* ``train --method {rl,rl_rho,proposed} --steps N --seed S [--resume] [--preset {default,fast}]`` — SB3 SAC
  on the method's env (:func:`selfevo_lite.agents.make_env`), periodic deterministic evaluation,
  checkpoints, final policy; ``--preset`` picks a :data:`~selfevo_lite.train_config.PRESETS` entry;
* ``train-all [--preset ...]`` — every (method, seed) run of the book in sequence, in stages, resuming what exists;
* ``train-status`` — where each run stands, read from its checkpoint.

Steps and seeds: see :mod:`selfevo_lite.train_config`. The CSVs also log the simulated time.

**Files** of run (method, S):

| path | what |
|---|---|
| ``data/runs/<method>/<S>/learning_curve.csv`` | step, sim time, wall time, evaluation return mean/std, collision/success rate, speed, λ, η |
| ``data/runs/<method>/<S>/train_episodes.csv`` | one row per training episode (return, length, λ, η, n, fallback, crash) |
| ``data/runs/<method>/<S>/policy.pt`` + ``.json`` | the SAC actor's state_dict + architecture (:class:`~selfevo_lite.agents.ExportedPolicy`) |
| ``data/runs/<method>/<S>/run.json`` | config, command, provenance, timing (decisions/s, wall time per segment) |
| ``runs_local/<method>/<S>/ckpt/`` (git-ignored; ``$SELFEVO_CKPT`` if set) | SB3 zip (weights + optimiser states + counters), replay buffer, RNG states |

Resume restores the step count, the replay buffer, the optimiser states, every RNG (torch, numpy,
python, the action space) and the episode counter. Checkpoints are taken at the first episode end after
every ``checkpoint_every`` steps that is also the last decision of a rollout (with ``train_freq`` 2, the
fast preset, an episode may end on the first of a rollout's two decisions, and the next episode has then
begun), so the resumed run starts the very episode the uninterrupted run started next and reproduces its
updates exactly (tested with ``train_freq`` 1 and 2).
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import random
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.utils import set_random_seed
from tqdm.auto import tqdm

from selfevo_lite import agents, manifest, paths
from selfevo_lite.config import UserError, asdict, from_dict
from selfevo_lite.kinematics import DT_S
from selfevo_lite.method_setup import MethodSetup
from selfevo_lite.mixing import DECISION_KEY, Decision
from selfevo_lite.sim.env_config import EnvConfig
from selfevo_lite.study.evaluation import run_episode
from selfevo_lite.study.stats import nanmean, summarise
from selfevo_lite.train_config import TrainConfig, recorded_config, train_episode_seed

LOCAL_RUNS = Path(os.environ.get("SELFEVO_CKPT", paths.ROOT / "runs_local"))
"""Checkpoint root (git-ignored ``runs_local/`` by default; ``SELFEVO_CKPT`` moves it, e.g. outside a work
tree that is replaced)."""


# --------------------------------------------------------------------------------------------------
# wrappers used during training
# --------------------------------------------------------------------------------------------------
class SeededResets(gym.Wrapper):
    """Reset episode i with ``seed_fn(i)`` whatever seed the caller passes (makes resume exact)."""

    def __init__(self, env: gym.Env, seed_fn: Callable[[int], int]) -> None:
        super().__init__(env)
        self.seed_fn = seed_fn
        self.next_index = 0
        self.at_start = True

    def reset(self, *, seed=None, options=None):
        s = self.seed_fn(self.next_index)
        self.next_index += 1
        self.at_start = True  # no decision of this episode made yet (a checkpoint may be written)
        return self.env.reset(seed=s, options=options)

    def step(self, action):
        self.at_start = False
        return self.env.step(action)


class EpisodeStats(gym.Wrapper):
    """Accumulates one row per finished episode (return, decisions, sim steps, λ, η, n, fallbacks...)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rows: list[dict] = []
        self.steps = 0
        self._acc: dict[str, list] = {}

    def reset(self, **kw):
        self._acc = {"r": [], "lam": [], "eta": [], "n": [], "fb": [], "speed": []}
        return self.env.reset(**kw)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps += 1
        acc = self._acc
        acc["r"].append(float(r))
        acc["speed"].append(float(info.get("speed", math.nan)))
        dec: Decision | None = info.get(DECISION_KEY)
        if dec is not None:
            acc["lam"].append(dec.lam); acc["eta"].append(float(dec.eta)); acc["n"].append(float(dec.n))
            acc["fb"].append(float(dec.rho_fallback))
        if term or trunc:
            self.rows.append({
                "episode": len(self.rows), "end_step": self.steps, "return": sum(acc["r"]),
                "decisions": len(acc["r"]), "avg_speed": nanmean(acc["speed"]),
                "crashed": int(bool(info.get("crashed", False))), "arrived": int(bool(info.get("arrived", False))),
                "lambda_mean": nanmean(acc["lam"]), "eta_mean": nanmean(acc["eta"]), "n_mean": nanmean(acc["n"]),
                "fallback_rate": nanmean(acc["fb"]),
            })
        return obs, r, term, trunc, info



# --------------------------------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------------------------------
def run_dirs(method: str, seed: int, run_dir: str | Path | None = None,
             ckpt_dir: str | Path | None = None) -> tuple[Path, Path]:
    """(shipped run folder data/runs/<method>/<seed>, checkpoint folder runs_local/<method>/<seed>/ckpt)."""
    rd = Path(run_dir) if run_dir else paths.RUNS / method / str(int(seed))
    cd = Path(ckpt_dir) if ckpt_dir else LOCAL_RUNS / method / str(int(seed)) / "ckpt"
    return rd, cd


def run_decisions(run_json: str | Path) -> int | None:
    """Training decisions (``num_timesteps``) a shipped run's ``run.json`` records; ``None`` when the file is
    missing, unreadable or has no such number (the callers treat that as "no run")."""
    try:
        return int(json.loads(Path(run_json).read_text())["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _save_buffer(buf: Any, path: Path) -> None:
    """Write the filled part of an SB3 ReplayBuffer (np.savez, uncompressed)."""
    upto = buf.buffer_size if buf.full else buf.pos
    arrays = {k: getattr(buf, k)[:upto] for k in ("observations", "next_observations", "actions", "rewards",
                                                  "dones", "timeouts") if getattr(buf, k, None) is not None}
    np.savez(path, pos=np.array(buf.pos), full=np.array(buf.full), **arrays)


def _load_buffer(buf: Any, path: Path) -> None:
    """Fill an SB3 ReplayBuffer from :func:`_save_buffer`'s npz (no pickle); a damaged file is named."""
    try:
        z = np.load(path, allow_pickle=False)
        z.files  # noqa: B018 - a non-npz file fails here
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"{path}: unreadable replay buffer ({type(exc).__name__}: {exc}); expected the npz of "
                         "Trainer.save_checkpoint") from exc
    with z:
        upto = int(z["observations"].shape[0])
        if upto > buf.buffer_size:
            raise UserError(f"{path}: replay buffer holds {upto} transitions, more than buffer_size {buf.buffer_size}")
        for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            if k in z.files:
                getattr(buf, k)[:upto] = z[k]
        buf.pos = int(z["pos"])
        buf.full = bool(z["full"])


CKPT_FORMAT = 2
"""Version of the checkpoint layout written by :meth:`Trainer.save_checkpoint` (checked on resume)."""
CKPT_FILES = ("sac.pt", "buffer.npz", "rng.npz", "state.json")
#: the files of a run the book ships in data/runs/<method>/<seed>/ (written by :meth:`Trainer.write_shipped`)
SHIPPED_FILES = ("learning_curve.csv", "train_episodes.csv", "policy.pt", "policy.json", "run.json")


def read_checkpoint_state(ckpt_dir: str | Path) -> dict:
    """The JSON bookkeeping of a checkpoint (``state.json``); a missing or damaged file is named."""
    path = Path(ckpt_dir) / "state.json"
    try:
        state = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{path}: no checkpoint state (expected {', '.join(CKPT_FILES)} in {ckpt_dir})") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: unreadable checkpoint state ({exc}); expected the JSON of "
                         "Trainer.save_checkpoint") from exc
    if not isinstance(state, dict) or state.get("format") != CKPT_FORMAT:
        raise UserError(f"{path}: checkpoint format {state.get('format') if isinstance(state, dict) else None!r}, "
                         f"expected {CKPT_FORMAT}")
    return state


def segment_timing(segments: list[dict]) -> tuple[int, float, float | None]:
    """(decisions, wall seconds, decisions/s) over a run's training segments (``start_step``, ``end_step``,
    ``wall_s`` each); segments that trained nothing are left out, the rate is None without wall time."""
    segs = [g for g in segments if g["end_step"] > g["start_step"]]
    dec = sum(g["end_step"] - g["start_step"] for g in segs)
    wall = sum(g["wall_s"] for g in segs)
    return dec, wall, (dec / wall if wall > 0 else None)


CURVE_FIELDS = ["step", "sim_time_s", "wall_s", "eval_return_mean", "eval_return_std", "collision_rate",
                "success_rate", "avg_speed", "lambda_mean", "eta_mean", "n_mean", "fallback_rate", "eval_episodes"]
EPISODE_FIELDS = ["episode", "end_step", "return", "decisions", "avg_speed", "crashed", "arrived", "lambda_mean",
                  "eta_mean", "n_mean", "fallback_rate"]


def _write_csv(path: Path, fields: list[str], rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None or (isinstance(r.get(k), float) and math.isnan(r[k]))
                            else (f"{r[k]:.6g}" if isinstance(r.get(k), float) else r[k])) for k in fields})
    os.replace(tmp, path)


def read_csv(path: str | Path) -> list[dict]:
    """Rows of a CSV written here, numbers as floats (empty cells → NaN)."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v) if v != "" else math.nan
                except ValueError:
                    row[k] = v
            out.append(row)
    return out


class Trainer:
    """One training run (method, seed): build or resume, learn, evaluate, checkpoint, export.

    Args:
        cfg: the run's :class:`TrainConfig`.
        seed: the training seed S.
        run_dir, ckpt_dir: see :func:`run_dirs`.
        env_factory: ``cfg -> env`` (default: an env of the run's :class:`~selfevo_lite.method_setup.MethodSetup`,
            :attr:`setup`); tests and chapter 3 pass their own.
        command: the command line stored with the results.
        record_manifest: add the shipped files to data/MANIFEST (only for runs under data/).

    The run's RHO (``cfg.rho`` on the defaults, an :class:`~selfevo_lite.rho.RHOConfig`, ``self.rho``) is
    part of the environment's dynamics for SAC: it is stored in full with the checkpoint and the policy,
    and a run continues only with the RHO it was trained with.
    """

    def __init__(self, cfg: TrainConfig, seed: int, run_dir: str | Path | None = None,
                 ckpt_dir: str | Path | None = None, env_factory: Callable[[TrainConfig], gym.Env] | None = None,
                 command: str = "", record_manifest: bool | None = None, progress: bool = True) -> None:
        self.cfg, self.seed = cfg, int(seed)
        #: how the run drives its method; its RHO is the one the checkpoint and the policy record
        self.setup = MethodSetup.of_train_config(cfg)
        self.rho = self.setup.rho
        self.run_dir, self.ckpt_dir = run_dirs(cfg.method, seed, run_dir, ckpt_dir)
        self.env_factory = env_factory or self._setup_env
        self.command = command or f"python -m selfevo_lite train --method {cfg.method} --steps {cfg.total_steps} --seed {seed}"
        if record_manifest is None:
            try:
                self.run_dir.resolve().relative_to(paths.DATA)
                record_manifest = True
            except ValueError:
                record_manifest = False
        self.record_manifest = record_manifest
        self.progress = progress
        self.model = None
        self.curve: list[dict] = []
        self.segments: list[dict] = []
        self._eval_env = None

    # -- building ---------------------------------------------------------------------------------
    def _setup_env(self, cfg: TrainConfig) -> gym.Env:
        """The default env factory: an env of :attr:`setup` (``cfg`` is the run's own)."""
        return self.setup.make_env()

    def _make_train_env(self) -> tuple[gym.Env, SeededResets, EpisodeStats]:
        base = self.env_factory(self.cfg)
        seeder = SeededResets(base, lambda i: train_episode_seed(self.seed, i))
        stats = EpisodeStats(seeder)
        return stats, seeder, stats

    def _new_model(self, env: gym.Env):
        c = self.cfg
        model = SAC("MlpPolicy", env, learning_rate=c.learning_rate, buffer_size=c.buffer_size,
                    learning_starts=c.learning_starts, batch_size=c.batch_size, tau=c.tau, gamma=c.gamma,
                    train_freq=c.train_freq, gradient_steps=c.gradient_steps, ent_coef=c.ent_coef,
                    policy_kwargs={"net_arch": list(c.net_arch)}, seed=self.seed, device="cpu", verbose=0)
        if c.method == "proposed" and c.init_lambda is not None:
            wcfg = agents.wrapper_config("proposed", c.wrapper)
            eta0 = c.init_eta
            if eta0 is None:  # the middle of the η band that gives bc_rho's n (η = 2 exactly sits on the n = 1|2 edge)
                bc = agents.wrapper_config("bc_rho", {k: v for k, v in c.wrapper.items() if k != "mode"})
                eta0 = bc.eta_fixed + 0.5 / bc.kappa
            agents.init_actor_towards(model, agents.proposed_init_raw(wcfg, c.init_lambda, eta0), dims=[2, 3],
                                 weight_scale=c.init_weight_scale)
        return model

    @property
    def has_checkpoint(self) -> bool:
        """True when ckpt_dir holds a complete checkpoint (see :meth:`save_checkpoint`)."""
        return all((self.ckpt_dir / n).exists() for n in CKPT_FILES)

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate_now(self) -> dict:
        """Deterministic evaluation of the current actor on seeds eval_seed + i; appends a curve row."""
        if self._eval_env is None:
            self._eval_env = self.env_factory(self.cfg)
        agent = agents.PolicyAgent(self.cfg.method, agents.ExportedPolicy.from_sb3(self.model))
        rng = (torch.get_rng_state(), np.random.get_state(), random.getstate())
        try:  # evaluation must not perturb the training's random streams
            eps = [run_episode(self._eval_env, agent, self.cfg.eval_seed + i) for i in range(self.cfg.eval_episodes)]
        finally:
            torch.set_rng_state(rng[0]); np.random.set_state(rng[1]); random.setstate(rng[2])
        s = summarise(self.cfg.method, eps)
        row = {"step": int(self.model.num_timesteps),
               "sim_time_s": self.model.num_timesteps * self._eval_env.unwrapped.env_cfg.decision_steps * DT_S,
               "wall_s": self._wall_total(), "eval_return_mean": s["cumulative_reward"]["mean"],
               "eval_return_std": s["cumulative_reward"]["std"], "collision_rate": s["collision_rate"],
               "success_rate": s["success_rate"], "avg_speed": s["avg_speed"]["mean"],
               "lambda_mean": s["lambda_mean"], "eta_mean": s["eta_mean"], "n_mean": s["n_mean"],
               "fallback_rate": s["rho_fallback_rate"], "eval_episodes": len(eps)}
        self.curve = [r for r in self.curve if r["step"] != row["step"]] + [row]
        return row

    def _wall_total(self) -> float:
        """Wall time of all segments so far, this one included (s)."""
        done = sum(s["wall_s"] for s in self.segments[:-1]) if self.segments else 0.0
        return done + ((time.perf_counter() - self._t0) if hasattr(self, "_t0") else 0.0)

    # -- checkpoints ------------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        """Atomically write the checkpoint to ckpt_dir (no pickle anywhere), then the shipped files.

        | file | content | read with |
        |---|---|---|
        | ``sac.pt`` | state_dicts of SAC's policy (actor, critics, target critics), both Adam optimisers, the entropy coefficient and its optimiser; torch's RNG state | ``torch.load(weights_only=True)`` |
        | ``buffer.npz`` | the filled part of the replay buffer | ``np.load(allow_pickle=False)`` |
        | ``rng.npz`` | numpy's global MT19937 state, the last observation | ``np.load(allow_pickle=False)`` |
        | ``state.json`` | step and update counts, episode index, episode log, learning curve, timing segments, Python's and the action space's RNG states, the config | ``json`` |
        """
        m = self.model
        self._update_segment()
        tmp = self.ckpt_dir.with_name(self.ckpt_dir.name + ".tmp")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        tensors = {"policy": m.policy.state_dict(), "actor_optimizer": m.actor.optimizer.state_dict(),
                   "critic_optimizer": m.critic.optimizer.state_dict(), "torch_rng": torch.get_rng_state()}
        if m.ent_coef_optimizer is not None:
            tensors["log_ent_coef"] = m.log_ent_coef.detach().clone()
            tensors["ent_coef_optimizer"] = m.ent_coef_optimizer.state_dict()
        torch.save(tensors, tmp / "sac.pt")
        _save_buffer(m.replay_buffer, tmp / "buffer.npz")
        kind, keys, pos, has_gauss, cached = np.random.get_state()
        np.savez(tmp / "rng.npz", np_keys=keys, np_pos=np.array(pos), np_has_gauss=np.array(has_gauss),
                 np_cached_gaussian=np.array(cached), last_obs=np.array(m._last_obs))
        py = random.getstate()
        state = {
            "format": CKPT_FORMAT, "num_timesteps": int(m.num_timesteps), "n_updates": int(m._n_updates),
            "episode_num": int(m._episode_num), "next_index": self.seeder.next_index,
            "stats_rows": self.stats.rows, "stats_steps": self.stats.steps, "curve": self.curve,
            "segments": self.segments, "np_rng_kind": kind, "py_rng": [py[0], list(py[1]), py[2]],
            "space_rng": m.action_space.np_random.bit_generator.state, "cfg": asdict(self.cfg), "seed": self.seed,
            "rho": agents.rho_record(self.rho),
        }
        (tmp / "state.json").write_text(json.dumps(state))
        old = self.ckpt_dir.with_name(self.ckpt_dir.name + ".old")
        if old.exists():
            shutil.rmtree(old)
        if self.ckpt_dir.exists():
            os.replace(self.ckpt_dir, old)
        os.replace(tmp, self.ckpt_dir)
        if old.exists():
            shutil.rmtree(old)
        self.write_shipped()

    def _open_segment(self) -> None:
        """Start a timing segment (one per ``run`` call)."""
        self._t0 = time.perf_counter()
        self.segments.append({"start_step": int(self.model.num_timesteps), "end_step": int(self.model.num_timesteps),
                              "wall_s": 0.0, "host": platform.node(), "started": time.strftime("%Y-%m-%dT%H:%M:%S")})

    def _update_segment(self) -> None:
        if self.segments and hasattr(self, "_t0"):
            self.segments[-1]["wall_s"] = time.perf_counter() - self._t0
            self.segments[-1]["end_step"] = int(self.model.num_timesteps)

    def load_checkpoint(self) -> None:
        """Rebuild the SAC model from ckpt_dir (files of :meth:`save_checkpoint`; no pickle is read).

        Raises:
            ValueError: a file is missing or unreadable (named), or the checkpoint's config or seed differs.
        """
        state = read_checkpoint_state(self.ckpt_dir)
        saved, was = asdict(self.cfg), recorded_config(state["cfg"])
        diff = {k: (was.get(k), v) for k, v in saved.items()
                if k not in ("total_steps", "rho") and was.get(k) != v}  # the RHO: compared resolved, below
        if diff:
            raise UserError(f"{self.ckpt_dir}: the checkpoint was made with a different config {diff}; "
                             "use --fresh (or another --ckpt-dir) to start over")
        if state["seed"] != self.seed:
            raise UserError(f"{self.ckpt_dir}: checkpoint of seed {state['seed']}, not {self.seed}")
        # the RHO is part of the environment's dynamics: a run continues only with the RHO it was trained with
        now = agents.rho_record(self.rho)
        was = state.get("rho") or {}
        rdiff = {k: (was.get(k), v) for k, v in (now or {}).items() if was.get(k) != v}
        if rdiff:
            raise UserError(f"{self.ckpt_dir}: the checkpoint was trained with a different RHO {rdiff} "
                            "(checkpoint, now); pass those values in the config's rho block to continue it, "
                            "or use --fresh (or another --ckpt-dir) to start over")
        try:
            tensors = torch.load(self.ckpt_dir / "sac.pt", map_location="cpu", weights_only=True)
            with np.load(self.ckpt_dir / "rng.npz", allow_pickle=False) as z:
                rng = {k: z[k] for k in z.files}
        except Exception as exc:  # noqa: BLE001 - any damage is reported with the file's name
            raise UserError(f"{self.ckpt_dir}: sac.pt / rng.npz unreadable ({type(exc).__name__}: {exc}); expected "
                             "the files written by Trainer.save_checkpoint") from exc
        env, self.seeder, self.stats = self._make_train_env()
        m = self._new_model(env)
        try:
            m.policy.load_state_dict(tensors["policy"])
            m.actor.optimizer.load_state_dict(tensors["actor_optimizer"])
            m.critic.optimizer.load_state_dict(tensors["critic_optimizer"])
            if m.ent_coef_optimizer is not None:
                with torch.no_grad():
                    m.log_ent_coef.copy_(tensors["log_ent_coef"])
                m.ent_coef_optimizer.load_state_dict(tensors["ent_coef_optimizer"])
        except (KeyError, RuntimeError, ValueError) as exc:
            raise UserError(f"{self.ckpt_dir / 'sac.pt'}: does not fit this SAC model ({type(exc).__name__}: {exc})") from exc
        m.num_timesteps, m._n_updates, m._episode_num = state["num_timesteps"], state["n_updates"], state["episode_num"]
        m._last_obs = rng["last_obs"]  # (so that learn's setup does not reset the env; run() resets it)
        _load_buffer(m.replay_buffer, self.ckpt_dir / "buffer.npz")
        self.model = m
        self.seeder.next_index = state["next_index"] - 1  # re-run the reset the saved run had just done
        self.stats.rows, self.stats.steps = list(state["stats_rows"]), state["stats_steps"]
        self.curve, self.segments = list(state["curve"]), list(state["segments"])
        py = state["py_rng"]
        self._resume_state = {
            "last_obs": rng["last_obs"], "torch_rng": tensors["torch_rng"],
            "np_rng": (state["np_rng_kind"], rng["np_keys"], int(rng["np_pos"]), int(rng["np_has_gauss"]),
                       float(rng["np_cached_gaussian"])),
            "py_rng": (py[0], tuple(py[1]), py[2]), "space_rng": state["space_rng"]}

    # -- the loop ---------------------------------------------------------------------------------
    def run(self, resume: bool = False, fresh: bool = False) -> dict:
        """Train to the first episode end at or after ``cfg.total_steps`` decisions; returns run.json's dict.

        With ``resume`` an existing checkpoint is continued (exactly: checkpoints sit at episode ends);
        ``fresh`` deletes it first. Without either, an existing checkpoint is an error.
        """
        torch.set_num_threads(self.cfg.torch_threads)
        if fresh and self.ckpt_dir.exists():
            shutil.rmtree(self.ckpt_dir)
        if self.has_checkpoint and not resume:
            raise UserError(f"{self.ckpt_dir}: a checkpoint exists; pass --resume to continue it or --fresh to "
                             "start over")
        resuming = resume and self.has_checkpoint
        if resuming:
            self.load_checkpoint()
        else:
            set_random_seed(self.seed)
            env, self.seeder, self.stats = self._make_train_env()
            self.model = self._new_model(env)
            self.curve, self.segments = [], []
        m = self.model
        if self._eval_env is None:  # built now: building may draw from torch's RNG (restored below)
            self._eval_env = self.env_factory(self.cfg)
        remaining = self.cfg.total_steps - m.num_timesteps
        if remaining <= 0:
            self.write_shipped()
            return self.run_info()
        total, callback = m._setup_learn(remaining if resuming else self.cfg.total_steps, None,
                                         reset_num_timesteps=not resuming, progress_bar=False)
        if resuming:
            st = self._resume_state
            obs = m.env.reset()
            if not np.allclose(obs, st["last_obs"], atol=1e-5):
                print(f"warning: resumed first observation differs from the checkpoint's (max |Δ| = "
                      f"{float(np.max(np.abs(obs - st['last_obs']))):.3g}); the env is not deterministic given its seed",
                      file=sys.stderr)
            m._last_obs = obs
            torch.set_rng_state(st["torch_rng"])
            np.random.set_state(st["np_rng"])
            random.setstate(st["py_rng"])
            m.action_space.np_random.bit_generator.state = st["space_rng"]
        callback.on_training_start(locals(), globals())
        self._open_segment()
        next_ckpt = (m.num_timesteps // self.cfg.checkpoint_every + 1) * self.cfg.checkpoint_every
        done_evals = {int(r["step"]) for r in self.curve}
        bar = None
        if self.progress:
            bar = tqdm(total=self.cfg.total_steps, initial=m.num_timesteps, desc=f"{self.cfg.method} seed {self.seed}",
                       unit="dec", mininterval=5.0, file=sys.stderr)
        # the run stops, and checkpoints are written, only at an episode start: when the rollout's last decision
        # ended an episode (with train_freq > 1 an episode can end on an earlier decision of the rollout, and
        # the next one has then begun); fresh and resumed runs start at one
        while not (m.num_timesteps >= self.cfg.total_steps and self.seeder.at_start):
            if m.num_timesteps % self.cfg.eval_every == 0 and m.num_timesteps not in done_evals:
                self.evaluate_now()
                done_evals.add(m.num_timesteps)
            rollout = m.collect_rollouts(m.env, callback=callback, train_freq=m.train_freq, replay_buffer=m.replay_buffer,
                                         action_noise=m.action_noise, learning_starts=m.learning_starts, log_interval=None)
            if not rollout.continue_training:
                break
            if m.num_timesteps > 0 and m.num_timesteps > m.learning_starts and m.gradient_steps > 0:
                m.train(batch_size=m.batch_size, gradient_steps=m.gradient_steps)
            if bar is not None:
                bar.update(1)
            if self.seeder.at_start and next_ckpt <= m.num_timesteps < self.cfg.total_steps:
                self.save_checkpoint()
                next_ckpt = (m.num_timesteps // self.cfg.checkpoint_every + 1) * self.cfg.checkpoint_every
        if bar is not None:
            bar.close()
        callback.on_training_end()
        # (no extra evaluation at the stop: the curve holds the multiples of eval_every only, so a run
        # resumed in stages has exactly the curve of an uninterrupted one)
        self.save_checkpoint()
        return self.run_info()

    # -- shipped files ----------------------------------------------------------------------------
    def run_info(self) -> dict:
        dec, wall, rate = segment_timing(self.segments)
        k = self._eval_env.unwrapped.env_cfg.decision_steps if self._eval_env is not None else None
        return {
            "method": self.cfg.method, "seed": self.seed, "config": asdict(self.cfg),
            "num_timesteps": int(self.model.num_timesteps), "total_steps_requested": self.cfg.total_steps,
            "decision_steps": k, "episodes": len(self.stats.rows),
            "timing": {"decisions": dec, "wall_s": wall, "decisions_per_s": rate,
                       "segments": self.segments,
                       "note": "wall time includes the periodic evaluations and checkpoint writes"},
            "provenance": manifest.provenance(self.command, self.seed),
        }

    def basic_model_sha256(self) -> str | None:
        """sha256 of the basic model inside the training env (None for a method without one)."""
        env = self.model.get_env().envs[0] if self.model is not None else None
        while env is not None:
            bm = getattr(env, "basic_model", None)
            if bm is not None:
                return getattr(bm, "weights_sha256", None)
            env = getattr(env, "env", None)
        return None

    def write_shipped(self) -> None:
        """learning_curve.csv, train_episodes.csv, policy.pt/.json and run.json in run_dir (+ MANIFEST)."""
        rd = self.run_dir
        rd.mkdir(parents=True, exist_ok=True)
        _write_csv(rd / "learning_curve.csv", CURVE_FIELDS, sorted(self.curve, key=lambda r: r["step"]))
        _write_csv(rd / "train_episodes.csv", EPISODE_FIELDS, self.stats.rows)
        info = self.run_info()
        pol = agents.ExportedPolicy.from_sb3(self.model)
        pol.save(rd / "policy.pt", extra={"method": self.cfg.method, "seed": self.seed,
                                          "num_timesteps": int(self.model.num_timesteps),
                                          "command": self.command, "decision_steps": info["decision_steps"],
                                          "wrapper": self.cfg.wrapper, "env": self.cfg.env,
                                          **({"rho": agents.rho_record(self.rho)} if self.rho is not None else {}),
                                          **({"basic_model_sha256": bm} if (bm := self.basic_model_sha256()) else {})})
        manifest.dump_json(info, rd / "run.json")
        if self.record_manifest:
            for name in SHIPPED_FILES:
                manifest.record(rd / name, self.command)


def check_run_config(cfg: TrainConfig) -> None:
    """Raise :class:`UserError` on what a run would reject only once it builds its env: an unknown or bad key
    of the ``env`` block or of the ``rho`` block, or a ``rho`` block for a method that drives without an RHO
    (it would be ignored)."""
    from_dict(EnvConfig, cfg.env)
    if cfg.rho and cfg.method not in agents.WRAPPED:
        raise UserError(f"rho = {cfg.rho}: {cfg.method} trains without an RHO; a rho block is for "
                        f"{', '.join(m for m in agents.LEARNED if m in agents.WRAPPED)} (train {cfg.method} apart)")
    agents.rho_config(cfg.method, cfg.rho)
