"""The RHO's NLP through CasADi's ``Opti`` stack without ``expand`` (:class:`OptiSolver`): the comparison baseline.

This is how many MPC codes write the problem (safe-control-gym's MPC controllers, for example): an
:class:`casadi.Opti` with MX decision variables and parameters, every bound a constraint, solved by IPOPT
through ``opti.solve`` after ``set_value``/``set_initial``, the MX expression graph evaluated as it is
(no ``expand`` to SX). The NLP is the very one :class:`~selfevo_lite.rho.nlp.NLP` writes (same variables,
rows, cost and IPOPT options), so the benchmark's ``speedup_vs_opti`` measures only the formulation.
"""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from selfevo_lite.rho.config import RHOConfig
from selfevo_lite.rho.nlp import NLP

NO_BOUND = 1e20
"""What an infinite bound becomes (Opti parameters must be finite; IPOPT reads |bound| ≥ 1e19 as none)."""


class OptiSolver:
    """Callable like a CasADi ``nlpsol`` (``solver(x0=, p=, lbx=, ubx=, lbg=, ubg=)`` → dict, ``.stats()``).

    Built once from an :class:`RHOConfig` (IPOPT only: the Opti pattern is IPOPT's); each call sets the
    parameters, bounds and initial guess, runs ``opti.solve_limited()`` and returns x, g, f, lam_g, lam_x
    (x and g as arrays, the last iterate if IPOPT stopped early; no multipliers).
    """

    def __init__(self, cfg: RHOConfig, extra_constraint: Callable | None = None):
        if cfg.solver != "ipopt" or cfg.hessian != "exact":
            raise ValueError("OptiSolver: the Opti baseline solves with IPOPT and the exact Hessian "
                             f"(got solver={cfg.solver!r}, hessian={cfg.hessian!r})")
        opti = ca.Opti()
        self.nlp = NLP(cfg, extra_constraint, opti=opti)
        ipopt = {"print_level": 0, "sb": "yes", "tol": cfg.tol, "max_iter": int(cfg.max_iter),
                 "linear_solver": "mumps", "mu_init": cfg.mu_init, "warm_start_init_point": "no"}
        ipopt.update(cfg.ipopt_options)
        opti.solver("ipopt", {"print_time": False, "error_on_fail": False}, ipopt)
        self.opti = opti
        self._stats: dict = {}

    def __call__(self, x0, p, lbx, ubx, lbg, ubg, **_ignored) -> dict:
        nlp, opti = self.nlp, self.opti
        opti.set_value(nlp.p, np.asarray(p, dtype=float))
        for par, val in ((nlp.lbw_p, lbx), (nlp.ubw_p, ubx), (nlp.lbg_p, lbg), (nlp.ubg_p, ubg)):
            # a parameter must be finite: ±1e20 is IPOPT's "no bound" (beyond its ±1e19 threshold)
            opti.set_value(par, np.clip(np.asarray(val, dtype=float), -NO_BOUND, NO_BOUND))
        opti.set_initial(nlp.w, np.asarray(x0, dtype=float))
        sol = opti.solve_limited()
        self._stats = dict(sol.stats())
        return {"x": np.asarray(sol.value(nlp.w)).reshape(-1), "g": np.asarray(sol.value(nlp.g)).reshape(-1),
                "f": float(sol.value(opti.f)), "lam_g": None, "lam_x": None}

    def stats(self) -> dict:
        """The last solve's IPOPT statistics (``success``, ``return_status``, ``iter_count``, …)."""
        return self._stats
