"""Chapter 2 — demonstration logs: the format, the label slicing, the scripted expert, the recorder.

The paper (Sec. IV.B) recorded a human on a Logitech G29 driving simulator. We have no human here, so
the shipped demonstrations come from a *scripted expert* (:class:`CarefulExpert`) built on the
chapter-1 rule driver (IDM + MOBIL); ``python -m selfevo_lite record-demos`` lets a person drive with a
keyboard, joystick or G29 wheel and writes exactly the same format.

Log format (one compressed ``.npz`` per log, read with :func:`load_demos`, written with :func:`save_demos`)

| array | shape | dtype | unit / meaning |
|---|---|---|---|
| ``obs`` | (N, 259) | float32 | the normalised state s = [S_ego 9 | S_navi 10 | S_lidar 240] *before* the step |
| ``x`` ``y`` | (N,) | float32 | ego centre in the road frame, m (y grows to the right, l_min < y < l_max) |
| ``speed`` | (N,) | float32 | ego speed, m/s |
| ``heading`` | (N,) | float32 | ego heading, rad |
| ``t`` | (N,) | float32 | time stamp since the episode start, s (0.1 s per record) |
| ``episode`` | (N,) | int32 | episode id (0..E-1), records of one episode are contiguous and time-ordered |
| ``action`` | (N, 2) | float32 | the command sent with ``env.step``: [accel, steer] in [-1, 1] |
| ``ped_gap_m`` | (N,) | float32 | analysis only (privileged, never a model input): gap from the ego's front to the nearest pedestrian *on the road* ahead, m; 999 = none |
| ``meta_json`` | () | str | JSON: format version, producer, command, seed, env config, per-episode info |

Labels (paper Sec. IV.B, ã = [v_f, d_f]): the state recorded at time t gets the ego's speed v_f (m/s) and
road-frame lateral position d_f (m, the same y that the chapter-4 grid P_i = l_min + iΔx uses) at time
t + T_c. Default T_c = N_p·T = 20 × 0.1 s = 2.0 s, the receding-horizon length of chapter 5, so that the
basic model predicts exactly the terminal target the optimiser is asked to reach. States whose window
runs past the end of their episode are *dropped* (:func:`make_labels`).
"""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfevo_lite import paths

#: Format version written into ``meta_json``.
FORMAT_VERSION = 1
#: Sampling period of a record, s (one simulation / policy step).
DT_S = 0.1
#: Default label horizon T_c = N_p · T = 20 × 0.1 s (the RHO horizon of chapter 5), s.
DEFAULT_HORIZON_S = 2.0
#: Width of the state vector (ego 9 | navi 10 | lidar 240).
OBS_DIM = 259
#: Default shipped expert log.
DEFAULT_DEMOS = paths.DEMOS / "expert_demos.npz"

_ARRAYS = {  # name -> (trailing shape, dtype)
    "obs": ((OBS_DIM,), np.float32),
    "x": ((), np.float32),
    "y": ((), np.float32),
    "speed": ((), np.float32),
    "heading": ((), np.float32),
    "t": ((), np.float32),
    "episode": ((), np.int32),
    "action": ((2,), np.float32),
    "ped_gap_m": ((), np.float32),
}
#: ``ped_gap_m`` value meaning "no pedestrian on the road ahead".
NO_PEDESTRIAN_M = 999.0


class DemoFileError(ValueError):
    """A demonstration log is missing, truncated, corrupted or malformed (the message names the file)."""


@dataclass
class DemoLog:
    """A demonstration log in memory (see the module docstring for the arrays and units)."""

    obs: np.ndarray
    x: np.ndarray
    y: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    t: np.ndarray
    episode: np.ndarray
    action: np.ndarray
    ped_gap_m: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = None
        for name, (trail, dtype) in _ARRAYS.items():
            a = np.asarray(getattr(self, name))
            if n is None:
                n = a.shape[0] if a.ndim else -1
            if a.ndim != 1 + len(trail) or a.shape[1:] != trail or a.shape[0] != n:
                raise ValueError(f"DemoLog.{name}: expected shape {(n,) + trail} (N records), got {a.shape}")
            if np.issubdtype(dtype, np.floating) and not np.all(np.isfinite(a)):
                raise ValueError(f"DemoLog.{name}: contains non-finite values")
            setattr(self, name, a.astype(dtype, copy=False))
        if n and np.any(np.diff(self.episode) < 0):
            raise ValueError("DemoLog.episode: records of one episode must be contiguous with ids non-decreasing")

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    @property
    def n_episodes(self) -> int:
        return int(np.unique(self.episode).size)

    def episode_slices(self) -> list[tuple[int, slice]]:
        """``[(episode_id, slice into the arrays), ...]`` in file order."""
        if len(self) == 0:
            return []
        cuts = np.flatnonzero(np.diff(self.episode)) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [len(self)]])
        return [(int(self.episode[s]), slice(int(s), int(e))) for s, e in zip(starts, ends)]

    def select_episodes(self, ids) -> "DemoLog":
        """A new log holding only the records of the given episode ids (order kept)."""
        m = np.isin(self.episode, np.asarray(list(ids)))
        return DemoLog(**{k: getattr(self, k)[m] for k in _ARRAYS}, meta=dict(self.meta))

    @staticmethod
    def concatenate(logs: list["DemoLog"], meta: dict | None = None) -> "DemoLog":
        """Join logs, renumbering episodes 0..E-1 in order."""
        parts = {k: [] for k in _ARRAYS}
        offset = 0
        for log in logs:
            for k in _ARRAYS:
                v = getattr(log, k)
                if k == "episode":
                    _, v = np.unique(v, return_inverse=True)
                    v = v.astype(np.int32) + offset
                parts[k].append(v)
            offset += log.n_episodes
        if not logs:
            return DemoLog(**{k: np.zeros((0,) + s, d) for k, (s, d) in _ARRAYS.items()}, meta=meta or {})
        return DemoLog(**{k: np.concatenate(v) for k, v in parts.items()}, meta=meta or {})


