"""Chapter 7's figures: the real-vehicle test in simulation (paper Sec. VI.B) and the response to mixed
traffic, drawn from recorded episodes (:mod:`selfevo_lite.study.episode_log`, ``data/episodes/``).

| function | shows |
|---|---|
| :func:`figure_real_vehicle_bev` | bird's-eye view of the three real_vehicle_test events, one row per method |
| :func:`figure_sensor_traces` | the paper's six "sensor recording" panels from the simulated ego state |
| :func:`figure_mixed_traffic_response` | speed, lateral position, pedestrian crossings and lead changes over time |
| :func:`chapter7_figures` | writes ch07_bev.png, ch07_sensors.png, ch07_mixed_traffic.png (the ``figures`` command) |
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from selfevo_lite.figures.bev import draw_box, draw_road
from selfevo_lite.figures.figstyle import COLORS
from selfevo_lite.study.episode_log import (EPISODES, SENSOR_CHANNELS, EpisodeLog, crossing_intervals, episode_path,
                                      lead_changes, lead_vehicle, sensor_traces)

#: The baselines drawn next to the proposed method, in this order (those recorded).
PREFERRED_BASELINES = ("bc_rho", "rule")


def _road(ax, road: dict, x0: float, x1: float):
    """The recorded road (an :class:`EpisodeLog` ``road`` dict) in [x0, x1], y exaggerated (no equal aspect)."""
    return draw_road(ax, x0, x1, float(road["l_min"]), float(road["l_max"]), road["lane_centers"],
                     float(road["road_length"]), pad_m=2.5)


def _event_windows(log):
    """(title, x0, x1, t0, t1, participant ids) of the three events of a real_vehicle_test log."""
    ev = {e["kind"]: e for e in reversed(log.events)}
    e = log.ego()
    t_end = float(e["t"][-1])
    out = []
    ob = ev.get("obstacle")
    if ob:
        x0 = min(float(e["x"][0]) - 5.0, ob["x"] - 45.0)
        k = np.flatnonzero((e["x"] > x0) & (e["x"] < ob["x"] + 35.0))
        t0, t1 = (float(e["t"][k[0]]), float(e["t"][k[-1]])) if len(k) else (0.0, 0.0)
        out.append(("a) diagonal obstacle", x0, ob["x"] + 35.0, t0, t1, [ob["id"]]))
    ped = ev.get("pedestrian_steps_out")
    if ped:
        t0 = max(0.0, ped["t"] - 1.0)
        done = ev.get("pedestrian_done")
        k0 = np.searchsorted(e["t"], t0)
        t1 = min(t_end, (done["t"] if done else t_end))
        out.append(("b) sudden pedestrian", min(e["x"][k0] - 10.0, ped["x"] - 45.0), ped["x"] + 30.0, t0, t1, [ped["id"]]))
    cut = ev.get("cut_in_appears")
    if cut:
        t0 = cut["t"]
        k0 = np.searchsorted(e["t"], t0)
        t1 = min(t_end, t0 + 14.0)
        k1 = min(len(e["x"]) - 1, np.searchsorted(e["t"], t1))
        out.append(("c) cut-in vehicle", e["x"][k0] - 25.0, max(e["x"][k1] + 35.0, e["x"][k0] + 80.0), t0, t1,
                    [cut["id"]]))
    return out


def figure_real_vehicle_bev(logs, snapshot_s: float = 1.0):
    """Bird's-eye view of the real_vehicle_test course: one row per method, one column per event.

    In each panel the ego's path (line) and ghosted footprints every ``snapshot_s`` seconds (later =
    darker, time-stamped), with the obstacle / pedestrian / cut-in vehicle drawn at the same instants.
    Args: ``logs``: list of :class:`selfevo_lite.study.episode_log.EpisodeLog` (same scenario). Returns the figure.
    """
    if not logs:
        raise ValueError("figure_real_vehicle_bev: no episode logs given")
    windows = [_event_windows(lg) for lg in logs]
    ncol = max(len(w) for w in windows) or 1
    fig, axes = plt.subplots(len(logs), ncol, figsize=(5.2 * ncol, 2.6 * len(logs) + 0.4), squeeze=False)
    for r, (lg, wins) in enumerate(zip(logs, windows)):
        method = lg.meta.get("method", "?")
        col = COLORS.get(method, COLORS["ego"])
        e = lg.ego()
        tracks = {pid: lg.participant(pid) for pid in lg.participant_ids()}
        for c in range(ncol):
            ax = axes[r][c]
            if c >= len(wins):
                ax.axis("off")
                continue
            title, x0, x1, t0, t1, ids = wins[c]
            _road(ax, lg.road, x0, x1)
            ax.plot(e["x"], e["y"], color=col, lw=1.2, zorder=3)
            times = np.arange(t0, t1 + 1e-9, snapshot_s)
            last_xy, stop = None, None  # a standing ego is drawn once, with its stop interval
            for j, t in enumerate(times):
                k = int(np.clip(np.searchsorted(e["t"], t - 1e-9), 0, len(e["t"]) - 1))
                a = 0.15 + 0.75 * (j + 1) / len(times)
                standing = last_xy is not None and math.hypot(e["x"][k] - last_xy[0], e["y"][k] - last_xy[1]) < 0.5
                if standing:
                    stop = (stop[0] if stop else times[j - 1], t, e["x"][k], e["y"][k])
                elif x0 - 5 <= e["x"][k] <= x1 + 5:
                    last_xy = (e["x"][k], e["y"][k])
                    draw_box(ax, e["x"][k], e["y"][k], 5.0, 2.0, e["heading"][k], fc=col, ec="k", lw=0.4, alpha=a, zorder=4)
                    if j % 2 == 0 or j == len(times) - 1:
                        ax.annotate(f"{e['t'][k]:.0f}s", (e["x"][k], e["y"][k] - 1.4), fontsize=6, ha="center", color=col,
                                    zorder=6)
                if stop and (not standing or j == len(times) - 1) and stop[1] - stop[0] >= 2.0:
                    draw_box(ax, stop[2], stop[3], 5.0, 2.0, e["heading"][k], fc=col, ec="k", lw=0.8, alpha=0.9, zorder=4)
                    ax.annotate(f"stopped {stop[0]:.0f}–{stop[1]:.0f} s", (stop[2], stop[3] - 2.3), fontsize=7, ha="center",
                                color=col, zorder=6, fontweight="bold")
                if not standing:
                    stop = None
                for pid in ids:
                    tr = tracks.get(pid)
                    if tr is None or not len(tr["t"]):
                        continue
                    i = np.searchsorted(tr["t"], t - 1e-9)
                    if i >= len(tr["t"]) or abs(tr["t"][i] - t) > 0.15:
                        continue
                    kind = tr["kind"]
                    fc = COLORS["cut_in" if kind == "vehicle" else kind]  # the only vehicle drawn is the cut-in one
                    draw_box(ax, tr["x"][i], tr["y"][i], tr["length"], tr["width"], tr["heading"][i], fc=fc, ec="k",
                             lw=0.4, alpha=1.0 if kind == "obstacle" else a, zorder=5)
                    if kind != "obstacle" and (j % 2 == 0 or j == len(times) - 1):
                        ax.annotate(f"{t:.0f}s", (tr["x"][i] + 1.5, tr["y"][i] + 0.4), fontsize=6, color=fc, zorder=6)
            o = lg.outcome
            res = ("collision with " + str(o.get("collided_with"))) if o.get("crashed") else (
                "arrived" if o.get("arrived") else "time limit")
            ax.set_title(f"{lg.label}: {title}" + (f"  [{res}]" if c == len(wins) - 1 else ""), fontsize=9)
    fig.suptitle("real_vehicle_test in simulation, bird's-eye view (y exaggerated; ghosted footprints every "
                 f"{snapshot_s:g} s, later = darker)", fontsize=10)
    fig.tight_layout()
    return fig


def figure_sensor_traces(logs):
    """The six "sensor" panels of the paper's Fig. 'Sensor recording results' from the simulated ego state.

    a) heading, b) steering angle, c) velocity, d) yaw rate, e) longitudinal and f) lateral
    acceleration over time steps (0.1 s), one line per method (:func:`selfevo_lite.study.episode_log.sensor_traces`).
    """
    if not logs:
        raise ValueError("figure_sensor_traces: no episode logs given")
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    ref = max(logs, key=lambda lg: len(lg.events))  # the run that met the most events marks them
    for lg in logs:
        s = sensor_traces(lg)
        col = COLORS.get(lg.meta.get("method", ""))
        for ax, (key, name, unit) in zip(axes.flat, SENSOR_CHANNELS):
            ax.plot(s["step"], s[key], lw=1.0, color=col, label=lg.label)
    for i, (ax, (key, name, unit)) in enumerate(zip(axes.flat, SENSOR_CHANNELS)):
        ax.set_title(f"{'abcdef'[i]}) {name}", fontsize=10)
        ax.set_ylabel(f"{name} ({unit})", fontsize=8)
        ax.grid(alpha=0.3)
        for ev in ref.events:
            if ev["kind"] in ("pedestrian_steps_out", "cut_in_start"):
                ax.axvline(ev["t"] / ref.dt_s, color="#999999", lw=0.8, ls="--")
    for ax in axes[-1]:
        ax.set_xlabel("time step (0.1 s)")
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Simulated sensor recording, real_vehicle_test (dashed: pedestrian steps out / cut-in starts, "
                 f"{ref.label} run)", fontsize=10)
    fig.tight_layout()
    return fig


def figure_mixed_traffic_response(logs, lookahead_m: float = 60.0):
    """The mixed-traffic response: per method (column) speed, lateral position and events over time.

    Events: pedestrian crossings within ``lookahead_m`` ahead of the ego (shaded), lead-vehicle changes
    (ticks), the collision if any (red x). Lateral position is plotted with y growing downwards like the
    bird's-eye view, lane centres dotted.
    """
    if not logs:
        raise ValueError("figure_mixed_traffic_response: no episode logs given")
    fig, axes = plt.subplots(3, len(logs), figsize=(5.8 * len(logs), 7.2), sharex="col", squeeze=False,
                             gridspec_kw={"height_ratios": [2, 2, 1.2]})
    for c, lg in enumerate(logs):
        col = COLORS.get(lg.meta.get("method", ""), COLORS["ego"])
        e = lg.ego()
        ax_v, ax_y, ax_e = axes[0][c], axes[1][c], axes[2][c]
        ax_v.plot(e["t"], e["speed"], color=col, lw=1.2)
        ax_v.set_ylabel("ego speed (m/s)")
        ax_v.set_title(f"{lg.label}: mixed_traffic seed {lg.meta.get('seed')}", fontsize=10)
        ax_y.plot(e["t"], e["y"], color=col, lw=1.2)
        for yc in lg.road["lane_centers"]:
            ax_y.axhline(yc, color="#aaaaaa", lw=0.8, ls=":")
        ax_y.set_ylim(lg.road["l_max"], lg.road["l_min"])
        ax_y.set_ylabel("lateral position y (m)")
        # events
        rows = []
        for cr in crossing_intervals(lg):
            t_end = cr["t_end"] if cr["t_end"] is not None else float(e["t"][-1])
            k0, k1 = np.searchsorted(e["t"], cr["t_start"]), np.searchsorted(e["t"], t_end)
            dx = cr["x"] - e["x"][k0:k1 + 1]
            near = bool(np.any((dx > -3.0) & (dx < lookahead_m)))
            for ax in (ax_v, ax_y):
                ax.axvspan(cr["t_start"], t_end, color=COLORS["pedestrian"], alpha=0.22 if near else 0.07, lw=0)
            rows.append(("pedestrian", cr["t_start"], t_end, near))
        for i, (_, t0, t1, near) in enumerate(rows):
            yy = 0.7 + 0.6 * i / max(1, len(rows) - 1)
            ax_e.plot([t0, t1], [yy, yy], color=COLORS["pedestrian"], lw=5 if near else 2, alpha=0.85 if near else 0.35,
                      solid_capstyle="butt")
        ch = lead_changes(lg)
        ax_e.plot([x["t"] for x in ch], [0, ] * len(ch), "|", color="k", ms=12)
        lead = lead_vehicle(lg)
        gaps = []
        for k, f in enumerate(lg.frames):
            p = next((p for p in f["parts"] if p[0] == lead[k]), None)
            gaps.append(p[2] - f["ego"]["x"] if p is not None else np.nan)
        ax_v2 = ax_v.twinx()
        ax_v2.plot(e["t"], gaps, color="#7f7f7f", lw=0.8, alpha=0.7)
        ax_v2.set_ylabel("lead gap (m), grey", fontsize=8, color="#555555")
        ax_v2.set_ylim(0, 80)
        if lg.outcome.get("crashed"):
            for ax in (ax_v, ax_y):
                ax.plot(e["t"][-1], (e["speed"] if ax is ax_v else e["y"])[-1], "x", color="red", ms=10, mew=2)
        ax_e.set_yticks([0, 1])
        ax_e.set_yticklabels(["lead vehicle\nchanges", "pedestrian\ncrossing"], fontsize=8)
        ax_e.set_ylim(-0.6, 1.6)
        ax_e.set_xlabel("time (s)")
        o = lg.outcome
        ax_e.set_title(f"{len(rows)} crossings ({sum(r[3] for r in rows)} within {lookahead_m:.0f} m ahead), "
                       f"{len(ch)} lead changes, " + ("collision: " + str(o.get("collided_with")) if o.get("crashed")
                                                    else ("arrived" if o.get("arrived") else "time limit")), fontsize=8)
        for ax in (ax_v, ax_y, ax_e):
            ax.grid(alpha=0.3)
    fig.suptitle("Response to mixed dynamic traffic flow (shaded: pedestrian crossing; darker = within "
                 f"{lookahead_m:.0f} m ahead of the ego)", fontsize=10)
    fig.tight_layout()
    return fig


def chapter7_logs(scenario: str, episodes_dir=None, seed: int = 0, limit: int = 3):
    """The shipped episode logs of ``scenario`` to draw, in the order proposed, bc_rho, rule (those
    recorded), at most ``limit``. Returns a list of EpisodeLog (possibly empty)."""
    folder = Path(episodes_dir) if episodes_dir else EPISODES
    logs = []
    p = episode_path(scenario, "proposed", seed, folder)
    if p.exists():
        logs.append(EpisodeLog.load(p))
    for b in PREFERRED_BASELINES:
        p = episode_path(scenario, b, seed, folder)
        if p.exists():
            logs.append(EpisodeLog.load(p))
    return logs[:limit]


def chapter7_figures(out_dir, episodes_dir=None) -> list:
    """Write the chapter-7 PNGs into ``out_dir`` from the shipped episode logs (data/episodes/):
    ch07_bev.png, ch07_sensors.png (real_vehicle_test), ch07_mixed_traffic.png. Returns the paths
    written; a figure whose logs are missing is skipped with a message."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    rv = chapter7_logs("real_vehicle_test", episodes_dir)
    mt = chapter7_logs("mixed_traffic", episodes_dir)
    jobs = [("ch07_bev.png", figure_real_vehicle_bev, rv), ("ch07_sensors.png", figure_sensor_traces, rv),
            ("ch07_mixed_traffic.png", figure_mixed_traffic_response, mt)]
    for name, fn, logs in jobs:
        if not logs:
            print(f"{name}: no episode logs in data/episodes/ (python -m selfevo_lite record-episodes ...); skipped")
            continue
        fig = fn(logs)
        fig.savefig(out / name, dpi=110, metadata={"Software": None})
        plt.close(fig)
        written.append(out / name)
    return written
