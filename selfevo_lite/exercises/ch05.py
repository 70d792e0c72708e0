"""Chapter 5 exercises: the quintic's linear system, and a constraint of your own that binds.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch05.quintic`` | ``quintic(p0, v0, a0, p1, v1, a1, T) -> c (6,)`` | the six boundary conditions, :func:`selfevo_lite.rho.quintic` |
| ``ch05.lateral_accel`` | ``lateral_accel_constraint(state, control) -> (expr, lower, upper)`` | a_y = v² tan δ_f / L within ±A_LAT_MAX in the real RHO; the plan must respect it and it must bind |
"""

from __future__ import annotations

import math

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, answer, case_rng, diagnosis, exercise, expect_close

#: the lateral acceleration limit of the exercise (m/s²)
A_LAT_MAX = 2.0
#: the wheelbase the RHO uses (m)
WHEELBASE = 2.5


# ------------------------------------------------------------------------------------------ quintic
def _poly(c, t, d=0):
    c = np.asarray(c, dtype=float)
    if d == 0:
        return sum(c[k] * t**k for k in range(6))
    if d == 1:
        return sum(k * c[k] * t ** (k - 1) for k in range(1, 6))
    return sum(k * (k - 1) * c[k] * t ** (k - 2) for k in range(2, 6))


