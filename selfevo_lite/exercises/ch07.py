"""Chapter 7 exercises: sensor signals from logged states, and a scenario of your own.

| exercise | the student writes | checked against |
|---|---|---|
| ``ch07.sensor_signals`` | ``sensor_signals(t, heading, speed) -> (yaw_rate, a_lat)``: arrays (K−1,) in rad/s and m/s² | :func:`selfevo_lite.study.episode_log.sensor_traces` (r_k = (φ_k − φ_{k−1})/Δt_k, a_y,k = v_k r_k) |
| ``ch07.two_pedestrians`` | ``two_pedestrians(seed) -> dict``: a :class:`~selfevo_lite.sim.scenarios.ScenarioEnv` config with two sudden pedestrians | the config alone: deterministic, valid, both cross a non-reacting ego's path, each leaves an attentive driver (0.5 s, 5 m/s²) room to stop |
"""

from __future__ import annotations

import json

import numpy as np

from selfevo_lite.exercises.grader import Case, GradeError, exercise, expect_close


# ------------------------------------------------------------------------------------------ sensor signals
def _want(t, heading, speed):
    t, phi, v = (np.asarray(a, dtype=float) for a in (t, heading, speed))
    r = np.diff(np.unwrap(phi)) / np.diff(t)
    return r, v[1:] * r


def _call_signals(f, t, heading, speed):
    out = f(np.array(t, dtype=float), np.array(heading, dtype=float), np.array(speed, dtype=float))
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise GradeError(f"return a pair (yaw_rate, a_lat) of arrays, got {type(out).__name__}"
                         + (f" of length {len(out)}" if hasattr(out, "__len__") else ""))
    return np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=float)


def _compare_signals(f, t, heading, speed, what, atol=1e-6):
    r, ay = _call_signals(f, t, heading, speed)
    wr, way = _want(t, heading, speed)
    K = len(t)
    for got, want, name in ((r, wr, "yaw rate"), (ay, way, "lateral acceleration")):
        if got.shape == (K,):
            raise GradeError(f"{what}: {name} has {K} values; differences of K = {K} samples give K − 1 = {K - 1} "
                             "(drop the first sample instead of padding)")
    if r.shape == wr.shape and np.allclose(r, np.degrees(wr), atol=atol, rtol=1e-6) and np.abs(wr).max() > 1e-6:
        raise GradeError(f"{what}: your yaw rate is the right one in deg/s; the exercise asks for rad/s")
    if r.shape == wr.shape and not np.allclose(r, wr, atol=atol) and np.allclose(
            r, np.diff(np.asarray(heading, float)) / np.diff(np.asarray(t, float)), atol=atol):
        raise GradeError(f"{what}: the heading jumps by 2π where it wraps through ±π; unwrap it first "
                         "(np.unwrap) so the yaw rate stays small")
    if r.shape == wr.shape and not np.allclose(r, wr, atol=atol) and np.allclose(
            r, np.diff(np.unwrap(np.asarray(heading, float))) / 0.1, atol=atol):
        raise GradeError(f"{what}: take Δt from the time stamps t (here Δt = {np.diff(t)[0]:g} s), not a fixed 0.1 s")
    expect_close(r, wr, f"{what}: yaw rate r_k = (φ_k − φ_(k−1)) / Δt_k (rad/s)", atol=atol)
    v = np.asarray(speed, dtype=float)
    if ay.shape == way.shape and not np.allclose(ay, way, atol=atol) and np.allclose(ay, v[:-1] * wr, atol=atol):
        raise GradeError(f"{what}: a_lat uses the speed at the *end* of each interval, a_y,k = v_k · r_k "
                         "(speed[1:]); you used speed[:-1]")
    if ay.shape == way.shape and not np.allclose(ay, way, atol=atol) and np.allclose(ay, v[1:] ** 2 * wr, atol=atol):
        raise GradeError(f"{what}: a_lat = v · r (m/s · rad/s = m/s²), not v² · r")
    expect_close(ay, way, f"{what}: lateral acceleration a_y,k = v_k · r_k (m/s²)", atol=atol)