def save_demos(log: DemoLog, path: str | Path) -> Path:
    """Write ``log`` as a compressed npz (``allow_pickle`` never needed to read it back)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(log.meta)
    meta.setdefault("format_version", FORMAT_VERSION)
    arrays = {k: getattr(log, k) for k in _ARRAYS}
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, meta_json=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    tmp.replace(path)
    return path


def load_demos(path: str | Path | None = None, check_manifest: bool = True) -> DemoLog:
    """Load a log written by :func:`save_demos`.

    Raises :class:`DemoFileError` naming the file when it is missing, not an npz (truncated/corrupted),
    lacks an array, has a wrong shape, or — when it is listed in ``data/MANIFEST`` and
    ``check_manifest`` — its sha256 differs from the manifest.
    """
    path = Path(path or DEFAULT_DEMOS)
    if not path.exists():
        raise DemoFileError(f"{path}: demonstration log not found (make it with "
                            f"'python -m selfevo_lite make-demos' or 'record-demos')")
    if check_manifest:
        _check_manifest(path, DemoFileError, "demonstration log")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in list(_ARRAYS) + ["meta_json"] if k not in z.files]
            if missing:
                raise DemoFileError(f"{path}: not a demonstration log, missing array(s) {missing}")
            arrays = {k: z[k] for k in _ARRAYS}
            meta = json.loads(str(z["meta_json"]))
    except DemoFileError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise DemoFileError(f"{path}: corrupted or truncated demonstration log ({type(exc).__name__}: {exc})") from None
    try:
        return DemoLog(**arrays, meta=meta)
    except ValueError as exc:
        raise DemoFileError(f"{path}: malformed demonstration log: {exc}") from None


def _check_manifest(path: Path, err: type[Exception], what: str) -> None:
    """If ``path`` lies under data/ and is listed in data/MANIFEST, compare its sha256."""
    from selfevo_lite import manifest

    try:
        rel = path.resolve().relative_to(paths.DATA).as_posix()
    except ValueError:
        return
    entry = manifest.read().get(rel)
    if entry is None:
        return
    digest = manifest.sha256_of(path)
    if digest != entry["sha256"]:
        raise err(f"{path}: {what} sha256 {digest[:12]}… differs from data/MANIFEST ({entry['sha256'][:12]}…): "
                  f"the file is corrupted, truncated or was regenerated without 'manifest.record'")


# --------------------------------------------------------------------------------------------- labels
def make_labels(t_s: np.ndarray, speed_mps: np.ndarray, y_m: np.ndarray, episode: np.ndarray,
                horizon_s: float = DEFAULT_HORIZON_S, tol_s: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Slice trajectories over T_c into BC labels ã = [v_f, d_f] (paper Sec. IV.B).

    For every record i (time t_i, episode e) find the record j of the *same* episode with
    t_j = t_i + T_c (within ``tol_s``, default half a record period); its speed and lateral position are
    the label: ã_i = [speed_j, y_j]. Records whose window runs past the end of their episode have no
    such j and are dropped.

    Args:
        t_s: (N,) time stamps, s, increasing within each episode.
        speed_mps: (N,) ego speed, m/s.
        y_m: (N,) ego road-frame lateral position, m.
        episode: (N,) episode ids; records of one episode contiguous.
        horizon_s: T_c, s (> 0).
        tol_s: matching tolerance, s; default half the median record period.

    Returns:
        ``(index, labels)``: (M,) int64 indices of the labelled records (ascending) and (M, 2) float32
        labels [v_f m/s, d_f m].
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(speed_mps, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    ep = np.asarray(episode)
    if not (t.ndim == v.ndim == y.ndim == ep.ndim == 1 and t.shape == v.shape == y.shape == ep.shape):
        raise ValueError(f"make_labels: t_s, speed_mps, y_m, episode must be 1-D of equal length, got shapes "
                         f"{t.shape}, {v.shape}, {y.shape}, {ep.shape}")
    if not (np.isfinite(horizon_s) and horizon_s > 0):
        raise ValueError(f"make_labels: horizon_s = {horizon_s!r}: expected a positive number of seconds")
    if t.size == 0:
        return np.zeros(0, np.int64), np.zeros((0, 2), np.float32)
    if tol_s is None:
        d = np.diff(t)
        d = d[(d > 0) & (ep[1:] == ep[:-1])]
        tol_s = 0.5 * (float(np.median(d)) if d.size else DT_S)
    idx, lab = [], []
    cuts = np.flatnonzero(np.diff(ep) != 0) + 1
    for s, e in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [t.size]])):
        te = t[s:e]
        if np.any(np.diff(te) <= 0):
            raise ValueError(f"make_labels: t_s must increase within episode {ep[s]!r}")
        target = te + horizon_s
        j = np.clip(np.searchsorted(te, target), 0, te.size - 1)
        jm = np.clip(j - 1, 0, te.size - 1)  # the closer of the two neighbours
        j = np.where(np.abs(te[jm] - target) < np.abs(te[j] - target), jm, j)
        ok = np.abs(te[j] - target) <= tol_s + 1e-9
        i = np.flatnonzero(ok)
        idx.append(i + s)
        lab.append(np.stack([v[s:e][j[i]], y[s:e][j[i]]], axis=1))
    return np.concatenate(idx).astype(np.int64), np.concatenate(lab).astype(np.float32)


def labels_for(log: DemoLog, horizon_s: float = DEFAULT_HORIZON_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(obs (M,259), labels (M,2), episode (M,))`` for a log: :func:`make_labels` applied to it."""
    idx, lab = make_labels(log.t, log.speed, log.y, log.episode, horizon_s)
    return log.obs[idx], lab, log.episode[idx]


# ------------------------------------------------------------------------------------ statistics
def lane_index(y_m: np.ndarray, lane_width_m: float = 4.0, lanes_count: int = 3,
               settle_m: float = 1.0) -> np.ndarray:
    """Lane index (0 … lanes_count−1, lane i centred at y = i·w) along a trajectory, with hysteresis:
    the index switches to lane j only once |y − j·w| < ``settle_m`` (so wobbling on a lane line is not
    counted as lane changes). Before the first settle the nearest lane is used."""
    y = np.asarray(y_m, dtype=float)
    out = np.empty(y.shape, dtype=int)
    cur = None
    for i, yi in enumerate(y):
        j = int(np.clip(np.rint(yi / lane_width_m), 0, lanes_count - 1))
        if cur is None or (j != cur and abs(yi - j * lane_width_m) < settle_m):
            cur = j
        out[i] = cur
    return out


