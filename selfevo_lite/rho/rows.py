"""The RHO's obstacle rows: which side of each participant the plan keeps, per step, and the rows' coefficients.

"Which side" is non-convex; it is chosen *before* the solve, per participant and per step, from the quintic
reference (:func:`mode_sequence`), so the NLP needs no integer variables. :func:`obstacle_rows` turns the
choice into the linear rows a_x x + a_y y + a_φ·|φ|~ ≥ b of every prediction step (and the safe-stop rows),
and checks a necessary condition on the reachable x interval (``doomed``: no admissible input meets a row).
"""

from __future__ import annotations

import math

import numpy as np

from selfevo_lite.rho.config import RHOConfig
from selfevo_lite.rho.nlp import SABS_EPS
from selfevo_lite.rho.predict import follower_mask, Prediction, road_band
from selfevo_lite.rho.reference import Reference
from selfevo_lite.scene import Scene

# mode codes of the obstacle rows
NONE, LEFT, RIGHT, BEHIND, AHEAD = 0, 1, 2, 3, 4
MODE_NAMES = {NONE: "none", LEFT: "left", RIGHT: "right", BEHIND: "behind", AHEAD: "ahead"}
_FORBIDDEN = {(BEHIND, AHEAD), (AHEAD, BEHIND), (LEFT, RIGHT), (RIGHT, LEFT)}


