"""The RHO's parametric NLP (:class:`NLP`): written once with CasADi SX in rate form, solved by IPOPT or fatrop."""

from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from selfevo_lite.rho.config import RHOConfig


def bicycle_sx(z, u, dt, L):
    """The same forward-Euler bicycle as :func:`~selfevo_lite.kinematics.bicycle_step`, symbolic (CasADi)."""
    return ca.vertcat(z[0] + dt * u[0] * ca.cos(z[2]),  # x' = v cos φ
                      z[1] + dt * u[0] * ca.sin(z[2]),  # y' = v sin φ
                      z[2] + dt * u[0] * ca.tan(u[1]) / L)  # φ' = v tan δ_f / L


SABS_EPS = 1e-2
"""ε of the smooth |φ| ≈ sqrt(φ² + ε²) in the obstacle rows (rad; ≥ |φ|, so the rows stay conservative)."""


class NLP:
    """The parametric NLP, built once (CasADi SX), solved by IPOPT or fatrop.

    Rate form: the decision variables of stage i are Δu_i = u_i − u_{i−1} and the state
    z_{i+1} = [x, y, φ, v, δ_f]_{i+1}, which carries the input u_i = z_{i+1}[3:5] along. Then the Δu
    bounds, the input bounds, the heading bound and the road band are all *simple bounds* on the
    variables (cheap for an interior-point method), and everything is stage-wise (what fatrop needs):

        w = [Δu_0, z_1, Δu_1, z_2, …, Δu_{N−1}, z_N],     z_0 = [0, y, φ, v, δ_f] (now, a parameter)
        u_i = z_i[3:5] + Δu_i,   z_{i+1} = [f(z_i[0:3], u_i), u_i]      (forward-Euler bicycle)

    x is relative to the ego's x now. Parameters p = [z_0 (5), ζ_des (3), x_ref_1..N, y_ref_1..N,
    A (N × M × 3)]. Constraints, stage-wise: [gap_0, gap_1, obs(z_1), …, gap_{N−1}, obs(z_{N−1}), obs(z_N)]
    with obs(z_i) = M rows a_x x + a_y y + a_φ·sqrt(φ² + ε²) ≥ b (a_φ ≤ 0; rows not in use get b = −∞).
    """

    def __init__(self, cfg: RHOConfig, extra_constraint: Callable | None = None, opti: ca.Opti | None = None):
        """Write the NLP; ``opti``: write it into that :class:`casadi.Opti` (MX symbols, no expand) instead."""
        self.cfg = cfg
        N, M, T, L = cfg.horizon_steps, cfg.rows_per_step, cfg.dt_s, cfg.wheelbase_m
        S = cfg.stop_rows_per_step if cfg.terminal_brake_mps2 > 0 else 0
        soft = cfg.soft_constraints
        # soft: stage i also has the slack s_i (a control) that the state z_{i+1} carries as σ_{i+1}
        self.NU, self.NZ = (3, 6) if soft else (2, 5)
        self.N, self.M, self.S, self.soft = N, M, S, soft
        self.extra_constraint = extra_constraint
        self._rows = 0
        self.obs_start: list[int] = []     # first obstacle row of z_1..z_N
        self.stop_start: list[int] = []    # first safe-stop row of z_1..z_N
        self.road_start: list[int] = []    # first soft road-edge row of z_1..z_N
        self.extra_rows: list[np.ndarray] = []  # row indices of the extra constraint, per stage
        self.extra_lb: list[np.ndarray] = []
        self.extra_ub: list[np.ndarray] = []
        NZ, NU = self.NZ, self.NU
        sizes = (5, 3, N, N, N * M * 3, N * S * 3)  # z0, ζ_des, x_ref, y_ref, A, A_s
        if opti is None:
            z0, zdes, xref, yref, A, As = (ca.SX.sym(name, k) for name, k in
                                           zip(("z0", "zdes", "xref", "yref", "A", "As"), sizes))
            p = ca.vertcat(z0, zdes, xref, yref, A, As)
            DU = [ca.SX.sym(f"du{i}", NU) for i in range(N)]
            Z = [z0] + [ca.SX.sym(f"z{i + 1}", NZ) for i in range(N)]
            w = []
            for i in range(N):
                w += [DU[i], Z[i + 1]]
            w = ca.vertcat(*w)
        else:
            p = opti.parameter(sum(sizes))
            z0, zdes, xref, yref, A, As = ca.vertsplit(p, np.cumsum((0,) + sizes).tolist())
            w = opti.variable(N * (NU + NZ))
            DU = [w[i * (NU + NZ): i * (NU + NZ) + NU] for i in range(N)]
            Z = [z0] + [w[i * (NU + NZ) + NU: (i + 1) * (NU + NZ)] for i in range(N)]
        self._As = As  # the safe-stop rows' coefficients [a_x, a_φ, a_v] per step and slot
        self.np_ = p.shape[0]
        qx, qy, qphi = cfg.q_terminal
        rv, rd = cfg.r_u
        rdv, rdd = cfg.r_du
        wx, wy = cfg.w_track
        J = 0
        g, eq = [], []
        for i in range(N):
            du, z, zn = DU[i], Z[i], Z[i + 1]
            u = z[3:5] + du[0:2]
            # input cost ||u||²_Ru and rate cost ||Δu||²_Rdu (paper)
            J += rv * u[0] ** 2 + rd * u[1] ** 2 + rdv * du[0] ** 2 + rdd * du[1] ** 2
            if soft:  # exact L1 penalty on the slack σ_{i+1} ≥ 0 of the path rows of z_{i+1} (one per step)
                J += cfg.slack_weight * zn[5]
            if i < N - 1:  # light tracking of the quintic f_traj (our addition; weights 0 = the paper's cost)
                J += wx * (zn[0] - xref[i]) ** 2 + wy * (zn[1] - yref[i]) ** 2
            # gap-closing (dynamics): ζ_{i+1} = f(ζ_i, u_i), u_i carried into z_{i+1}
            g.append(zn - ca.vertcat(bicycle_sx(z, u, T, L), u, *([du[2]] if soft else [])))
            eq += [True] * NZ
            if i >= 1:
                self._path(z, i - 1, A, g, eq)
        self._path(Z[N], N - 1, A, g, eq)
        # terminal cost Σ_j ||ζ_{t+Np} − ζ_des^j||²_Qj (m = 1 target)
        zN = Z[N]
        J += qx * (zN[0] - zdes[0]) ** 2 + qy * (zN[1] - zdes[1]) ** 2 + qphi * (zN[2] - zdes[2]) ** 2
        g = ca.vertcat(*g)
        self.ng = g.shape[0]
        self.nw = w.shape[0]
        self.equality = eq
        self.nlp = {"x": w, "p": p, "f": J, "g": g}
        self.hess_lag = None
        self._build_bounds()
        if opti is not None:  # the same problem in the Opti stack: bounds as parameters, solved without expand
            self.opti, self.w, self.p, self.g = opti, w, p, g
            self.lbw_p, self.ubw_p = opti.parameter(self.nw), opti.parameter(self.nw)
            self.lbg_p, self.ubg_p = opti.parameter(self.ng), opti.parameter(self.ng)
            opti.minimize(J)
            opti.subject_to(opti.bounded(self.lbw_p, w, self.ubw_p))
            opti.subject_to(opti.bounded(self.lbg_p, g, self.ubg_p))
            return
        if cfg.hessian == "gauss_newton":
            # the cost's own Hessian (constant: a sum of squares of linear terms), constraint curvature dropped:
            # positive semi-definite, so the interior point needs no inertia correction
            lam_f = ca.SX.sym("lam_f")
            lam_g = ca.SX.sym("lam_g", self.ng)
            H = ca.triu(lam_f * ca.hessian(J, w)[0])
            self.hess_lag = ca.Function("hess_gn", [w, p, lam_f, lam_g], [H],
                                        ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
        self.solver = self._make_solver(self.nlp)
        self.robust_solver = self._make_solver(self.nlp, robust=True) if cfg.retry else None

    def _path(self, z, k, A, g, eq):
        """Append the path rows of state z = z_{k+1}: M obstacle rows, S safe-stop rows, (soft) the two road-edge
        rows, the extra constraint's; with ``soft_constraints`` all but the extra constraint's are relaxed by σ."""
        start = sum(int(e.shape[0]) for e in g)
        self.obs_start.append(start)
        if self.M:
            g.append(self._soft(self._obstacle_rows(z, k, A), z))
            eq += [False] * self.M
        self.stop_start.append(start + self.M)
        if self.S:
            g.append(self._soft(self._stop_rows(z, k), z))
            eq += [False] * self.S
        start += self.M + self.S
        self.road_start.append(start)
        if self.soft:  # y + σ ≥ y_lo, −y + σ ≥ −y_hi (the road band as rows, not bounds)
            g.append(ca.vertcat(z[1] + z[5], -z[1] + z[5]))
            eq += [False] * 2
            start += 2
        if self.extra_constraint is not None:
            out = self.extra_constraint(z[0:3], z[3:5])
            if not (isinstance(out, (tuple, list)) and len(out) == 3):
                raise ValueError("extra_constraint(state, control) must return (expression, lower, upper)")
            expr, lo, hi = out
            expr = ca.vertcat(expr) if not isinstance(expr, ca.SX) else expr
            expr = ca.reshape(expr, -1, 1)
            n = int(expr.shape[0])
            lo = np.broadcast_to(np.asarray(lo, dtype=float).reshape(-1), (n,)).copy()
            hi = np.broadcast_to(np.asarray(hi, dtype=float).reshape(-1), (n,)).copy()
            first = start
            self.extra_rows.append(np.arange(first, first + n))
            self.extra_lb.append(lo)
            self.extra_ub.append(hi)
            g.append(expr)
            eq += [bool(a == b) for a, b in zip(lo, hi)]

    def _soft(self, rows, z):
        """The rows relaxed by the slack σ of z (``soft_constraints``), else as they are."""
        return rows + z[5] if self.soft else rows

    def _obstacle_rows(self, z, k, A):
        """The M obstacle rows on state z = z_{k+1} with the coefficient block of step k."""
        sabs = ca.sqrt(z[2] ** 2 + SABS_EPS**2)  # smooth |φ|
        rows = []
        for j in range(self.M):
            o = (k * self.M + j) * 3
            rows.append(A[o] * z[0] + A[o + 1] * z[1] + A[o + 2] * sabs)
        return ca.vertcat(*rows)

    def _stop_rows(self, z, k):
        """The S safe-stop rows on z = z_{k+1}: a_x x + a_φ·|φ|~ + a_v·v² ≥ b (unused: b = −∞)."""
        sabs = ca.sqrt(z[2] ** 2 + SABS_EPS**2)
        As = self._As
        o = k * self.S * 3
        return ca.vertcat(*[As[o + 3 * j] * z[0] + As[o + 3 * j + 1] * sabs + As[o + 3 * j + 2] * z[3] ** 2
                            for j in range(self.S)])

    def _make_solver(self, nlp, robust: bool = False):
        """The solver; ``robust``: the retry solver (cold start, μ_init = 0.1, adaptive μ for IPOPT)."""
        cfg = self.cfg
        mu = 0.1 if robust else cfg.mu_init
        iters = int(max(cfg.max_iter, 60)) if robust else int(cfg.max_iter)
        if cfg.solver == "ipopt":
            ipopt = {"print_level": 0, "sb": "yes", "tol": cfg.tol, "max_iter": iters,
                     "linear_solver": "mumps", "mu_init": mu,
                     "warm_start_init_point": "yes" if (cfg.warm_start == "primal_dual" and not robust) else "no"}
            if cfg.warm_start == "primal_dual" and not robust:
                ipopt.update({"warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6})
            ipopt.update(cfg.ipopt_options)
            if robust:
                ipopt["mu_strategy"] = "adaptive"
            opts = {"ipopt": ipopt, "print_time": False, "expand": True, "error_on_fail": False}
            if self.hess_lag is not None:
                opts["hess_lag"] = self.hess_lag
            return ca.nlpsol("rho", "ipopt", nlp, opts)
        fat = {"print_level": 0, "tol": cfg.tol, "max_iter": iters, "mu_init": mu}
        fat.update(cfg.ipopt_options)
        opts = {"structure_detection": "auto", "equality": self.equality, "expand": True, "print_time": False,
                "error_on_fail": False, "fatrop": fat}
        return ca.nlpsol("rho", "fatrop", nlp, opts)

    def _build_bounds(self):
        cfg, N, M = self.cfg, self.N, self.M
        NZ, NU = self.NZ, self.NU
        T = cfg.dt_s
        inf = np.inf
        lbw = np.full((N, NU + NZ), -inf)
        ubw = np.full((N, NU + NZ), inf)
        lbw[:, 0], ubw[:, 0] = -cfg.decel_max_mps2 * T, cfg.accel_max_mps2 * T  # Δv bounds
        lbw[:, 1], ubw[:, 1] = -cfg.steer_rate_max_radps * T, cfg.steer_rate_max_radps * T  # Δδ bounds
        lbw[:, NU + 2], ubw[:, NU + 2] = -cfg.heading_max_rad, cfg.heading_max_rad  # |φ| ≤ φ_max
        lbw[:, NU + 4], ubw[:, NU + 4] = -cfg.steer_max_rad, cfg.steer_max_rad  # |δ| ≤ δ_max
        if self.soft:
            lbw[:, NU + 5] = 0.0  # σ ≥ 0
        self.lbw, self.ubw = lbw, ubw  # v ∈ [0, v_max] and the road band on y (rows, if soft) are set per solve
        # g layout: per stage i: NZ gap rows, then (i ≥ 1) the path rows of z_i (M obstacle rows, S safe-stop
        # rows, with soft_constraints two road-edge rows, then the extra constraint's); finally those of z_N
        self.lbg0, self.ubg0 = np.zeros(self.ng), np.zeros(self.ng)
        self.obs_idx = np.array(self.obs_start)[:, None] + np.arange(M)[None, :]  # (N, M)
        self.stop_idx = np.array(self.stop_start)[:, None] + np.arange(self.S)[None, :]  # (N, S)
        self.road_idx = np.array(self.road_start)[:, None] + np.arange(2 if self.soft else 0)[None, :]  # (N, 2|0)
        for rows, lo, hi in zip(self.extra_rows, self.extra_lb, self.extra_ub):
            self.lbg0[rows], self.ubg0[rows] = lo, hi
        self.extra_idx = np.concatenate(self.extra_rows) if self.extra_rows else np.zeros(0, int)