def summarise(log: DemoLog, lane_width_m: float = 4.0, lanes_count: int = 3,
              horizon_s: float = DEFAULT_HORIZON_S) -> dict[str, Any]:
    """Counts, speed and lane-change statistics of a log (what the data card reports)."""
    per_ep = []
    for e, sl in log.episode_slices():
        lanes = lane_index(log.y[sl], lane_width_m, lanes_count)
        per_ep.append({"episode": e, "records": sl.stop - sl.start, "duration_s": float(log.t[sl][-1] + DT_S),
                       "min_pedestrian_gap_m": float(log.ped_gap_m[sl].min()),
                       "mean_speed_mps": float(log.speed[sl].mean()),
                       "lane_changes": int(np.count_nonzero(np.diff(lanes))),
                       "distance_m": float(log.x[sl][-1] - log.x[sl][0])})
    idx, lab = make_labels(log.t, log.speed, log.y, log.episode, horizon_s)
    lc = np.array([p["lane_changes"] for p in per_ep]) if per_ep else np.zeros(0)
    q = lambda a, p: float(np.percentile(a, p)) if len(a) else float("nan")  # noqa: E731
    return {
        "episodes": len(per_ep),
        "records": len(log),
        "labelled_records": int(idx.size),
        "duration_s_total": float(sum(p["duration_s"] for p in per_ep)),
        "speed_mps": {"mean": float(log.speed.mean()) if len(log) else float("nan"),
                      "std": float(log.speed.std()) if len(log) else float("nan"),
                      "p5": q(log.speed, 5), "p50": q(log.speed, 50), "p95": q(log.speed, 95)},
        "lane_changes": {"total": int(lc.sum()), "per_episode_mean": float(lc.mean()) if lc.size else 0.0,
                         "episodes_with_any": int(np.count_nonzero(lc))},
        "label_v_f_mps": {"mean": float(lab[:, 0].mean()) if idx.size else float("nan"),
                          "std": float(lab[:, 0].std()) if idx.size else float("nan")},
        "label_d_f_m": {"mean": float(lab[:, 1].mean()) if idx.size else float("nan"),
                        "std": float(lab[:, 1].std()) if idx.size else float("nan")},
        "pedestrians": {
            "records_with_pedestrian_on_road_ahead_30m": int(np.count_nonzero(log.ped_gap_m < 30.0)),
            "episodes_with_pedestrian_on_road_ahead_30m": int(len({e for e, sl in log.episode_slices()
                                                                  if np.any(log.ped_gap_m[sl] < 30.0)})),
            "min_gap_m": float(log.ped_gap_m.min()) if len(log) else float("nan"),
            "mean_speed_mps_when_within_15m": float(log.speed[log.ped_gap_m < 15.0].mean())
            if np.any(log.ped_gap_m < 15.0) else float("nan")},
        "per_episode": per_ep,
    }


# ----------------------------------------------------------------------------------- recording
def _scene_record(scene) -> tuple[float, float, float, float]:
    e = scene.ego
    return float(e.x), float(e.y), float(e.speed), float(e.heading)


def pedestrian_gap(scene) -> float:
    """Gap (m) from the ego's front to the nearest pedestrian on the road (l_min ≤ y ≤ l_max) ahead;
    :data:`NO_PEDESTRIAN_M` if none."""
    e = scene.ego
    front = e.x + 0.5 * e.length
    gaps = [p.x - 0.5 * p.length - front for p in scene.participants
            if p.kind == "pedestrian" and scene.l_min <= p.y <= scene.l_max and p.x + 0.5 * p.length > front]
    return float(min(gaps)) if gaps else NO_PEDESTRIAN_M


class EpisodeBuffer:
    """Collects the records of one episode (state *before* the step, pose, time, command)."""

    def __init__(self) -> None:
        self.rows: dict[str, list] = {k: [] for k in _ARRAYS if k != "episode"}

    def add(self, obs, scene, t_s: float, action) -> None:
        x, y, v, h = _scene_record(scene)
        for k, val in (("obs", np.asarray(obs, np.float32)), ("x", x), ("y", y), ("speed", v), ("heading", h),
                       ("t", t_s), ("action", np.asarray(action, np.float32).reshape(2)),
                       ("ped_gap_m", pedestrian_gap(scene))):
            self.rows[k].append(val)

    def __len__(self) -> int:
        return len(self.rows["t"])

    def to_log(self, episode_id: int, meta: dict | None = None) -> DemoLog:
        n = len(self)
        arr = {k: np.asarray(v, dtype=_ARRAYS[k][1]).reshape((n,) + _ARRAYS[k][0]) for k, v in self.rows.items()}
        return DemoLog(**arr, episode=np.full(n, episode_id, np.int32), meta=meta or {})


@dataclass
class InputMapping:
    """How pygame input becomes the env action [accel, steer] ∈ [-1, 1]² (recorder).

    Keyboard: ↑/W throttle, ↓/S brake, ←/A and →/D steer (rate-limited towards ±``key_steer``),
    R restarts the episode, Esc/Q ends the session (the log is saved).

    Joystick / wheel (a Logitech G29 appears as one pygame joystick). Defaults follow the G29 on Linux:
    axis 0 steering (−1 full left … +1 full right), axis 2 throttle, axis 3 brake, pedals reporting
    ``pedal_released`` (+1) when up and ``pedal_pressed`` (−1) when fully down. Other devices: change the
    axes (``--steer-axis`` …), set ``throttle_axis == brake_axis`` for a single centred throttle/brake
    stick (up = negative = throttle), or invert with ``invert_steer``.

    | field | meaning |
    |---|---|
    | device | ``"keyboard"`` or ``"joystick"`` |
    | joystick_index | which pygame joystick |
    | steer_axis, throttle_axis, brake_axis | axis numbers |
    | invert_steer | flip the steering sign |
    | steer_gain | steer = gain · axis (clipped) — <1 makes a wheel less twitchy |
    | pedal_released, pedal_pressed | raw axis values of a pedal up / fully down |
    | deadzone | |axis| below this is 0 (steering) / pedal travel below this is 0 |
    | key_steer | keyboard steering magnitude while a key is held, in [0, 1] |
    | key_steer_rate_per_s | how fast keyboard steering ramps, per second |
    """

    device: str = "keyboard"
    joystick_index: int = 0
    steer_axis: int = 0
    throttle_axis: int = 2
    brake_axis: int = 3
    invert_steer: bool = False
    steer_gain: float = 1.0
    pedal_released: float = 1.0
    pedal_pressed: float = -1.0
    deadzone: float = 0.02
    key_steer: float = 0.15
    key_steer_rate_per_s: float = 1.0

    def __post_init__(self) -> None:
        n = type(self).__name__
        from selfevo_lite.config import check, finite

        check(self.device in ("keyboard", "joystick"), n, "device", self.device, "'keyboard' or 'joystick'")
        for f in ("joystick_index", "steer_axis", "throttle_axis", "brake_axis"):
            v = getattr(self, f)
            check(isinstance(v, int) and v >= 0, n, f, v, "an integer >= 0")
        check(finite(self.pedal_released) and finite(self.pedal_pressed) and self.pedal_released != self.pedal_pressed,
              n, "pedal_pressed", self.pedal_pressed, "a number different from pedal_released")
        for f in ("steer_gain", "key_steer_rate_per_s"):
            check(finite(getattr(self, f)) and getattr(self, f) > 0, n, f, getattr(self, f), "a positive number")
        check(finite(self.deadzone) and 0 <= self.deadzone < 0.5, n, "deadzone", self.deadzone, "a number in [0, 0.5)")
        check(finite(self.key_steer) and 0 < self.key_steer <= 1, n, "key_steer", self.key_steer, "a number in (0, 1]")


