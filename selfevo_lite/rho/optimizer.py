"""The paper's receding horizon optimiser (:class:`RecedingHorizonOptimizer`) and its fallback ladder.

Each :meth:`~RecedingHorizonOptimizer.solve`: clip the target, move it off a parked car
(``static_detour``), build the quintic reference, predict the participants, choose the obstacle rows
(:func:`~selfevo_lite.rho.rows.obstacle_rows`), solve the NLP (:class:`~selfevo_lite.rho.nlp.NLP`),
re-simulate and re-check the plan. If that fails: the NLP for the nearest lane centre at no more than the
current speed (``fallback_lane_keep``), else the previous plan shifted (``fallback_shifted``), else an
emergency brake (:func:`~selfevo_lite.rho.brake.emergency_brake`, ``fallback_brake``) whose lateral target is checked against the same
predictions first (:meth:`RecedingHorizonOptimizer._verified_brake`).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from selfevo_lite.config import finite, from_dict
from selfevo_lite.kinematics import step_scalar, bicycle_rollout
from selfevo_lite.rho.brake import emergency_brake
from selfevo_lite.rho.config import STANDSTILL_MPS, PlanResult, RHOConfig
from selfevo_lite.rho.nlp import NLP, SABS_EPS
from selfevo_lite.rho.opti import OptiSolver
from selfevo_lite.rho.predict import check_plan, ego_extents, Prediction, predict_for, road_band
from selfevo_lite.rho.reference import Reference, reference
from selfevo_lite.rho.rows import obstacle_rows
from selfevo_lite.scene import Scene


class RecedingHorizonOptimizer:
    """The paper's RHO: build the NLP once, re-solve it every decision step, never raise.

    ``RecedingHorizonOptimizer(cfg).solve(scene, v_f, d_f) -> PlanResult``; ``cfg`` is an
    :class:`RHOConfig`, a dict of its fields, or None. The optimiser remembers its last plan (for the
    warm start and the shifted-plan fallback); call :meth:`reset` between episodes (a time jump or a
    teleported ego is detected and treated as a reset too).

    ``rebuild_every_solve=True`` is the naive variant the benchmark compares against: the NLP and the
    solver are constructed again inside every :meth:`solve`. ``opti=True`` is the other one: the same NLP
    through CasADi's ``Opti`` stack, MX without ``expand`` (:class:`~selfevo_lite.rho.opti.OptiSolver`;
    IPOPT only).

    ``extra_constraint(state, control) -> (expression, lower, upper)`` adds your own rows at every
    prediction step i = 1..N_p: ``state`` = [x, y, φ] (x relative to the ego now) and ``control`` =
    [v, δ_f] are CasADi SX symbols of that step (use ``casadi`` functions such as ``ca.tan``); the
    bounds are numbers (or arrays matching the expression). Chapter 5's exercise adds a lateral
    acceleration limit this way; ``PlanResult.active['extra']`` counts the binding rows.

    After a solve, :meth:`objective_with_min_speed` asks whether the plan of the last solver call is the
    horizon's optimum or only a stationary point: the same NLP, solved again with the planned speeds bounded
    below (:func:`~selfevo_lite.rho.weighing.weigh_last_plan` combines it with a cold start; chapter 6 uses
    that on a car that stands for good).
    """

    def __init__(self, cfg: RHOConfig | dict | None = None, rebuild_every_solve: bool = False,
                 extra_constraint: Callable | None = None, opti: bool = False):
        if cfg is None:
            cfg = RHOConfig()
        elif isinstance(cfg, dict):
            cfg = from_dict(RHOConfig, cfg)
        elif not isinstance(cfg, RHOConfig):
            raise ValueError(f"RecedingHorizonOptimizer: cfg must be an RHOConfig, a dict or None, got {type(cfg).__name__}")
        self.cfg = cfg
        self.rebuild_every_solve = bool(rebuild_every_solve)
        self.extra_constraint = extra_constraint
        t0 = time.perf_counter()
        self.nlp = NLP(cfg, extra_constraint)
        if opti:  # the same rows and indices, solved through the Opti stack instead
            self.nlp.solver = OptiSolver(cfg, extra_constraint)
        self.build_time_ms = (time.perf_counter() - t0) * 1e3
        self._calls = [0, 0]
        self.reset()

    # -- state ------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous plan (new episode)."""
        self._prev: dict | None = None
        self._last_call: tuple[dict, float] | None = None  # the last solver call's inputs and its objective

    # -- public -----------------------------------------------------------------------------------
    def solve(self, scene: Scene, v_f: float, d_f: float) -> PlanResult:
        """Plan N_p controls towards the target [v_f (m/s), d_f (road-frame y, m)]; never raises.

        Non-finite targets are replaced (v_f → current speed, d_f → current y) and reported in
        ``solver_status``; any exception inside is caught and answered with a fallback plan.
        """
        t_start = time.perf_counter()
        self._detour_m = 0.0
        self._calls = [0, 0]  # solver calls in this solve, and how many of them converged
        try:
            res = self._solve(scene, v_f, d_f, t_start)
            res.detour_m = self._detour_m
            res.solver_calls, res.solver_converged = self._calls
            return res
        except Exception as exc:  # never raise inside the loop
            try:
                return self._fallback(scene, np.array([np.nan, np.nan]), None,
                                      f"error: {type(exc).__name__}: {exc}", False, 0.0, 0, t_start, None)
            except Exception as exc2:  # even the fallback failed: brake, straight wheels
                N = self.cfg.horizon_steps
                try:
                    v0 = float(scene.ego.speed)
                except Exception:
                    v0 = 0.0
                v = np.maximum(0.0, v0 - self.cfg.decel_max_mps2 * self.cfg.dt_s * np.arange(1, N + 1))
                ctrl = np.stack([v, np.zeros(N)], axis=1)
                M = self.cfg.max_obstacles
                return PlanResult("fallback_brake", f"error: {exc}; fallback error: {exc2}", False, True, False,
                                  (time.perf_counter() - t_start) * 1e3, 0.0, 0, ctrl, np.full((N + 1, 3), np.nan),
                                  None, np.array([np.nan, np.nan]), np.zeros((M, N), int), np.full(M, -1, int),
                                  np.full((M, N, 4), np.nan), {}, math.nan)

    def plan_still_safe(self, scene: Scene, controls: Any) -> bool:
        """Does the rest of a plan still hold in a newer scene? Never raises (False on bad input).

        ``controls`` (k, 2) = the plan's rows not yet applied, padded to N_p with its last row; they are
        re-simulated from the scene's ego state and checked like a solved plan (clearances against the
        constant-velocity predictions of *this* scene, road band, |φ|). One rollout and one check, no solve:
        what :class:`~selfevo_lite.mixing.MixedPolicyWrapper` calls between decisions when ``recheck`` is on.
        """
        try:
            cfg, N = self.cfg, self.cfg.horizon_steps
            ctrl = np.asarray(controls, dtype=float).reshape(-1, 2)
            if len(ctrl) == 0 or not np.all(np.isfinite(ctrl)):
                return False
            if len(ctrl) < N:
                ctrl = np.vstack([ctrl, np.repeat(ctrl[-1:], N - len(ctrl), axis=0)])
            ego = scene.ego
            sim = bicycle_rollout([ego.x, ego.y, ego.heading], ctrl[:N], cfg.dt_s, cfg.wheelbase_m)
            pred = self._predict(scene)
            ok, _ = check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
            return bool(ok and self._road_ok(sim, scene))
        except Exception:  # noqa: BLE001 - a check inside the control loop never raises
            return False

    @property
    def last_objective(self) -> float:
        """J, the NLP's objective (cost units) at the solution of the last solver call; nan before any call."""
        return math.nan if self._last_call is None else self._last_call[1]

    def objective_with_min_speed(self, v_min_mps: float, from_step: int = 10) -> tuple[float, str]:
        """The last solver call's NLP solved again with v_i ≥ ``v_min_mps`` for every step i ≥ ``from_step``.

        Same scene, target, rows and initial guess; only the lower bound of the planned speeds changes (the
        step-0 speed is the ego's, and Δv is bounded, so a bound from the first step on could be infeasible).
        Returns (J with the bound, the solver's status); J is the NLP's objective (cost units), to compare with
        :attr:`last_objective`. A bound the last plan already meets gives its J back. The NLP is not convex, so
        one bounded solve finds *a* moving plan, not the best: a plan that stands is the horizon's optimum only
        when no bound (and no cold start) finds a lower J, and a lower J found this way shows it is not
        (:func:`~selfevo_lite.rho.weighing.weigh_last_plan` does both). (nan, 'no solve') before any solver call. Not for the control loop (it may
        raise on bad input).
        """
        if self._last_call is None:
            return math.nan, "no solve"
        if not (math.isfinite(v_min_mps) and v_min_mps >= 0):
            raise ValueError(f"objective_with_min_speed: v_min_mps must be a finite speed >= 0 (m/s), got {v_min_mps}")
        N = self.cfg.horizon_steps
        if not (isinstance(from_step, (int, np.integer)) and 1 <= from_step <= N):
            raise ValueError(f"objective_with_min_speed: from_step must be an integer in [1, {N}], got {from_step}")
        args = self._last_call[0]
        nlp = self.nlp
        lbx = np.array(args["lbx"], dtype=float).reshape(N, nlp.NU + nlp.NZ)
        # row i of w holds [Δu_i, z_{i+1}]: the speed of step k = i + 1 sits in row k − 1
        lbx[from_step - 1:, nlp.NU + 3] = np.maximum(lbx[from_step - 1:, nlp.NU + 3], v_min_mps)
        sol = nlp.solver(**dict(args, lbx=lbx.reshape(-1)))
        return float(sol["f"]), str(nlp.solver.stats().get("return_status", "unknown"))

    # -- internals ---------------------------------------------------------------------------------
    def static_detour(self, scene: Scene, d_f: float) -> float:
        """The lateral target (m) with a lane that a static obstacle ahead blocks avoided (``static_detour``).

        Our addition to the paper's RHO (chapter 7): the policies never meet a static obstacle in training
        (the training env has none), and one that asks for the lane of a parked car would stop behind it for
        good (forward-only bicycle: from a standstill 1 m behind it, no plan can steer out). Static
        obstacles (``kind == "obstacle"``) whose rear lies within max(15 m, v·``static_detour_s``) of the
        ego's front and that the ego has not passed give bands [y_min, y_max] (axis-aligned footprint
        boxes). If the ego's band at ``d_f`` (half width + ``margin_lat_m`` + ``select_margin_m``) meets
        one, the target becomes the nearest y to ``d_f`` on a 5 cm grid of the road band that meets none
        (ties: nearest to the ego's y); if there is none, ``d_f`` is kept (the ego stops behind it).
        Returns ``d_f`` unchanged when nothing blocks it.
        """
        cfg, ego = self.cfg, scene.ego
        window = max(15.0, ego.speed * cfg.static_detour_s)
        front, rear = ego.x + ego.length / 2, ego.x - ego.length / 2
        bands = []
        for p in scene.participants:
            if p.kind != "obstacle":
                continue
            xmin, xmax, ymin, ymax = (float(v[0]) for v in ego_extents(np.array([[p.x, p.y, p.heading]]),
                                                                          p.length, p.width))
            if xmax < rear or xmin - front > window:  # passed, or too far ahead
                continue
            bands.append((ymin, ymax))
        if not bands:
            return d_f
        half = ego.width / 2 + cfg.margin_lat_m + cfg.select_margin_m

        def clear(y):
            return all(y + half <= lo or y - half >= hi for lo, hi in bands)

        if clear(d_f):
            return d_f
        lo_y, hi_y = self._road_band(scene)
        ys = [y for y in np.arange(lo_y, hi_y + 1e-9, 0.05) if clear(y)]
        if not ys:
            return d_f
        return float(min(ys, key=lambda y: (round(abs(y - d_f), 6), abs(y - ego.y))))

    def _predict(self, scene: Scene, ahead_m: float | None = None) -> Prediction:
        """:func:`~selfevo_lite.rho.predict.predict_for` with this optimiser's config."""
        return predict_for(scene, self.cfg, ahead_m)

    def _v_max(self, scene: Scene) -> float:
        return min(self.cfg.v_max_mps, float(scene.v_max)) if finite(scene.v_max) else self.cfg.v_max_mps

    def _road_band(self, scene: Scene) -> tuple[float, float]:
        """Bounds on the ego centre's y that keep its width on the road (m)."""
        return road_band(scene, self.cfg.margin_road_m)

    def _solve(self, scene: Scene, v_f: float, d_f: float, t_start: float) -> PlanResult:
        cfg, nlp = self.cfg, self.nlp
        self._scene_now = scene
        N, T = cfg.horizon_steps, cfg.dt_s
        ego = scene.ego
        notes = []
        v_max = self._v_max(scene)
        try:
            v_f = float(v_f)
        except (TypeError, ValueError):
            v_f = math.nan
        try:
            d_f = float(d_f)
        except (TypeError, ValueError):
            d_f = math.nan
        if not math.isfinite(v_f):
            notes.append("v_f not finite")
            v_f = ego.speed
        if not math.isfinite(d_f):
            notes.append("d_f not finite")
            d_f = ego.y
        lo_y, hi_y = self._road_band(scene)
        v_f = float(np.clip(v_f, 0.0, v_max))
        d_f = float(np.clip(d_f, lo_y, hi_y))
        target = np.array([v_f, d_f])
        d_use = self.static_detour(scene, d_f) if cfg.static_detour else d_f
        if d_use != d_f:
            notes.append(f"static detour: d_f {d_f:.2f} -> {d_use:.2f} m")
            self._detour_m = d_use - d_f
        d_ref = ego.y + float(np.clip(d_use - ego.y, -cfg.max_lateral_step_m, cfg.max_lateral_step_m))
        ref = reference(scene, v_f, d_ref, N, T, cfg.decel_max_mps2)
        # participants that cannot reach the ego's reachable x interval in T_c are left out
        ahead_m = v_max * cfg.horizon_s + ego.length + cfg.margin_lon_m + 5.0
        if cfg.safe_stop == "every_step" and cfg.terminal_brake_mps2 > 0:  # and whatever our stopping distance reaches
            ahead_m += v_max**2 / (2.0 * cfg.terminal_brake_mps2)
        pred = self._predict(scene, ahead_m)
        u_prev = np.array([ego.speed, ego.steering])
        note = " (" + ", ".join(notes) + ")" if notes else ""
        solver, robust = nlp.solver, nlp.robust_solver
        if self.rebuild_every_solve:
            fresh = NLP(cfg, self.extra_constraint)
            solver, robust = fresh.solver, fresh.robust_solver
        # 1. the requested target, warm-started; 2. the same, cold with robust settings
        att = self._attempt(scene, ref, pred, u_prev, v_max, solver, cold=False)
        first = att
        if not att["ok"] and robust is not None and not att["doomed"]:
            att = self._attempt(scene, ref, pred, u_prev, v_max, robust, cold=True)
            att["status"] = f"retry: {att['status']} (first: {first['status']})"
            att["iters"] += first["iters"]
            att["solver_ms"] += first["solver_ms"]
        if att["ok"]:
            return self._result("optimal", att["status"] + note, True, False, att, ref, target, pred, t_start)
        status, iters, solver_ms = att["status"], att["iters"], att["solver_ms"]
        # 3. abort the manoeuvre: keep the nearest lane centre, at most the current speed, cold start
        if cfg.lane_keep_retry and scene.lane_centers:
            centres = np.asarray(scene.lane_centers, dtype=float)
            y_keep = float(np.clip(centres[np.argmin(np.abs(centres - ego.y))], lo_y, hi_y))
            ref_k = reference(scene, min(v_f, ego.speed), y_keep, N, T, cfg.decel_max_mps2)  # and no speeding up
            lk = self._attempt(scene, ref_k, pred, u_prev, v_max, robust or solver, cold=True)
            iters += lk["iters"]
            solver_ms += lk["solver_ms"]
            if lk["ok"]:  # success stays False: the requested problem did not converge
                lk["iters"], lk["solver_ms"] = iters, solver_ms
                return self._result("fallback_lane_keep", f"lane_keep: {lk['status']} (target: {status})" + note,
                                    False, True, lk, ref_k, target, pred, t_start)
            status = f"{status}; lane_keep: {lk['status']}"
        return self._fallback(scene, target, ref, status + note, first["success"], solver_ms, iters, t_start,
                              (first["modes"], first["slots"], pred))

    def _attempt(self, scene: Scene, ref: Reference, pred: Prediction, u_prev: np.ndarray, v_max: float, solver,
                 cold: bool) -> dict:
        """Choose the obstacle rows for ``ref``, solve, re-simulate and check the plan; never raises."""
        cfg, nlp = self.cfg, self.nlp
        N, T = cfg.horizon_steps, cfg.dt_s
        ego = scene.ego
        modes, slots, A, (As, bS), b, doomed = obstacle_rows(cfg, nlp.S, scene, ref, pred, u_prev, v_max)
        out = {"ok": False, "doomed": doomed, "modes": modes, "slots": slots, "iters": 0, "solver_ms": 0.0,
               "success": False}
        if doomed:  # a behind/ahead row that no admissible speed profile can meet: skip the solver
            out["status"] = "infeasible_precheck"
            return out
        lo_y, hi_y = self._road_band(scene)
        p = np.concatenate([[0.0, ego.y, ego.heading, u_prev[0], u_prev[1]], ref.zeta_des - [ego.x, 0, 0],
                            ref.x[1:] - ego.x, ref.y[1:], A.reshape(-1), As.reshape(-1)])
        lbg, ubg = nlp.lbg0.copy(), nlp.ubg0.copy()
        if nlp.M:
            lbg[nlp.obs_idx.reshape(-1)] = b.reshape(-1)
            ubg[nlp.obs_idx.reshape(-1)] = np.inf
        if nlp.S:
            lbg[nlp.stop_idx.reshape(-1)] = bS.reshape(-1)
            ubg[nlp.stop_idx.reshape(-1)] = np.inf
        lbw, ubw = nlp.lbw.copy(), nlp.ubw.copy()
        o = nlp.NU  # column of x in a stage row [Δu, z]
        lbw[:, o + 3], ubw[:, o + 3] = 0.0, v_max  # 0 ≤ v ≤ v_max
        if nlp.soft:  # the road band as rows relaxed by σ
            lbg[nlp.road_idx[:, 0]], lbg[nlp.road_idx[:, 1]] = lo_y, -hi_y
            ubg[nlp.road_idx.reshape(-1)] = np.inf
        else:
            lbw[:, o + 1], ubw[:, o + 1] = lo_y, hi_y  # road band
        w0, lam_g0, lam_w0 = self._initial_guess(scene, ref, u_prev, lbw, ubw, cold=cold)
        if nlp.soft:  # σ of the initial guess: its largest row violation per step (a feasible start)
            w0 = self._slack_guess(w0, A, b, As, bS, lo_y, hi_y)
        args = dict(x0=w0, p=p, lbx=lbw.reshape(-1), ubx=ubw.reshape(-1), lbg=lbg, ubg=ubg)
        if lam_g0 is not None and cfg.warm_start == "primal_dual" and not cold:
            args["lam_g0"], args["lam_x0"] = lam_g0, lam_w0
        t0 = time.perf_counter()
        sol = solver(**args)
        out["solver_ms"] = (time.perf_counter() - t0) * 1e3
        self._last_call = (args, float(sol["f"]))
        stats = solver.stats()
        success = bool(stats.get("success", False))
        status = str(stats.get("return_status", "unknown"))
        self._calls[0] += 1
        self._calls[1] += int(success)
        if cfg.solver == "fatrop":
            status = f"fatrop:{status}" + ("" if success else " (failed)")
        out.update(success=success, status=status, iters=int(stats.get("iter_count", -1)))
        W = np.asarray(sol["x"], dtype=float).reshape(N, nlp.NU + nlp.NZ)
        if success and nlp.soft and np.all(np.isfinite(W)):
            out["slack_m"] = slack = float(np.max(W[:, o + 5]))
            if slack > cfg.slack_tol_m:  # the hard NLP is infeasible: this relaxed plan is never applied
                out["status"] = f"slack {slack:.3g} m ({status})"
                return out
        if success and np.all(np.isfinite(W)):
            # re-simulate the planned inputs with the env's own model (= the NLP's states to solver tolerance)
            controls = np.clip(W[:, o + 3:o + 5], [0.0, -cfg.steer_max_rad], [v_max, cfg.steer_max_rad])
            sim = bicycle_rollout([ego.x, ego.y, ego.heading], controls, T, cfg.wheelbase_m)
            ok, min_clear = check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
            if ok or not cfg.verify:
                out.update(ok=True, W=W, sol=sol, controls=controls, sim=sim, min_clear=min_clear,
                           activity=self._activity(W, lbw, ubw, np.asarray(sol["g"]).reshape(-1), lbg))
            else:
                out["status"] = f"unsafe_plan ({status})"
        return out

    def _result(self, kind: str, status: str, success: bool, fallback: bool, att: dict, ref: Reference,
                target: np.ndarray, pred: Prediction, t_start: float) -> PlanResult:
        self._remember(self._scene_now, att["W"], att["sol"])
        return PlanResult(kind, status, success, fallback, True, (time.perf_counter() - t_start) * 1e3,
                          att["solver_ms"], att["iters"], att["controls"], att["sim"], ref, target, att["modes"],
                          att["slots"], self._boxes(pred, att["slots"]), att["activity"], float(att["min_clear"]))

    def _boxes(self, pred: Prediction, slots: np.ndarray) -> np.ndarray:
        N = self.cfg.horizon_steps
        out = np.full((len(slots), N, 4), np.nan)
        idx = {int(i): k for k, i in enumerate(pred.ids)}
        ks = np.array([idx.get(int(pid), -1) if pid >= 0 else -1 for pid in slots], dtype=int)
        ok = ks >= 0
        if ok.any():
            k = ks[ok]
            out[ok] = np.stack([pred.xmin[k], pred.xmax[k], pred.ymin[k], pred.ymax[k]], axis=-1)
        return out

    def _activity(self, W, lbw, ubw, g, lbg) -> dict:
        """How many constraints bind at the plan (within 1e-3 of their bound)."""
        tol = 1e-3
        nlp = self.nlp

        o = nlp.NU
        cols = [0, 1, o + 1, o + 3, o + 4]  # Δv, Δδ, y (road band), v, δ
        vals, lo, hi = W[:, cols], lbw[:, cols], ubw[:, cols]
        hit = ((np.abs(vals - lo) < tol) | (np.abs(vals - hi) < tol)).sum(axis=0)
        out = {"rate": int(hit[0] + hit[1]), "road": int(hit[2]), "speed": int(hit[3]), "steer": int(hit[4])}
        if nlp.soft:  # the road band's rows
            r = nlp.road_idx.reshape(-1)
            out["road"] = int(np.sum(np.abs(g[r] - lbg[r]) < tol))
        if nlp.extra_idx.size:
            e = nlp.extra_idx
            out["extra"] = int(np.sum((np.abs(g[e] - lbg[e]) < tol) | (np.abs(g[e] - nlp.ubg0[e]) < tol)))
        if nlp.M or nlp.S:
            obs = np.concatenate([nlp.obs_idx.reshape(-1), nlp.stop_idx.reshape(-1)]).astype(int)  # plain, safe-stop
            used = obs[np.isfinite(lbg[obs])]
            out["obstacle_rows"] = int(used.size)
            out["obstacle"] = int(np.sum(np.abs(g[used] - lbg[used]) < tol)) if used.size else 0
        else:
            out["obstacle_rows"] = out["obstacle"] = 0
        return out


    def _initial_guess(self, scene: Scene, ref: Reference, u_prev: np.ndarray, lbw: np.ndarray, ubw: np.ndarray,
                       cold: bool = False):
        """Shifted previous solution if it continues the current episode, else a rollout towards the reference."""
        cfg, nlp = self.cfg, self.nlp
        N, T = cfg.horizon_steps, cfg.dt_s
        ego = scene.ego
        prev = self._prev
        o = nlp.NU
        if (cfg.standstill_cold_start and prev is not None and np.max(prev["W"][:, o + 3]) < STANDSTILL_MPS
                and ref.v[-1] >= STANDSTILL_MPS):
            prev = None  # a standing plan is a stationary point of the NLP at v = 0: start cold instead
        if cfg.warm_start != "none" and prev is not None and not cold:
            k = int(round((scene.time_s - prev["time_s"]) / T))
            if 1 <= k < N:
                Wp = prev["W"]
                zk = Wp[k - 1, o:o + 3] + [prev["x"], 0, 0]  # predicted ego pose at step k vs now
                if abs(zk[0] - ego.x) < 1.0 and abs(zk[1] - ego.y) < 0.5 and abs(zk[2] - ego.heading) < 0.1:
                    W = np.zeros_like(Wp)
                    W[: N - k] = Wp[k:]
                    x, y, phi, v, d = Wp[-1, o:o + 5].tolist()
                    for r in range(N - k, N):  # tail: hold the last input
                        x, y, phi = step_scalar(x, y, phi, v, d, T, cfg.wheelbase_m)
                        W[r, o:o + 5] = x, y, phi, v, d
                    W[:, o] -= ego.x - prev["x"]
                    # the first Δu is relative to the input actually applied now
                    W[0, 0:2] = W[0, o + 3:o + 5] - u_prev
                    W = np.clip(W, lbw, ubw)
                    lam_g = lam_x = None
                    if cfg.warm_start == "primal_dual" and prev.get("lam_g") is not None:
                        lam_g = self._shift_rows(prev["lam_g"], k)
                        lx = prev["lam_x"]
                        lam_x = np.vstack([lx[k:], np.repeat(lx[-1:], k, axis=0)]).reshape(-1)
                    return W.reshape(-1), lam_g, lam_x
        # cold start: follow the reference speed, steering decaying to 0 (within the rate limits)
        W = np.zeros((N, nlp.NU + nlp.NZ))
        o = nlp.NU
        x, y, phi = 0.0, float(ego.y), float(ego.heading)
        vprev, dprev = float(u_prev[0]), float(u_prev[1])
        dv_lo, dv_hi = -cfg.decel_max_mps2 * T, cfg.accel_max_mps2 * T
        for r, vr in enumerate(ref.v[1:].tolist()):
            v = min(max(vr, vprev + dv_lo), vprev + dv_hi)
            d = dprev * 0.7
            x, y, phi = step_scalar(x, y, phi, v, d, T, cfg.wheelbase_m)
            W[r, 0:2] = v - vprev, d - dprev
            W[r, o:o + 5] = x, y, phi, v, d
            vprev, dprev = v, d
        W = np.clip(W, lbw, ubw)
        return W.reshape(-1), None, None

    def _slack_guess(self, w0: np.ndarray, A: np.ndarray, b: np.ndarray, As: np.ndarray, bS: np.ndarray,
                     lo_y: float, hi_y: float) -> np.ndarray:
        """The initial guess with σ_i (and s_i) = the largest violation of step i's relaxed rows at it, + 1e-3 m."""
        nlp = self.nlp
        o = nlp.NU
        W = w0.reshape(nlp.N, nlp.NU + nlp.NZ).copy()
        x, y, phi, v = W[:, o], W[:, o + 1], W[:, o + 2], W[:, o + 3]
        sabs = np.sqrt(phi**2 + SABS_EPS**2)
        viol = np.maximum(lo_y - y, y - hi_y)
        if nlp.M:
            rows = A[..., 0] * x[:, None] + A[..., 1] * y[:, None] + A[..., 2] * sabs[:, None]
            viol = np.maximum(viol, np.max(np.where(np.isfinite(b), b - rows, -np.inf), axis=1))
        if nlp.S:
            rows = As[..., 0] * x[:, None] + As[..., 1] * sabs[:, None] + As[..., 2] * (v**2)[:, None]
            viol = np.maximum(viol, np.max(np.where(np.isfinite(bS), bS - rows, -np.inf), axis=1))
        W[:, o + 5] = W[:, 2] = np.maximum(viol, 0.0) + 1e-3
        return W.reshape(-1)

    def _shift_rows(self, lam_g: np.ndarray, k: int) -> np.ndarray:
        """Constraint multipliers shifted by k stages (the tail repeats the last stage's)."""
        nlp = self.nlp
        N, NZ = nlp.N, nlp.NZ
        out = lam_g.copy()  # rows not shifted below (the extra constraint's) keep their multipliers
        gap = [np.arange(NZ)] + [nlp.obs_start[i - 1] - NZ + np.arange(NZ) for i in range(1, N)]
        for i in range(N):
            out[gap[i]] = lam_g[gap[min(i + k, N - 1)]]
        for idx in (nlp.obs_idx, nlp.stop_idx, nlp.road_idx):
            if idx.shape[1]:
                for i in range(N):
                    out[idx[i]] = lam_g[idx[min(i + k, N - 1)]]
        return out

    def _remember(self, scene: Scene, W: np.ndarray, sol: dict | None) -> None:
        dual = sol is not None and self.cfg.warm_start == "primal_dual"
        o = self.nlp.NU
        self._prev = {"time_s": float(scene.time_s), "x": float(scene.ego.x), "W": W.copy(),
                      "controls": W[:, o + 3:o + 5].copy(),
                      "lam_g": np.asarray(sol["lam_g"], dtype=float).reshape(-1) if dual else None,
                      "lam_x": np.asarray(sol["lam_x"], dtype=float).reshape(self.cfg.horizon_steps, -1) if dual else None}

    # -- fallback -----------------------------------------------------------------------------------
    def _fallback(self, scene, target, ref, status, success, solver_ms, iters, t_start, rows) -> PlanResult:
        cfg = self.cfg
        N, T, M = cfg.horizon_steps, cfg.dt_s, cfg.max_obstacles
        ego = scene.ego
        modes, slots = (rows[0], rows[1]) if rows else (np.zeros((M, N), int), np.full(M, -1, int))
        pred = rows[2] if rows else self._predict(scene)
        boxes = self._boxes(pred, slots)
        x0 = np.array([ego.x, ego.y, ego.heading])
        v_max = self._v_max(scene)
        prev = self._prev
        if prev is not None:
            k = int(round((scene.time_s - prev["time_s"]) / T))
            if 1 <= k < N:
                ctrl = np.vstack([prev["controls"][k:], np.repeat(prev["controls"][-1:], k, axis=0)])
                if self._controls_ok(ctrl, ego, v_max):
                    sim = bicycle_rollout(x0, ctrl, T, cfg.wheelbase_m)
                    ok, mc = check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
                    if ok and self._road_ok(sim, scene):
                        # the shifted plan becomes the "previous" one: a further failure shifts it again
                        self._remember(scene, self._w_from(ctrl, x0, ego), None)
                        return PlanResult("fallback_shifted", status, success, True, True,
                                          (time.perf_counter() - t_start) * 1e3, solver_ms, iters, ctrl, sim, ref,
                                          target, modes, slots, boxes, {}, mc)
        ctrl, sim, ok, mc = self._verified_brake(scene, pred, x0)
        self._prev = None
        return PlanResult("fallback_brake", status, success, True, bool(ok), (time.perf_counter() - t_start) * 1e3,
                          solver_ms, iters, ctrl, sim, ref, target, modes, slots, boxes, {}, mc)

    def _verified_brake(self, scene: Scene, pred: Prediction, x0: np.ndarray):
        """The emergency brake to apply: (controls (N_p, 2), states (N_p+1, 3), keeps the clearances, min gap m).

        Each candidate of :meth:`_brake_targets` is re-simulated and checked against ``pred`` (the same
        predictions, reachable sets included, that a solved plan is checked against); the first that keeps
        every clearance is applied. When none does: 'verified' holds the lateral position (the candidate at
        the current y: no unverified lateral move, so never one into a pedestrian's reachable set);
        'clearest' takes the largest smallest gap; 'nearest' has one candidate only.
        """
        cfg, T = self.cfg, self.cfg.dt_s
        targets = self._brake_targets(scene)
        tried = []
        for y_t in targets:
            ctrl = emergency_brake(scene, cfg, y_target=y_t)
            sim = bicycle_rollout(x0, ctrl, T, cfg.wheelbase_m)
            ok, mc = check_plan(sim, scene, pred, cfg.margin_lon_m - 1e-3, cfg.margin_lat_m - 1e-3)
            if ok:
                return ctrl, sim, True, mc
            tried.append((ctrl, sim, False, mc))
        if cfg.fallback_lateral == "verified":
            return tried[1]  # the current y (see _brake_targets)
        return max(tried, key=lambda c: c[3])  # the largest gap (the first of equals)

    def _brake_targets(self, scene: Scene) -> list[float]:
        """Lateral targets the emergency brake may steer to, in order of preference (m).

        'nearest': the nearest lane centre only; 'clearest' and 'verified': the nearest lane centre (brake in
        lane), the current y (hold the lateral position, e.g. half-way into a lane change next to a car), the
        second-nearest centre (on a one-lane road the current y twice).
        """
        ego = scene.ego
        centres = np.asarray(scene.lane_centers, dtype=float) if scene.lane_centers else np.array([ego.y])
        order = np.argsort(np.abs(centres - ego.y), kind="stable")
        out = [float(centres[order[0]])]
        if self.cfg.fallback_lateral in ("clearest", "verified"):
            lo, hi = self._road_band(scene)
            out.append(float(np.clip(ego.y, lo, hi)))
            out.append(float(centres[order[1]]) if len(order) > 1 else out[-1])
        return out

    def _w_from(self, ctrl: np.ndarray, x0: np.ndarray, ego) -> np.ndarray:
        cfg = self.cfg
        sim = bicycle_rollout(x0, ctrl, cfg.dt_s, cfg.wheelbase_m)
        o = self.nlp.NU
        W = np.zeros((len(ctrl), o + self.nlp.NZ))
        W[:, 0:2] = ctrl - np.vstack([[ego.speed, ego.steering], ctrl[:-1]])
        W[:, o:o + 3] = sim[1:] - [x0[0], 0, 0]
        W[:, o + 3:o + 5] = ctrl
        return W

    def _controls_ok(self, ctrl: np.ndarray, ego, v_max: float) -> bool:
        cfg, T = self.cfg, self.cfg.dt_s
        du = ctrl - np.vstack([[ego.speed, ego.steering], ctrl[:-1]])
        tol = 1e-6
        return bool(np.all(du[:, 0] >= -cfg.decel_max_mps2 * T - tol) and np.all(du[:, 0] <= cfg.accel_max_mps2 * T + tol)
                    and np.all(np.abs(du[:, 1]) <= cfg.steer_rate_max_radps * T + tol)
                    and np.all(ctrl[:, 0] >= -tol) and np.all(ctrl[:, 0] <= v_max + tol)
                    and np.all(np.abs(ctrl[:, 1]) <= cfg.steer_max_rad + tol))

    def _road_ok(self, sim: np.ndarray, scene: Scene) -> bool:
        lo, hi = self._road_band(scene)
        return bool(np.all(sim[1:, 1] >= lo - 1e-6) and np.all(sim[1:, 1] <= hi + 1e-6)
                    and np.all(np.abs(sim[1:, 2]) <= self.cfg.heading_max_rad + 1e-6))