def _check_quintic(f, bc, what):
    from selfevo_lite.rho import quintic

    got = f(*bc)
    try:
        c = np.asarray(got, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise GradeError(f"{what}: return the 6 coefficients c_0..c_5 as an array, got {got!r}") from None
    if c.shape != (6,):
        raise GradeError(f"{what}: expected 6 coefficients c_0..c_5, got shape {np.shape(got)}")
    p0, v0, a0, p1, v1, a1, T = bc
    names = ("p(0)", "ṗ(0)", "p̈(0)", "p(T)", "ṗ(T)", "p̈(T)")
    vals = (_poly(c, 0.0), _poly(c, 0.0, 1), _poly(c, 0.0, 2), _poly(c, T), _poly(c, T, 1), _poly(c, T, 2))
    for name, val, want in zip(names, vals, (p0, v0, a0, p1, v1, a1)):
        if not abs(val - want) <= 1e-6 * (1 + abs(want)):
            raise GradeError(f"{what}: your polynomial has {name} = {val:.6g}, the boundary condition is {want:g} "
                             f"(T = {T:g} s; do the rows of your system use the powers of T?)")
    expect_close(c, quintic(*bc), f"{what}: coefficients", atol=1e-6, rtol=1e-6)


@exercise("ch05.quintic", doc="solve the quintic's 6×6 linear system",
          objective="write the six boundary conditions of a quintic as a linear system in its "
                    "coefficients and solve it for any duration T",
          difficulty=2, minutes=20, forbidden=("selfevo_lite.rho:quintic",))
def _quintic_cases():
    rng = case_rng(5)
    rand = [tuple(rng.uniform(-8, 8, 6)) + (float(rng.uniform(0.5, 4.0)),) for _ in range(20)]
    return [
        Case("rest to rest over 1 s (minimum jerk)", lambda f: _check_quintic(f, (0, 0, 0, 1, 0, 0, 1.0), "rest to rest")),
        Case("a lane change over T_c = 2 s", lambda f: _check_quintic(f, (4.0, 0.3, 0.0, 8.0, 0.0, 0.0, 2.0),
                                                                     "lane change 4 → 8 m")),
        Case("a speed change with initial acceleration", lambda f: _check_quintic(f, (0.0, 10.0, 1.5, 26.0, 14.0, 0.0, 2.0),
                                                                                 "longitudinal 10 → 14 m/s")),
        Case("20 random boundary conditions", lambda f: [_check_quintic(f, bc, f"random case {i}")
                                                        for i, bc in enumerate(rand)], points=2.0),
    ]


# ------------------------------------------------------------------------------------------ constraint
_CACHE: dict = {}


def _lane_change_scene():
    from selfevo_lite.scene import EgoView, Scene

    return Scene(0.0, EgoView(20.0, 0.0, 0.0, 12.0), (), -2.0, 10.0, (0.0, 4.0, 8.0), 4.0)


def _a_lat(controls):
    c = np.asarray(controls, dtype=float)
    return c[:, 0] ** 2 * np.tan(c[:, 1]) / WHEELBASE


def _free_plan():
    if "free" not in _CACHE:
        from selfevo_lite import rho

        _CACHE["free"] = rho.RecedingHorizonOptimizer().solve(_lane_change_scene(), 12.0, 4.0)
    return _CACHE["free"]


def _expression(f):
    import casadi as ca

    state, control = ca.SX.sym("state", 3), ca.SX.sym("control", 2)
    out = f(state, control)
    if not (isinstance(out, (tuple, list)) and len(out) == 3):
        raise GradeError(f"return a tuple (expression, lower, upper), got {type(out).__name__}")
    expr, lo, hi = out
    try:
        fun = ca.Function("student", [state, control], [ca.vertcat(expr)])
    except Exception as exc:  # numpy functions on CasADi symbols, etc.
        raise GradeError(f"your expression is not a CasADi expression of (state, control): {exc}; "
                         "use casadi functions (ca.tan), not numpy's") from None
    return fun, lo, hi


def _check_value(f):
    fun, _, _ = _expression(f)
    rng = case_rng(6)
    for _ in range(10):
        s = rng.uniform([-5, -2, -0.3], [50, 10, 0.3])
        u = rng.uniform([0, -0.4], [20, 0.4])
        got = np.asarray(fun(s, u), dtype=float).reshape(-1)
        want = u[0] ** 2 * math.tan(u[1]) / WHEELBASE
        if got.shape != (1,):
            raise GradeError(f"one row per step expected (the lateral acceleration), got {got.shape[0]} rows")
        if abs(got[0] - want) > 1e-6 * (1 + abs(want)):
            why = diagnosis(got[0], want)
            raise GradeError(f"at v = {u[0]:.2f} m/s, δ_f = {u[1]:.3f} rad your expression gives {got[0]:.4f}, which is "
                             "not the lateral acceleration" + (f" — {why}" if why else "")
                             + answer(f"; a_y = v² tan(δ_f) / L = {want:.4f} m/s² (L = {WHEELBASE} m)"))


def _check_bounds(f):
    _, lo, hi = _expression(f)
    expect_close([float(np.asarray(lo).reshape(-1)[0]), float(np.asarray(hi).reshape(-1)[0])],
                 [-A_LAT_MAX, A_LAT_MAX], "bounds (lower, upper) on a_y in m/s²")


def _check_binds(f):
    from selfevo_lite import rho

    opt = rho.RecedingHorizonOptimizer(extra_constraint=f)
    plan = opt.solve(_lane_change_scene(), 12.0, 4.0)
    if plan.status != "optimal":
        raise GradeError(f"with your constraint the lane change was not solved: {plan.status} ({plan.solver_status})")
    a = _a_lat(plan.controls)
    free = _a_lat(_free_plan().controls)
    if np.max(np.abs(free)) <= A_LAT_MAX:  # pragma: no cover - the scene is built to need it
        raise GradeError("internal: the unconstrained lane change does not exceed the limit")
    if np.max(np.abs(a)) > A_LAT_MAX + 1e-3:
        raise GradeError(f"the plan still reaches |a_y| = {np.max(np.abs(a)):.2f} m/s² > {A_LAT_MAX}")
    if np.max(np.abs(a)) < A_LAT_MAX - 0.05 or plan.active.get("extra", 0) == 0:
        raise GradeError(f"the constraint does not bind (max |a_y| = {np.max(np.abs(a)):.2f} m/s², the unconstrained "
                         f"plan reaches {np.max(np.abs(free)):.2f})")


@exercise("ch05.lateral_accel", doc="add a lateral-acceleration constraint to the RHO and watch it bind",
          objective="express a physical limit as a CasADi constraint row of the receding-horizon optimiser "
                    "and check in a solved plan that it binds",
          difficulty=3, minutes=30)
def _constraint_cases():
    return [
        Case("the row is a_y = v² tan(δ_f) / L", _check_value),
        Case(f"the bounds are ±{A_LAT_MAX} m/s²", _check_bounds, points=0.5),
        Case("in the RHO the lane change respects it, and it binds", _check_binds, points=1.5, time_limit_s=60.0),
    ]