class InputState:
    """Turns a stream of pygame events into [accel, steer] (tracks held keys and last axis values).

    Built from events only (never polls the device), so injected events drive it exactly like real ones.
    """

    def __init__(self, mapping: InputMapping) -> None:
        self.m = mapping
        self.keys: set[str] = set()
        self.axes: dict[int, float] = {}
        self.key_steer = 0.0
        self.quit = False
        self.restart = False

    def handle(self, event) -> None:
        import pygame

        if event.type == pygame.QUIT:
            self.quit = True
        elif event.type in (pygame.KEYDOWN, pygame.KEYUP):
            name = {pygame.K_UP: "up", pygame.K_w: "up", pygame.K_DOWN: "down", pygame.K_s: "down",
                    pygame.K_LEFT: "left", pygame.K_a: "left", pygame.K_RIGHT: "right", pygame.K_d: "right"
                    }.get(event.key)
            if event.type == pygame.KEYDOWN:
                if event.key in (pygame.K_ESCAPE, pygame.K_q):
                    self.quit = True
                elif event.key == pygame.K_r:
                    self.restart = True
                elif name:
                    self.keys.add(name)
            elif name:
                self.keys.discard(name)
        elif event.type == pygame.JOYAXISMOTION and getattr(event, "joy", getattr(event, "instance_id", 0)) is not None:
            self.axes[int(event.axis)] = float(event.value)

    def _pedal(self, axis: int) -> float:
        """Pedal travel in [0, 1] (0 until the axis has reported: SDL shows pedals at 0 before first use)."""
        if axis not in self.axes:
            return 0.0
        m = self.m
        travel = (self.axes[axis] - m.pedal_released) / (m.pedal_pressed - m.pedal_released)
        travel = min(1.0, max(0.0, travel))
        return 0.0 if travel < m.deadzone else travel

    def action(self, dt_s: float = DT_S) -> np.ndarray:
        """The command [accel, steer] ∈ [-1, 1]² for the next step."""
        m = self.m
        if m.device == "keyboard":
            accel = (1.0 if "up" in self.keys else 0.0) - (1.0 if "down" in self.keys else 0.0)
            target = m.key_steer * ((1.0 if "right" in self.keys else 0.0) - (1.0 if "left" in self.keys else 0.0))
            step = m.key_steer_rate_per_s * dt_s
            self.key_steer += float(np.clip(target - self.key_steer, -step, step))
            steer = self.key_steer
        else:
            raw = self.axes.get(m.steer_axis, 0.0)
            raw = 0.0 if abs(raw) < m.deadzone else raw
            steer = (-1.0 if m.invert_steer else 1.0) * m.steer_gain * raw
            if m.throttle_axis == m.brake_axis:  # one centred stick: up (negative) = throttle
                v = self.axes.get(m.throttle_axis, 0.0)
                accel = 0.0 if abs(v) < m.deadzone else -v
            else:
                accel = self._pedal(m.throttle_axis) - self._pedal(m.brake_axis)
        return np.clip(np.array([accel, steer], dtype=np.float32), -1.0, 1.0)


def record_human(env_config: dict | None = None, mapping: InputMapping | None = None, seed: int = 0,
                 n_episodes: int = 3, realtime: bool = True, max_steps: int | None = None,
                 keep_crashes: bool = False, event_hook=None, window: tuple[int, int] = (900, 260),
                 command: str = "") -> DemoLog:
    """Drive the env yourself in a pygame window and return the log (episode i uses seed + i).

    ``event_hook(frame)`` (tests) is called before each frame's event poll (frame 0, 1, … counts loop
    iterations, including the one that handles a restart), e.g. to ``pygame.event.post`` scripted events. ``max_steps`` caps the session (all episodes). Episodes that end in a collision or
    off the road are dropped unless ``keep_crashes`` (their outcome is in the meta either way).
    """
    import gymnasium as gym
    import pygame

    import selfevo_lite.env  # noqa: F401  (registers the env)

    mapping = mapping or InputMapping()
    for sub in (pygame.display, pygame.font):
        sub.init()
    joystick = None
    if mapping.device == "joystick":
        pygame.joystick.init()
        if pygame.joystick.get_count() > mapping.joystick_index:
            joystick = pygame.joystick.Joystick(mapping.joystick_index)
        elif event_hook is None:
            raise ValueError(f"InputMapping.joystick_index = {mapping.joystick_index}: only "
                             f"{pygame.joystick.get_count()} joystick(s) connected")
    screen = pygame.display.set_mode(window)
    pygame.display.set_caption("selfevo-lite: record demonstrations (Esc/Q to finish, R to restart)")
    font = pygame.font.Font(None, 22)
    clock = pygame.time.Clock()
    env = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(env_config or {}), render_mode="rgb_array")
    inp = InputState(mapping)
    logs, episodes_meta, step, frame = [], [], 0, 0
    try:
        for i in range(n_episodes):
            obs, info = env.reset(seed=seed + i)
            buf, outcome, ret = EpisodeBuffer(), "quit", 0.0
            while True:
                if event_hook is not None:
                    event_hook(frame)
                frame += 1
                for ev in pygame.event.get():
                    inp.handle(ev)
                if inp.quit or (max_steps is not None and step >= max_steps):
                    outcome = "quit"
                    break
                if inp.restart:
                    inp.restart, outcome = False, "restarted"
                    break
                scene = env.unwrapped.scene()
                a = inp.action()
                buf.add(obs, scene, scene.time_s, a)
                obs, r, term, trunc, info = env.step(a)
                ret += r
                step += 1
                _draw(screen, font, env, info, a, i, n_episodes)
                if realtime:
                    clock.tick(1.0 / DT_S)
                if term or trunc:
                    outcome = ("off_road" if info["off_road"] else "collision" if info["crashed"]
                               else "arrived" if info["arrived"] else "time_limit")
                    break
            keep = len(buf) > 0 and (keep_crashes or outcome not in ("collision", "off_road"))
            episodes_meta.append({"seed": seed + i, "outcome": outcome, "records": len(buf), "kept": bool(keep),
                                  "return": float(ret), "collided_with": info.get("collided_with")})
            if keep:
                logs.append(buf.to_log(len(logs)))
            if inp.quit or (max_steps is not None and step >= max_steps):
                break
    finally:
        env.close()
        pygame.display.quit()
    meta = {"producer": "human (record-demos)", "command": command, "seed": seed, "env_config": env_config or {},
            "input_mapping": dataclasses_asdict(mapping), "joystick_name": joystick.get_name() if joystick else None,
            "episodes": episodes_meta, "collisions_kept": sum(1 for e in episodes_meta if e["kept"] and e["outcome"] in ("collision", "off_road")),
            "format_version": FORMAT_VERSION, "dt_s": DT_S}
    return DemoLog.concatenate(logs, meta=meta)


