"""Chapter 2 — demonstration logs: the format and the label slicing.

The paper (Sec. IV.B) recorded a human on a Logitech G29 driving simulator. We have no human here, so
the shipped demonstrations come from a *scripted expert* (:class:`selfevo_lite.bc.expert.CarefulExpert`)
built on the chapter-1 rule driver (IDM + MOBIL); ``python -m selfevo_lite record-demos``
(:mod:`selfevo_lite.bc.demo_recorder`) lets a person drive with a keyboard, joystick or G29 wheel and
writes exactly the same format. Both build their logs with :class:`EpisodeBuffer`.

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
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from selfevo_lite import manifest, paths
from selfevo_lite.config import UserError
from selfevo_lite.kinematics import DT_S

#: Format version written into ``meta_json``.
FORMAT_VERSION = 1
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


class DemoFileError(UserError):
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


# ------------------------------------------------------------------------- building a log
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