def _case_recorded(f):
    from selfevo_lite.study.episode_log import record_episode, sensor_traces

    log = record_episode("rule", "real_vehicle_test", 0)
    e = log.ego()
    s = sensor_traces(log)
    _compare_signals(f, e["t"], e["heading"], e["speed"], "the rule driver's real_vehicle_test episode", atol=1e-6)
    r, ay = _call_signals(f, e["t"], e["heading"], e["speed"])
    expect_close(np.degrees(r), s["yaw_rate_dps"], "recorded episode: yaw rate vs episode_log.sensor_traces", atol=1e-6)
    expect_close(ay, s["accel_lat_mps2"], "recorded episode: a_lat vs episode_log.sensor_traces", atol=1e-6)


@exercise("ch07.sensor_signals", doc="yaw rate and lateral acceleration from logged heading and speed",
          objective="derive sensor signals from a state log: finite differences over the logged time stamps, "
                    "angle unwrapping, units",
          difficulty=2, minutes=15,
          forbidden=("selfevo_lite.study.episode_log:sensor_traces", "selfevo_lite.study.episode_log:yaw_rate",
                     "selfevo_lite.study.episode_log:lateral_acceleration"))
def _sensor_cases():
    T = 0.1
    t = np.arange(0, 41) * T

    def straight(f):
        _compare_signals(f, t, np.zeros_like(t), np.full_like(t, 10.0), "straight at 10 m/s")

    def steady(f):
        _compare_signals(f, t, 0.2 * t, np.full_like(t, 10.0), "steady turn ω = 0.2 rad/s at 10 m/s")

    def braking_turn(f):
        v = np.linspace(12.0, 4.0, len(t))
        phi = 0.3 * np.sin(0.8 * t)
        _compare_signals(f, t, phi, v, "braking through an S-bend")

    def other_dt(f):
        t2 = np.arange(0, 41) * 0.05
        _compare_signals(f, t2, 0.1 * t2 ** 2, np.full_like(t2, 8.0), "sampled every 0.05 s")

    def wraps(f):
        phi = np.pi - 0.05 + 0.02 * np.arange(len(t))
        phi = (phi + np.pi) % (2 * np.pi) - np.pi  # a heading logged in (−π, π]
        _compare_signals(f, t, phi, np.full_like(t, 5.0), "heading logged in (−π, π], passing through ±π")

    return [
        Case("straight line: zero yaw rate and a_lat", straight),
        Case("steady turn", steady),
        Case("braking S-bend (speed changes)", braking_turn),
        Case("Δt from the time stamps", other_dt),
        Case("heading wraps through ±π", wraps),
        Case("a recorded episode, against episode_log.sensor_traces", _case_recorded, time_limit_s=60.0),
    ]


# ------------------------------------------------------------------------------------------ two pedestrians
def _config(f, seed):
    cfg = f(seed)
    if not isinstance(cfg, dict):
        raise GradeError(f"two_pedestrians({seed}) must return a config dict, got {type(cfg).__name__}")
    return cfg


def _env(cfg, what):
    from selfevo_lite.sim.scenarios import ScenarioEnv

    try:
        return ScenarioEnv(dict(cfg), record=True)
    except ValueError as exc:
        raise GradeError(f"{what}: ScenarioEnv rejects the config: {exc}") from None


def _peds(cfg):
    sc = cfg.get("scripted") or {}
    return list(sc.get("pedestrians") or [])


def _case_valid(f):
    for seed in (0, 1):
        cfg = _config(f, seed)
        env = _env(cfg, f"seed {seed}")
        env.reset(seed=seed)
        peds = _peds(cfg)
        if len(peds) != 2:
            raise GradeError(f"seed {seed}: expected 2 scripted pedestrians in cfg['scripted']['pedestrians'], "
                             f"got {len(peds)}")
        xs = sorted(float(p["x_m"]) for p in peds)
        start = env.env_cfg.ego_start_x_m
        if xs[0] < start + 40.0 or xs[1] > env.env_cfg.road_length_m - 20.0:
            raise GradeError(f"seed {seed}: crossings at x = {xs}: put them between {start + 40:.0f} m (40 m ahead of "
                             f"the ego's start) and {env.env_cfg.road_length_m - 20:.0f} m")
        if xs[1] - xs[0] < 30.0:
            raise GradeError(f"seed {seed}: the crossings are {xs[1] - xs[0]:.1f} m apart; make it at least 30 m so "
                             "the two events are distinct (and a stop for the first still leaves room to react to the second)")