def dataclasses_asdict(obj) -> dict:
    import dataclasses

    return dataclasses.asdict(obj)


def _draw(screen, font, env, info, action, ep, n_ep) -> None:
    import pygame

    frame = env.render()
    if frame is not None:
        surf = pygame.surfarray.make_surface(np.ascontiguousarray(np.asarray(frame).swapaxes(0, 1)))
        screen.blit(pygame.transform.smoothscale(surf, (screen.get_width(), screen.get_height() - 60)), (0, 0))
    else:
        screen.fill((40, 40, 40))
    pygame.draw.rect(screen, (20, 20, 20), (0, screen.get_height() - 60, screen.get_width(), 60))
    txt = (f"episode {ep + 1}/{n_ep}   t {info['time_s']:5.1f} s   speed {info['speed']:5.1f} m/s   "
           f"accel {action[0]:+.2f}  steer {action[1]:+.2f}")
    screen.blit(font.render(txt, True, (230, 230, 230)), (10, screen.get_height() - 45))
    pygame.display.flip()


# ------------------------------------------------------------------------------------ the expert
#: Per-episode parameter ranges of the scripted expert (uniform draws), see :class:`CarefulExpert`.
EXPERT_RANGES: dict[str, tuple[float, float]] = {
    "target_speed_mps": (9.0, 14.0),       # desired speed v₀ of IDM
    "time_headway_s": (1.3, 2.2),          # IDM time gap T (a careful driver keeps ≥ 1.3 s)
    "accel_mps2": (1.2, 2.2),              # IDM a_max
    "comfort_decel_mps2": (2.0, 3.0),      # IDM b
    "politeness": (0.0, 0.5),              # MOBIL p
    "lane_change_gain_mps2": (0.15, 0.6),  # MOBIL threshold: how eager to overtake
    "lookahead_time_s": (0.9, 1.5),        # pure-pursuit look-ahead per m/s: how smooth a lane change is
    "steer_noise": (0.0, 0.012),           # σ of the OU steering noise, in units of STEER_MAX (≈ 0–0.36°)
}


@dataclass
class ExpertParams:
    """One episode's expert parameters (drawn by :meth:`CarefulExpert.sample`)."""

    target_speed_mps: float = 12.0
    time_headway_s: float = 1.6
    accel_mps2: float = 1.8
    comfort_decel_mps2: float = 2.5
    politeness: float = 0.2
    lane_change_gain_mps2: float = 0.3
    lookahead_time_s: float = 1.2
    steer_noise: float = 0.005
    steer_noise_tau_s: float = 1.0
    guard_horizon_s: float = 2.5
    guard_margin_m: float = 1.0