def _lateral_reach(ego, v_hi: np.ndarray, cfg: RHOConfig) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest centre y the ego can reach at steps 1..N (a necessary condition).

    Steer as fast as the rate limit allows towards one side (to ±δ_max), heading clipped to ±φ_max,
    at the largest admissible speed v_hi (more speed never reaches less far sideways).
    """
    N, T, L = cfg.horizon_steps, cfg.dt_s, cfg.wheelbase_m
    rate, dmax, pmax = cfg.steer_rate_max_radps * T, cfg.steer_max_rad, cfg.heading_max_rad
    out = []
    for sign in (-1.0, 1.0):
        y, phi, d = float(ego.y), float(ego.heading), float(ego.steering)
        ys = np.empty(N)
        for k in range(N):
            v = float(v_hi[k])
            d = min(max(d + sign * rate, -dmax), dmax) if sign > 0 else max(min(d - rate, dmax), -dmax)
            y += T * v * math.sin(phi)
            phi = min(max(phi + T * v * math.tan(d) / L, -pmax), pmax)
            ys[k] = y
        out.append(ys)
    return out[0], out[1]


def mode_sequence(relevant: np.ndarray, sat: np.ndarray, can_fall_behind: np.ndarray, ahead0: bool,
                   lat_sep0: bool, side0: int, left_ok: np.ndarray, right_ok: np.ndarray,
                   clear_ahead0: bool = False) -> np.ndarray:
    """One obstacle's row mode per step: a region the reference is in, made consistent over time.

    ``sat`` (4, N) says per step whether the reference lies LEFT / RIGHT / BEHIND / AHEAD of the obstacle
    with the selection margin (several can hold at once). The ego can only move between *adjacent*
    regions: behind ↔ left/right ↔ ahead; behind → ahead (or left → right) at once would mean driving
    through it. A side is only available if the lateral corridor that the other obstacles' side rows and
    the road leave has room for it (``left_ok``/``right_ok``). Step by step:

    * participants behind the ego (other band): keep to our current side (no cutting in front of them)
      unless we are already ahead of them by the margins (``clear_ahead0``) and the reference stays
      ahead (then stay ahead);
    * keep the previous region while the reference is still in it (follow behind until the reference
      is really beside it; once ahead of it, stay ahead);
    * otherwise take a region the reference is in and that the previous one may pass to (sides first);
      a forbidden jump keeps us behind/ahead, or falls behind it when braking allows (left ↔ right:
      it crosses our path), else keeps our side;
    * where the reference collides: keep the previous region, except that from a side we fall behind
      it when braking allows (a pedestrian walking into our lane); the first relevant step falls back
      to "behind" for an obstacle ahead in our band and to our current side otherwise (unless braking can
      put us behind it).
    """
    N = sat.shape[1]
    out = np.zeros(N, int)
    cur = NONE
    codes = (LEFT, RIGHT, BEHIND, AHEAD)

    def side_or_behind(side: int, k: int) -> int:
        ok = left_ok[k] if side == LEFT else right_ok[k]
        return side if ok else BEHIND

    satl = sat.T.tolist()  # (N, 4) booleans in the order of ``codes``
    rel = relevant.tolist()
    lok, rok, cfb = left_ok.tolist(), right_ok.tolist(), can_fall_behind.tolist()
    for k in range(N):
        if not rel[k]:
            continue
        sl, sr, sb, sa = satl[k]
        sl, sr = sl and lok[k], sr and rok[k]
        here = (sl, sr, sb, sa)
        if not ahead0:  # behind us (another band): stay on our side, or ahead if we already are clearly
            m = AHEAD if ((sa and clear_ahead0) or cur == AHEAD) else side0
        elif cur == AHEAD or (cur != NONE and here[cur - 1]):  # stay ahead; keep a region we are still in
            m = cur
        elif sl or sr or sb or sa:
            allowed = [c for c, h in zip(codes, here) if h and (cur == NONE or (cur, c) not in _FORBIDDEN)]
            if allowed:
                m = allowed[0]
            elif cur == BEHIND:
                m = BEHIND
            else:  # left ↔ right: it crosses our path
                m = BEHIND if cfb[k] else side_or_behind(cur, k)
        elif cur in (LEFT, RIGHT):  # the reference collides at this step
            m = BEHIND if cfb[k] else side_or_behind(cur, k)
        elif cur == BEHIND:
            m = BEHIND
        else:
            m = BEHIND if (not lat_sep0 or cfb[k]) else side_or_behind(side0, k)
        out[k] = m
        cur = m
    return out


def obstacle_rows(cfg: RHOConfig, S: int, scene: Scene, ref: Reference, pred: Prediction, u_prev: np.ndarray,
                  v_max: float):
    """Choose up to M participants and, per step, the mode of their row, and fill the NLP's row parameters.

    Args:
        cfg: the optimiser's settings; S: the NLP's safe-stop rows per step (0: none).
        scene, ref, pred: the scene, the quintic reference and the participants' predictions of this solve.
        u_prev: (2,) the input applied now [v (m/s), δ_f (rad)]; v_max: the speed bound (m/s).
    Returns:
        modes (M, N), slot ids (M,), A (N, R, 3), (A_s (N, S, 3), b_s (N, S)) of the safe-stop rows, b (N, R)
        and ``doomed`` (a necessary condition fails: no admissible input meets some row).
    """
    N, M, T, R = cfg.horizon_steps, cfg.max_obstacles, cfg.dt_s, cfg.rows_per_step
    bt = cfg.terminal_brake_mps2
    bo = cfg.decel_max_mps2 if cfg.obstacle_decel_mps2 is None else cfg.obstacle_decel_mps2
    every = cfg.safe_stop == "every_step" and S > 0
    ego = scene.ego
    hx, hy = ego.length / 2, ego.width / 2
    mlon, mlat, sel = cfg.margin_lon_m, cfg.margin_lat_m, cfg.select_margin_m
    A = np.zeros((N, R, 3))
    b = np.full((N, R), -np.inf)
    modes = np.zeros((M, N), int)
    slots = np.full(M, -1, int)
    J = len(pred.ids)
    As, bS = np.zeros((N, S, 3)), np.full((N, S), -np.inf)  # no safe-stop rows yet
    Av = (As, bS)
    if J == 0 or M == 0:
        return modes, slots, A, Av, b, False
    phimax = max(cfg.heading_max_rad, abs(ego.heading))
    # reachable x interval of the ego's centre at steps 1..N (speed bounds and Δv limits)
    i = np.arange(1, N + 1)
    v_lo = np.maximum(0.0, u_prev[0] - cfg.decel_max_mps2 * T * i)
    v_hi = np.minimum(v_max, u_prev[0] + cfg.accel_max_mps2 * T * i)
    cos_lo = np.full(N, math.cos(phimax))
    cos_lo[0] = math.cos(ego.heading)
    x_lo = np.cumsum(T * v_lo * cos_lo)
    x_hi = np.cumsum(T * v_hi)
    ext_x = hx + hy * math.sin(phimax)  # ego half extent along x at any admissible heading
    reach_lon = (pred.xmax + mlon + ext_x >= x_lo[None]) & (pred.xmin - mlon - ext_x <= x_hi[None])
    # the participant's worst-case stopping point: its rear now plus v_o|v_o|/(2 b_o) (it brakes at b_o from now)
    # or, keeping its speed to step i and braking then, its rear at i plus the same distance (J, N)
    brake_o = pred.vx * np.abs(pred.vx) / (2.0 * bo)
    stop_now = pred.xmin[:, 0] - pred.vx * T + brake_o
    stop_cv = pred.xmin + brake_o[:, None]
    if every:  # ahead of us, its stopping point within our own (braking at b from the fastest state): rows needed
        # (a pedestrian predicted by her reachable set also walks v_p·v/b towards us while we brake)
        walk_v = pred.reach_mps[:, None] * (v_hi / bt)[None]
        reach_stop = (stop_now - mlon - ext_x)[:, None] <= (x_hi + v_hi**2 / (2.0 * bt))[None] + walk_v
        reach_lon = reach_lon | (reach_stop & (pred.px0 > 0.0)[:, None])
    reach_lat = (pred.ymin - mlat <= scene.l_max) & (pred.ymax + mlat >= scene.l_min)
    followers = follower_mask(scene, pred)
    relevant = reach_lon & reach_lat & ~followers[:, None]
    cand = np.nonzero(relevant.any(axis=1))[0]
    if cand.size == 0:
        return modes, slots, A, Av, b, False
    lat_sep0_all = np.abs(pred.py0 - ego.y) >= pred.ey + hy + mlat
    locked = (pred.px0 <= 0.0) & lat_sep0_all  # behind us in another band: they keep us on our side
    cand = cand[np.argsort(np.abs(pred.px0[cand]), kind="stable")][:M]
    cand = cand[np.argsort(~locked[cand], kind="stable")]  # side-locked ones first: they shape the corridor
    xr = ref.x[1:] - ego.x
    yr = ref.y[1:]
    pr = np.sqrt(ref.phi[1:] ** 2 + SABS_EPS**2)  # the reference's |φ| as the rows see it
    can_fall_behind_all = x_lo[None] + ext_x + mlon + sel <= pred.xmin
    if every:  # and, braking hardest, be able to stop behind its worst-case stopping point there
        can_fall_behind_all &= ((x_lo + v_lo**2 / (2.0 * bt))[None] + pred.reach_mps[:, None] * (v_lo / bt)[None]
                                + ext_x + mlon + sel <= np.minimum(stop_now[:, None], stop_cv))
    lo_c, hi_c = road_band(scene, cfg.margin_road_m)  # the lateral corridor of the ego's centre, per step
    lo_c, hi_c = np.full(N, lo_c), np.full(N, hi_c)
    y_reach_lo, y_reach_hi = _lateral_reach(ego, v_hi, cfg)  # where steering can take us at all
    room = 0.1 + hx * SABS_EPS
    A_s = np.zeros((M, N, 3))
    b_s = np.full((M, N), -np.inf)
    for s, j in enumerate(cand):
        slots[s] = pred.ids[j]
        xmin, xmax, ymin, ymax = pred.xmin[j], pred.xmax[j], pred.ymin[j], pred.ymax[j]
        y_left = ymin - mlat - hy   # largest centre y left of it
        y_right = ymax + mlat + hy  # smallest centre y right of it
        sat = np.stack([  # where the reference is, with the rows' heading terms evaluated on it
            yr + hx * pr + sel <= y_left,             # on the small-y side of it
            yr - hx * pr - sel >= y_right,            # on the large-y side
            xr + hx + hy * pr + mlon + sel <= xmin,   # behind it
            xr - hx - hy * pr - mlon - sel >= xmax])  # ahead of it
        side0 = LEFT if ego.y < pred.py0[j] else RIGHT
        # ahead of it by the margins at t = 0; with safe_stop 'every_step' also far enough that it, braking at
        # b, stops behind where we stop braking at decel_max (so we may stay in front of it)
        need = 0.0
        if every:
            vf = float(pred.vx[j])
            need = max(0.0, vf * abs(vf) / (2.0 * bt) - ego.speed**2 / (2.0 * cfg.decel_max_mps2))
        clear_ahead0 = bool(-hx - hy * abs(ego.heading) - mlon - need >= xmax[0] - (xmax[1] - xmax[0]))
        m = mode_sequence(relevant[j], sat, can_fall_behind_all[j], bool(pred.px0[j] > 0.0),
                           bool(lat_sep0_all[j]), side0, (y_left - room >= lo_c) & (y_left - room >= y_reach_lo),
                           (y_right + room <= hi_c) & (y_right + room <= y_reach_hi), clear_ahead0)
        hi_c = np.where(m == LEFT, np.minimum(hi_c, y_left), hi_c)
        lo_c = np.where(m == RIGHT, np.maximum(lo_c, y_right), lo_c)
        modes[s] = m
        # row a_x x + a_y y + a_φ·|φ|~ ≥ b  (x relative to the ego now), per step
        for code, a, bb in (
            (LEFT, (0.0, -1.0, -hx), -(ymin - mlat - hy)),    # y + hx|φ| ≤ y_obs,min − m_lat − w/2
            (RIGHT, (0.0, 1.0, -hx), ymax + mlat + hy),       # y − hx|φ| ≥ y_obs,max + m_lat + w/2
            (BEHIND, (-1.0, 0.0, -hy), -(xmin - mlon - hx)),  # x + hy|φ| ≤ x_obs,min − m_lon − L/2
            (AHEAD, (1.0, 0.0, -hy), xmax + mlon + hx),       # x − hy|φ| ≥ x_obs,max + m_lon + L/2
        ):
            k = m == code
            if k.any():
                A_s[s, k] = a
                b_s[s, k] = bb[k]
    # safe-stop rows (rows of their own, beside the plain behind rows), b = terminal_brake_mps2, b_o =
    # obstacle_decel_mps2: x_i + hy|φ_i| + v_i²/(2b) ≤ x_stop − m_lon − L/2, where x_stop is where the participant
    # can stop at the latest-worst: 'every_step': min(x_obs,min(0) + v_o|v_o|/(2b_o), x_obs,min(i) + v_o|v_o|/(2b_o))
    # (it brakes now, or keeps its speed to step i and brakes then), at every step i from which the plan stays
    # behind it to the horizon's end;
    # 'terminal': x_obs,min(N) + v_o|v_o|/(2b_o) at i = N only. The plan stays able to stop in time.
    nc = len(cand)
    if bt > 0 and S > 0:
        s_cv = stop_cv[cand]  # (nc, N)
        bound = (np.minimum(stop_now[cand][:, None], s_cv) if every else s_cv) - mlon - hx
        # rows from the step on which the plan stays behind it to the horizon's end (following it, stopping
        # for it); not while a plan passes it (behind → beside → ahead) or before it leaves our lane
        beh_k = np.flip(np.logical_and.accumulate(np.flip(modes[:nc] == BEHIND, axis=1), axis=1), axis=1)
        if not every:
            beh_k[:, : N - 1] = False
        order_s = np.argsort(np.abs(pred.px0[cand]), kind="stable")
        used_s = np.zeros(N, int)
        # a pedestrian predicted by her reachable set walks on while the ego brakes: v_p·v_i/b more, bounded
        # by the tangent v ≤ (v² + c²)/(2c) at c = the ego's speed now (exact when v_i = c), so the row stays
        # linear in v_i²: v_i²·(1/(2b) + v_p/(2bc)) ≤ bound − v_p·c/(2b)
        c_ref = np.full(N, max(float(u_prev[0]), 0.5))  # (N,)
        for s in order_s:
            ks = np.nonzero(beh_k[s] & (used_s < S))[0]
            vp = float(pred.reach_mps[cand[s]])
            As[ks, used_s[ks], 0], As[ks, used_s[ks], 1] = -1.0, -hy
            As[ks, used_s[ks], 2] = -(1.0 + vp / c_ref[ks]) / (2.0 * bt)
            bS[ks, used_s[ks]] = -(bound[s, ks] - vp * c_ref[ks] / (2.0 * bt))
            used_s[ks] += 1
    # fill the R rows of each step with the constrained participants, nearest first
    order = np.argsort(np.abs(pred.px0[cand]), kind="stable")
    used = np.zeros(N, int)
    for s in order:
        ks = np.nonzero((modes[s] != NONE) & (used < R))[0]
        A[ks, used[ks]] = A_s[s, ks]
        b[ks, used[ks]] = b_s[s, ks]
        used[ks] += 1
    # necessary condition: x_lo ≤ x_i ≤ x_hi for every admissible input sequence, so a behind row with
    # x_lo above its bound (or an ahead row with x_hi below) cannot be met: the NLP is infeasible
    tight = hy * SABS_EPS
    beh = (modes == BEHIND).T  # (N, M)
    ahd = (modes == AHEAD).T
    bs = b_s.T  # (N, M): the bound of each participant's row
    fin = np.isfinite(bS)  # safe-stop rows: x_i + v_i²/(2b) ≥ x_lo(i) + v_lo(i)²/(2b) for every admissible input
    doomed_T = False
    if fin.any():  # each row with its own v² coefficient (larger for a pedestrian's reachable set)
        lo_stop = (x_lo + tight)[:, None] + (v_lo**2)[:, None] * (-As[..., 2])  # (N, S)
        doomed_T = bool(np.any((lo_stop > -bS + 1e-6) & fin))
    doomed = bool(np.any(beh & (x_lo[:, None] > -bs - tight + 1e-6))
                  or np.any(ahd & (x_hi[:, None] < bs + tight - 1e-6)) or doomed_T)
    return modes, slots, A, (As, bS), b, doomed