def _case_deterministic(f):
    a = json.dumps(_config(f, 7), sort_keys=True, default=str)
    b = json.dumps(_config(f, 7), sort_keys=True, default=str)
    if a != b:
        raise GradeError("two_pedestrians(7) returned two different configs: draw placements from "
                         "np.random.default_rng(seed), not from a global random state")
    c = json.dumps(_config(f, 8), sort_keys=True, default=str)
    if a == c:
        raise GradeError("two_pedestrians(7) and two_pedestrians(8) are identical: let the seed move the "
                         "placements a little (e.g. x ± 5 m) so that evaluation episodes differ")


def _ghost_run(cfg: dict, seed: int):
    """The scenario driven by a ghost ego (no collisions) holding its initial speed and lane: the env after
    the episode, with its frames and events."""
    env = _env(cfg, f"seed {seed}")
    env.reset(seed=seed)
    env.vehicle.collidable = False  # a ghost ego that ignores everything
    v = float(env.vehicle.speed) or 8.0
    for _ in range(3000):
        _, _, term, trunc, _ = env.step_controls([[v, 0.0]])
        if term or trunc:
            break
    return env, v


def _case_cross(f):
    for seed in (0, 1):
        env, v = _ghost_run(_config(f, seed), seed)
        w = env.env_cfg.lane_width_m
        lane_c = env.lane_of(env.frames[0]["ego"]["y"]) * w
        ids = [e["id"] for e in env.events if e["kind"] == "pedestrian_steps_out"]
        if len(set(ids)) < 2:
            raise GradeError(f"seed {seed}: only {len(set(ids))} pedestrian(s) stepped out in front of an ego driving "
                             f"straight at {v:.1f} m/s; is each one a ScriptedPedestrian ahead of the ego?")
        for pid in set(ids):
            x_p = next(e["x"] for e in env.events if e["id"] == pid)
            f_hit = next((fr for fr in env.frames if fr["ego"]["x"] + 2.5 >= x_p - 0.3), None)
            ped = None if f_hit is None else next((p for p in f_hit["parts"] if p[0] == pid), None)
            if ped is None or not (ped[3] + 0.3 > lane_c - w / 2 and ped[3] - 0.3 < lane_c + w / 2):
                raise GradeError(f"seed {seed}: the pedestrian at x = {x_p:.0f} m is not in the ego's lane when a "
                                 "non-reacting ego arrives; the event would test nothing")


#: the attentive driver of the room-to-stop case: reaction time (s) and braking (m/s²)
ATTENTIVE_REACTION_S = 0.5
ATTENTIVE_BRAKE_MPS2 = 5.0


def _case_room_to_stop(f):
    for seed in (0, 1):
        env, _ = _ghost_run(_config(f, seed), seed)
        for out in (e for e in env.events if e["kind"] == "pedestrian_steps_out"):
            fr = next(fr for fr in env.frames if fr["t"] >= out["t"] - 1e-9)
            v = fr["ego"]["speed"]
            gap = out["x"] - 0.3 - (fr["ego"]["x"] + 2.5)
            need = v * ATTENTIVE_REACTION_S + v * v / (2 * ATTENTIVE_BRAKE_MPS2)
            if gap < need:
                raise GradeError(
                    f"seed {seed}: the pedestrian at x = {out['x']:.0f} m steps out {gap:.1f} m ahead of an ego "
                    f"driving {v:.1f} m/s; reacting in {ATTENTIVE_REACTION_S:g} s and braking at "
                    f"{ATTENTIVE_BRAKE_MPS2:g} m/s² needs {need:.1f} m. No driver could avoid her: keep a walking "
                    "speed (about 1–2 m/s) and the step-out rule's brake_mps2, margin_m and reaction_s at their "
                    "defaults (or stricter)")


@exercise("ch07.two_pedestrians",
          doc="build a scenario with two sudden pedestrians: valid, seeded, both in the ego's path, avoidable",
          objective="design a test scenario: turn a safety question (two sudden pedestrians) into a seeded, "
                    "valid config whose events reach the ego and leave it room to stop",
          difficulty=3, minutes=30)
def _two_ped_cases():
    return [
        Case("a valid config with two pedestrians, well placed", _case_valid),
        Case("deterministic in the seed, and seeded", _case_deterministic),
        Case("both pedestrians cross a non-reacting ego's path", _case_cross, time_limit_s=60.0),
        Case("each step-out leaves an attentive driver room to stop", _case_room_to_stop, points=2.0,
             time_limit_s=60.0),
    ]