class CarefulExpert:
    """A scripted driver that drives like a careful human (it may read the privileged scene).

    Built on :class:`selfevo_lite.rule_driver.RuleDriver` (IDM car-following that treats walking
    pedestrians as obstacles + MOBIL overtaking + pure-pursuit lane keeping), with

    * **per-episode stochasticity** (:data:`EXPERT_RANGES`): desired speed, headway, acceleration and
      comfortable deceleration, politeness and lane-change threshold, look-ahead (smoothness of lane
      changes), and the size of a small Ornstein–Uhlenbeck steering noise (τ = 1 s) — so the log shows
      a spread of driving styles, not one deterministic controller;
    * a **privileged safety guard**: every step it predicts the ego (current speed, heading and
      steering) and every participant (constant velocity) over ``guard_horizon_s`` and, if any
      footprint pair — inflated by ``guard_margin_m`` — would overlap within the time the ego needs to
      stop at ``comfort_decel``·1.5, it brakes (harder the sooner the conflict) and straightens the
      wheel noise off. This is the "careful human looks ahead" part; it uses the true positions and
      velocities of everyone (privileged information no learner sees).

    It does **not** use the chapter-5 optimiser (the RHO sits above this module in the import order).
    """

    def __init__(self, params: ExpertParams | None = None, seed: int = 0) -> None:
        from selfevo_lite.rule_driver import RuleDriver

        self.p = params or ExpertParams()
        self.driver = RuleDriver(target_speed_mps=self.p.target_speed_mps, time_headway_s=self.p.time_headway_s,
                                 accel_mps2=self.p.accel_mps2, comfort_decel_mps2=self.p.comfort_decel_mps2,
                                 politeness=self.p.politeness, lane_change_gain_mps2=self.p.lane_change_gain_mps2,
                                 lookahead_time_s=self.p.lookahead_time_s)
        self.rng = np.random.default_rng(seed)
        self.noise = 0.0
        self.guard_active_steps = 0

    @staticmethod
    def sample(rng: np.random.Generator) -> ExpertParams:
        """Draw one episode's parameters uniformly from :data:`EXPERT_RANGES`."""
        return ExpertParams(**{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in EXPERT_RANGES.items()})

    def reset(self) -> None:
        self.driver.reset()
        self.noise = 0.0
        self.guard_active_steps = 0

    def act(self, scene) -> np.ndarray:
        """[accel, steer] ∈ [-1, 1]² for ``scene`` (float32, shape (2,))."""
        from selfevo_lite.kinematics import ACCEL_MAX_MPS2

        a = self.driver.act(scene).astype(np.float64)
        # OU steering noise: dn = -n/τ dt + σ √(2 dt/τ) ξ
        p = self.p
        k = DT_S / p.steer_noise_tau_s
        self.noise += -k * self.noise + p.steer_noise * math.sqrt(2 * k) * float(self.rng.normal())
        a[1] += self.noise
        ttc = self._time_to_conflict(scene)
        if ttc is not None:
            v = scene.ego.speed
            stop_time = v / (1.5 * p.comfort_decel_mps2)
            if ttc <= stop_time + 0.5:
                # brake so that the ego stops (relative to the conflict) in time: a = v / ttc, bounded
                need = v / max(ttc, 0.1)
                a[0] = min(a[0], -min(1.0, need / ACCEL_MAX_MPS2 + 0.1))
                a[1] -= self.noise  # no wandering while braking
                self.guard_active_steps += 1
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def _time_to_conflict(self, scene) -> float | None:
        """Earliest time (s) within the guard horizon at which the inflated ego footprint overlaps a
        participant's (constant-velocity prediction; the ego keeps speed and steering), or None."""
        e, p = scene.ego, self.p
        if not scene.participants:
            return None
        steps = int(round(p.guard_horizon_s / DT_S))
        ts = np.arange(1, steps + 1) * DT_S
        # ego rollout (kinematic bicycle at the centre, constant v and δ)
        phi = e.heading + np.cumsum(np.full(steps, e.speed * math.tan(e.steering) / e.wheelbase * DT_S))
        ex = e.x + np.cumsum(e.speed * np.cos(phi) * DT_S)
        ey = e.y + np.cumsum(e.speed * np.sin(phi) * DT_S)
        hl, hw = 0.5 * e.length + p.guard_margin_m, 0.5 * e.width + 0.3
        first = None
        for q in scene.participants:
            if abs(q.x - e.x) > 80.0:
                continue
            qx = q.x + q.vx * ts
            qy = q.y + q.vy * ts
            # axis-aligned overlap in the ego's heading frame (headings are near 0 on a straight road)
            qhx = 0.5 * (abs(q.length * math.cos(q.heading)) + abs(q.width * math.sin(q.heading)))
            qhy = 0.5 * (abs(q.length * math.sin(q.heading)) + abs(q.width * math.cos(q.heading)))
            ahead = qx > ex  # only conflicts in front matter for braking
            hit = ahead & (np.abs(qx - ex) < hl + qhx) & (np.abs(qy - ey) < hw + qhy)
            if hit.any():
                t = float(ts[np.argmax(hit)])
                first = t if first is None else min(first, t)
        return first


def run_expert_episode(env, expert: CarefulExpert, seed: int, episode_id: int = 0,
                       max_steps: int | None = None) -> tuple[DemoLog, dict]:
    """Drive one seeded episode with ``expert``; returns (its log, an info dict with the outcome)."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    expert.reset()
    buf = EpisodeBuffer()
    ret, steps = 0.0, 0
    while True:
        scene = base.scene()
        a = expert.act(scene)
        buf.add(obs, scene, scene.time_s, a)
        obs, r, term, trunc, info = env.step(a)
        ret += r
        steps += 1
        if term or trunc or (max_steps and steps >= max_steps):
            break
    outcome = ("off_road" if info["off_road"] else "collision" if info["crashed"]
               else "arrived" if info["arrived"] else "time_limit" if trunc else "step_limit")
    return buf.to_log(episode_id), {"seed": seed, "outcome": outcome, "records": len(buf), "return": float(ret),
                                    "collided_with": info["collided_with"],
                                    "guard_active_steps": expert.guard_active_steps}


def generate_expert_demos(n_episodes: int = 40, seed: int = 0, env_config: dict | None = None,
                          max_attempts: int | None = None, max_steps: int | None = None,
                          progress: bool = True, command: str = "") -> DemoLog:
    """Seeded expert demonstrations: attempt j uses env seed ``seed + j`` and expert parameters drawn
    from ``default_rng([seed, j])``; an attempt that does not arrive (collision, off the road, or
    still on the road at the time limit) is discarded — recorded with its outcome in
    ``meta['discarded']`` — and the next seed is tried until ``n_episodes`` are kept."""
    import gymnasium as gym
    from tqdm.auto import tqdm

    import selfevo_lite.env  # noqa: F401  (registers the env)

    env = gym.make("selfevo_lite/MixedTraffic-v0", config=dict(env_config or {}))
    max_attempts = max_attempts or 3 * n_episodes
    logs, kept, discarded = [], [], []
    bar = tqdm(total=n_episodes, desc="make-demos", disable=not progress, leave=False)
    j = 0
    while len(logs) < n_episodes:
        if j >= max_attempts:
            raise RuntimeError(f"generate_expert_demos: only {len(logs)} collision-free episodes in {j} attempts")
        params = CarefulExpert.sample(np.random.default_rng([seed, j]))
        expert = CarefulExpert(params, seed=int(np.random.default_rng([seed, j, 1]).integers(2**31)))
        log, info = run_expert_episode(env, expert, seed + j, len(logs), max_steps)
        info["attempt"] = j
        info["params"] = dataclasses_asdict(params)
        if info["outcome"] != "arrived":  # collision / off road / stuck until the time limit
            discarded.append(info)
        else:
            logs.append(log)
            kept.append(info)
            bar.update(1)
        j += 1
    bar.close()
    env.close()
    meta = {"producer": "CarefulExpert (scripted, privileged scene)", "command": command, "seed": seed,
            "env_config": env_config or {}, "expert_ranges": EXPERT_RANGES, "episodes": kept,
            "discarded": discarded, "attempts": j, "collisions_kept": 0, "format_version": FORMAT_VERSION,
            "dt_s": DT_S}
    return DemoLog.concatenate(logs, meta=meta)


# ------------------------------------------------------------------------------------- data card
def write_data_card(log: DemoLog, path: str | Path, demos_file: str | Path) -> Path:
    """Write the data card (markdown) of an expert log: provenance, counts, statistics, format."""
    from selfevo_lite import manifest

    s = summarise(log)
    m = log.meta
    disc = m.get("discarded", [])
    by_outcome: dict[str, int] = {}
    for d in disc:
        by_outcome[d["outcome"]] = by_outcome.get(d["outcome"], 0) + 1
    collisions_kept = sum(1 for e in m.get("episodes", []) if e["outcome"] in ("collision", "off_road"))
    demos_file = Path(demos_file)
    size_mb = demos_file.stat().st_size / 1e6
    sp, lc, pd = s["speed_mps"], s["lane_changes"], s["pedestrians"]
    listed = " (also in `data/MANIFEST`)" if _under(demos_file, paths.DATA) else ""
    rows = "\n".join(f"| {k} | {lo:g} | {hi:g} |" for k, (lo, hi) in m.get("expert_ranges", EXPERT_RANGES).items())
    ep_rows = "\n".join(
        f"| {p['episode']} | {e['seed']} | {p['records']} | {p['duration_s']:.1f} | {p['mean_speed_mps']:.2f} | "
        f"{p['lane_changes']} | {min(p['min_pedestrian_gap_m'], 999):.1f} | {e['params']['target_speed_mps']:.1f} | "
        f"{e['params']['time_headway_s']:.2f} | {e['params']['lane_change_gain_mps2']:.2f} |"
        for p, e in zip(s["per_episode"], m.get("episodes", [])))
    disc_rows = ", ".join(f"seed {d['seed']}: {d['outcome']}" + (f" ({d['collided_with']})" if d.get("collided_with") else "")
                          for d in disc) or "none"
    text = f"""# Data card — expert demonstrations (`{demos_file.name}`)

