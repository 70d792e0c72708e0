"""Bird's-eye-view drawing of a :class:`selfevo_lite.scene.Scene` with matplotlib (chapter 1, reused later).

The road frame is drawn as seen from above with the driving direction (+x) to the right of the page
and **y growing downwards** (the y-axis is inverted), exactly like highway-env's renderer: the ego's
right (+y) is then down the page and the lidar's "clockwise" is clockwise on the page.

* :func:`draw_road` — road surface, edges, dashed lane lines and the destination line in an x window.
* :func:`draw_box` — one footprint (a rotated rectangle) at a pose.
* :func:`draw_scene` — the road, every participant's footprint, the ego, optional lidar rays.
* :func:`draw_lidar_polar` — a polar plot of a lidar scan, ray 0 at the top (ahead), clockwise.
* :func:`draw_trajectory` — an x–y path on top of a BEV axis.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from matplotlib.patches import Polygon

from selfevo_lite.figures.figstyle import COLORS
from selfevo_lite.scene import Scene


def draw_box(ax, x: float, y: float, length: float, width: float, heading: float, **kw):
    """A ``length`` × ``width`` (m) footprint centred at (x, y) (road frame, m) turned by ``heading``
    (rad); ``kw`` go to :class:`matplotlib.patches.Polygon` (facecolor, edgecolor, alpha, zorder, …)."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = length / 2, width / 2
    pts = [(x + c * dx - s * dy, y + s * dx + c * dy) for dx, dy in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))]
    ax.add_patch(Polygon(pts, closed=True, **kw))


def draw_road(ax, x0: float, x1: float, l_min: float, l_max: float, lane_centers: Sequence[float],
              road_length: float | None = None, pad_m: float = 4.0):
    """The road in the window [x0, x1] (m): surface between the edges ``l_min`` and ``l_max`` (m), dashed
    lane lines half-way between neighbouring ``lane_centers`` (m) and, when it lies in the window, the
    destination line at ``road_length`` (m). Sets the limits with ``pad_m`` (m) beside the road, y growing
    downwards (the ego's right is down the page), and the axis labels. Returns ``ax``."""
    ax.axhspan(l_min, l_max, color=COLORS["road"], zorder=0)
    ax.axhline(l_min, color=COLORS["road_edge"], lw=1.2)
    ax.axhline(l_max, color=COLORS["road_edge"], lw=1.2)
    for i in range(1, len(lane_centers)):
        ax.axhline(0.5 * (lane_centers[i - 1] + lane_centers[i]), color=COLORS["lane_line"], lw=0.8, ls=(0, (6, 6)))
    if road_length is not None and x0 <= road_length <= x1:
        ax.axvline(road_length, color=COLORS["destination"], lw=2, ls="--")
    ax.set_xlim(x0, x1)
    ax.set_ylim(l_max + pad_m, l_min - pad_m)  # y grows downwards (the ego's right is down)
    ax.set_xlabel("x along the road (m)")
    ax.set_ylabel("y (m, +y = right)")
    return ax


def draw_scene(ax, scene: Scene, behind_m: float = 30.0, ahead_m: float = 70.0,
               lidar: Sequence[float] | None = None, lidar_range_m: float = 50.0, title: str | None = None,
               label_kinds: bool = True):
    """Draw ``scene`` on ``ax`` in the window [ego.x − behind_m, ego.x + ahead_m].

    Args:
        lidar: optional 240 normalised lidar values (the state's LIDAR slice); hits are drawn as rays.
    Returns:
        ``ax``.
    """
    e = scene.ego
    x0, x1 = e.x - behind_m, e.x + ahead_m
    draw_road(ax, x0, x1, scene.l_min, scene.l_max, scene.lane_centers, scene.road_length)
    seen = set()
    for p in scene.participants:
        if not (x0 - 10 <= p.x <= x1 + 10):
            continue
        lab = p.kind if label_kinds and p.kind not in seen else None
        seen.add(p.kind)
        draw_box(ax, p.x, p.y, p.length, p.width, p.heading, facecolor=COLORS.get(p.kind, "0.5"), edgecolor="k",
                 lw=0.6, zorder=3, label=lab)
        if p.kind == "pedestrian":  # a 0.6 m footprint is tiny at road scale: add a marker
            ax.plot(p.x, p.y, "o", ms=4, color=COLORS["pedestrian"], mec="k", mew=0.5, zorder=4)
        if p.kind == "pedestrian" and p.speed > 0:
            ax.annotate("", xy=(p.x + 2.0 * p.vx, p.y + 2.0 * p.vy), xytext=(p.x, p.y),
                        arrowprops=dict(arrowstyle="->", color=COLORS["pedestrian"], lw=1.2), zorder=4)
    draw_box(ax, e.x, e.y, e.length, e.width, e.heading, facecolor=COLORS["ego"], edgecolor="k", lw=0.8, zorder=5,
             label="ego" if label_kinds else None)
    ax.plot([e.x, e.x + 0.5 * e.length * math.cos(e.heading)], [e.y, e.y + 0.5 * e.length * math.sin(e.heading)],
            color="w", lw=1.5, zorder=6)
    if lidar is not None:
        d = np.asarray(lidar, dtype=float) * lidar_range_m
        ang = e.heading + np.arange(len(d)) * (2 * np.pi / len(d))
        hit = d < lidar_range_m - 1e-6
        for a, r in zip(ang[hit], d[hit]):
            ax.plot([e.x, e.x + r * math.cos(a)], [e.y, e.y + r * math.sin(a)], color=COLORS["lidar"], lw=0.5, zorder=2)
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)
    return ax


def draw_lidar_polar(ax, lidar: Sequence[float], lidar_range_m: float = 50.0, title: str | None = None):
    """Polar plot of a scan (normalised values) on a polar ``ax``: ray 0 (ahead) at the top, clockwise."""
    d = np.asarray(lidar, dtype=float) * lidar_range_m
    ang = np.arange(len(d)) * (2 * np.pi / len(d))
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.plot(np.append(ang, ang[0]), np.append(d, d[0]), color=COLORS["lidar"], lw=1)
    hit = d < lidar_range_m - 1e-6
    ax.scatter(ang[hit], d[hit], s=6, color="k", zorder=3)
    ax.set_rmax(lidar_range_m)
    ax.set_xticks(np.deg2rad([0, 90, 180, 270]), ["ray 0\nahead", "ray 60\nright", "ray 120\nbehind", "ray 180\nleft"])
    if title:
        ax.set_title(title)
    return ax


def draw_trajectory(ax, xs: Sequence[float], ys: Sequence[float], **kw):
    """An x–y path (road frame) on a BEV axis."""
    kw.setdefault("color", COLORS["ego"])
    kw.setdefault("lw", 1.5)
    ax.plot(xs, ys, **kw)
    return ax