*Generated by the command below; do not edit by hand (every number here is computed from the log).*

## Provenance
- **Command:** `{m.get('command', '')}`
- **Seed:** {m.get('seed')} (attempt j drives env seed `seed + j`; its expert parameters are drawn from
  `numpy.random.default_rng([seed, j])` and its steering noise from `default_rng([seed, j, 1])`)
- **Producer:** {m.get('producer')}: `selfevo_lite.demos.CarefulExpert` = the chapter-1 rule driver
  (IDM + MOBIL, pedestrians on or entering the ego's corridor treated as standing obstacles, pure-pursuit
  lane keeping) with per-episode random parameters, a small Ornstein–Uhlenbeck steering noise, and a
  **privileged** look-ahead safety guard (true positions and velocities of every participant, 2.5 s
  constant-velocity prediction, brakes on a predicted overlap). The chapter-5 optimiser is *not* used.
- **Environment:** `selfevo_lite/MixedTraffic-v0` with config `{json.dumps(m.get('env_config', {}))}`
  (defaults: 3 lanes × 4 m, 430 m to the destination, 8–14 IDM/MOBIL vehicles, 3 crossing pedestrians).
- **Why not a human:** the paper recorded a human on a Logitech G29; we have none. Record your own with
  `python -m selfevo_lite record-demos` (same format).
- **File:** `{demos_file.name}`, {size_mb:.2f} MB, sha256 `{manifest.sha256_of(demos_file)}`{listed}.

## Counts
| quantity | value |
|---|---|
| episodes kept | {s['episodes']} |
| attempts | {m.get('attempts')} |
| attempts discarded | {len(disc)} ({', '.join(f'{k}: {v}' for k, v in sorted(by_outcome.items())) or 'none'}) |
| discarded seeds | {disc_rows} |
| **collisions in the kept episodes** | **{collisions_kept}** |
| records (0.1 s each) | {s['records']} |
| labelled records (T_c = {DEFAULT_HORIZON_S:g} s) | {s['labelled_records']} |
| driving time | {s['duration_s_total'] / 60:.1f} min |

Only episodes that reach the destination are kept. A discarded `time_limit` attempt is one where the ego
was still on the road after 90 s (e.g. queued behind stopped traffic); it is a property of the scene,
not a collision.

## Speed and lane changes
| statistic | value |
|---|---|
| speed mean ± std | {sp['mean']:.2f} ± {sp['std']:.2f} m/s |
| speed p5 / p50 / p95 | {sp['p5']:.2f} / {sp['p50']:.2f} / {sp['p95']:.2f} m/s |
| lane changes (total) | {lc['total']} |
| lane changes per episode (mean) | {lc['per_episode_mean']:.2f} |
| episodes with ≥ 1 lane change | {lc['episodes_with_any']} / {s['episodes']} |
| label v_f mean ± std | {s['label_v_f_mps']['mean']:.2f} ± {s['label_v_f_mps']['std']:.2f} m/s |
| label d_f mean ± std | {s['label_d_f_m']['mean']:.2f} ± {s['label_d_f_m']['std']:.2f} m |
| records with a pedestrian on the road ≤ 30 m ahead | {pd['records_with_pedestrian_on_road_ahead_30m']} (in {pd['episodes_with_pedestrian_on_road_ahead_30m']} episodes) |
| mean ego speed while such a pedestrian is ≤ 15 m ahead | {pd['mean_speed_mps_when_within_15m']:.2f} m/s |

A lane change is counted when the ego settles (|y − lane centre| < 1 m) in a lane other than its last one
(lane i centred at y = 4i m).

## Per-episode stochasticity (uniform draws per episode)
| parameter | low | high |
|---|---|---|
{rows}

## Per episode
| episode | env seed | records | duration s | mean speed m/s | lane changes | min gap to a pedestrian on the road ahead m | v₀ m/s | headway s | MOBIL threshold m/s² |
|---|---|---|---|---|---|---|---|---|---|
{ep_rows}

(999 = no pedestrian was on the road ahead during the episode.)

## Format
A compressed `.npz`, loaded with `selfevo_lite.demos.load_demos(path)` (no pickle):

| array | shape | dtype | unit / meaning |
|---|---|---|---|
| `obs` | (N, 259) | float32 | the normalised state s = [S_ego 9 \\| S_navi 10 \\| S_lidar 240] before the step |
| `x`, `y` | (N,) | float32 | ego centre, road frame, m (y to the right; l_min = −2 m, l_max = 10 m) |
| `speed` | (N,) | float32 | ego speed, m/s |
| `heading` | (N,) | float32 | ego heading, rad |
| `t` | (N,) | float32 | time since the episode start, s (0.1 s steps) |
| `episode` | (N,) | int32 | episode id 0…E−1 (contiguous) |
| `action` | (N, 2) | float32 | command [accel, steer] ∈ [−1, 1] sent with `env.step` |
| `ped_gap_m` | (N,) | float32 | analysis only (privileged): gap to the nearest pedestrian on the road ahead, m (999 = none) |
| `meta_json` | () | str | JSON: command, seed, env config, expert ranges, per-episode outcome and parameters, discards |

**Labels** (`selfevo_lite.demos.make_labels`): the record at time t gets ã = [v_f, d_f] = the ego's speed
(m/s) and road-frame y (m) at t + T_c, T_c = N_p·T = 20 × 0.1 s = {DEFAULT_HORIZON_S:g} s (the chapter-5 horizon, so the basic
model predicts the optimiser's terminal target); records whose window runs past the episode end are dropped.
"""
    path = Path(path)
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------- CLI
def cli_make_demos(argv: list[str]) -> int:
    """Drive the scripted careful expert and write the demonstration log + data card."""
    import argparse

    from selfevo_lite import manifest

    p = argparse.ArgumentParser(prog="python -m selfevo_lite make-demos", description=cli_make_demos.__doc__)
    p.add_argument("--episodes", type=int, default=None, help="episodes to keep (default 40; quick mode 2)")
    p.add_argument("--seed", type=int, default=0, help="attempt j uses env seed seed + j")
    p.add_argument("--out", type=Path, default=None,
                   help="output .npz (default data/demos/expert_demos.npz; quick mode runs_local/quick_demos.npz)")
    p.add_argument("--no-record", action="store_true", help="do not write the data/MANIFEST line")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    n = a.episodes if a.episodes is not None else paths.scale(40, 2)
    if n < 1:
        p.error(f"--episodes = {n}: expected >= 1")
    out = a.out or (paths.ROOT / "runs_local" / "quick_demos.npz" if paths.quick() else DEFAULT_DEMOS)
    cmd = " ".join(["python -m selfevo_lite make-demos"] + list(argv))
    log = generate_expert_demos(n, seed=a.seed, progress=not a.no_progress, command=cmd)
    save_demos(log, out)
    card = write_data_card(log, out.parent / "README.md" if out.resolve() == DEFAULT_DEMOS.resolve()
                           else out.with_suffix(".md"), out)
    if not a.no_record and _under(out, paths.DATA):
        manifest.record(out, cmd)
    s = summarise(log)
    print(json.dumps({"out": str(out), "card": str(card), "episodes": s["episodes"], "records": s["records"],
                      "attempts": log.meta["attempts"], "discarded": len(log.meta["discarded"]),
                      "collisions": 0, "size_mb": round(out.stat().st_size / 1e6, 2),
                      "mean_speed_mps": round(s["speed_mps"]["mean"], 2),
                      "lane_changes": s["lane_changes"]["total"]}, indent=1))
    return 0


def _under(p: Path, root: Path) -> bool:
    try:
        p.resolve().relative_to(root.resolve())
        return True
    except ValueError:
        return False


def cli_record_demos(argv: list[str]) -> int:
    """Drive the env yourself (keyboard, joystick or Logitech G29 wheel) and record demonstrations."""
    import argparse
    import time as _time

    p = argparse.ArgumentParser(prog="python -m selfevo_lite record-demos", description=cli_record_demos.__doc__,
                                epilog="Keyboard: arrows or WASD, R restarts the episode, Esc/Q finishes and saves. "
                                       "Then train on your log: python -m selfevo_lite train-bc --demos <out>")
    p.add_argument("--device", choices=("keyboard", "joystick"), default="keyboard")
    p.add_argument("--joystick-index", type=int, default=0)
    p.add_argument("--steer-axis", type=int, default=InputMapping.steer_axis)
    p.add_argument("--throttle-axis", type=int, default=InputMapping.throttle_axis)
    p.add_argument("--brake-axis", type=int, default=InputMapping.brake_axis,
                   help="equal to --throttle-axis for one centred throttle/brake stick")
    p.add_argument("--invert-steer", action="store_true")
    p.add_argument("--steer-gain", type=float, default=InputMapping.steer_gain)
    p.add_argument("--pedal-released", type=float, default=InputMapping.pedal_released)
    p.add_argument("--pedal-pressed", type=float, default=InputMapping.pedal_pressed)
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=1000, help="episode i uses env seed seed + i")
    p.add_argument("--out", type=Path, default=None, help="output .npz (default runs_local/human_demos_<time>.npz)")
    p.add_argument("--keep-crashes", action="store_true", help="keep episodes that end in a collision")
    p.add_argument("--no-realtime", action="store_true", help="do not pace at 10 Hz")
    p.add_argument("--max-steps", type=int, default=None)
    p.add_argument("--list-joysticks", action="store_true", help="print the connected joysticks and their axes")
    a = p.parse_args(argv)
    if a.list_joysticks:
        import pygame

        pygame.joystick.init()
        for i in range(pygame.joystick.get_count()):
            j = pygame.joystick.Joystick(i)
            print(f"{i}: {j.get_name()}  axes={j.get_numaxes()} buttons={j.get_numbuttons()}")
        print(f"{pygame.joystick.get_count()} joystick(s)")
        return 0
    mapping = InputMapping(device=a.device, joystick_index=a.joystick_index, steer_axis=a.steer_axis,
                           throttle_axis=a.throttle_axis, brake_axis=a.brake_axis, invert_steer=a.invert_steer,
                           steer_gain=a.steer_gain, pedal_released=a.pedal_released, pedal_pressed=a.pedal_pressed)
    out = a.out or paths.ROOT / "runs_local" / f"human_demos_{_time.strftime('%Y%m%d_%H%M%S')}.npz"
    cmd = " ".join(["python -m selfevo_lite record-demos"] + list(argv))
    log = record_human(mapping=mapping, seed=a.seed, n_episodes=a.episodes, realtime=not a.no_realtime,
                       max_steps=a.max_steps, keep_crashes=a.keep_crashes, command=cmd)
    save_demos(log, out)
    print(json.dumps({"out": str(out), "episodes": log.n_episodes, "records": len(log),
                      "outcomes": [e["outcome"] for e in log.meta["episodes"]]}, indent=1))
    return 0
