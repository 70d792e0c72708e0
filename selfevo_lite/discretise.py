"""Chapter 4: the discretisation factor η and the lateral target grid (paper Section IV.D).

The mixed policy outputs a continuous lateral target ``d_f`` (road-frame y, m). Before the receding
horizon optimiser (chapter 5) sees it, it is snapped to a grid whose coarseness the SAC agent chooses
through the discretisation factor η:

.. math::

    n = \\lfloor \\kappa\\,\\eta + \\sigma \\rfloor \\quad\\text{(layer count)}, \\qquad
    \\Delta x = \\frac{l_{max} - l_{min}}{n}, \\qquad
    P_i = l_{min} + i\\,\\Delta x,\\; i = 0..n, \\qquad
    \\delta f_{closest} = \\arg\\min_{P_i} |P_i - d_f|.

| function | paper symbol | returns |
|---|---|---|
| :func:`layer_count` (η, κ, σ) | n = ⌊κη + σ⌋ (at least 1) | int |
| :func:`lateral_grid` (l_min, l_max, n) | P_0..P_n | ``(n+1,)`` array, m |
| :func:`snap_lateral` (d_f, l_min, l_max, n) | δf_closest | float (or array for array ``d_f``), m |
| :func:`grid_span` (scene, span) | the (l_min, l_max) the grid spans | (float, float), m |
| :func:`snap_for_scene` (scene, d_f, η, ...) | n, then δf_closest on the scene's span | float, m |

Defaults (documented choice, the paper gives no numbers): ``KAPPA = 1`` and ``SIGMA = 0``, so that
n = ⌊η⌋ and the SAC action's η dimension maps to ``[ETA_MIN, ETA_MAX] = [1, 12]``: η = 1 is the
coarsest grid (n = 1, two points), η = 12 a grid of 13 points (under 1 m spacing on a 3-lane road),
and η → ∞ the continuous limit the paper describes.

**Prose vs equations.** The paper says "η → 1 degenerates into following the global path", but its
equations give n = ⌊κ + σ⌋ ≥ 1 points *plus one*: with n = 1 the grid is {l_min, l_max}, the two ends
of the span, never a single path. We follow the equations. Where the grid spans the road *edges*
(``span='edges'``, the paper's literal l_min/l_max) the two n = 1 points are the road edges themselves,
which a car cannot centre on; spanning the outer *lane centres* (``span='lane_centres'``: l_min and
l_max moved inwards by half a lane, our default) makes n = 1 mean "leftmost or rightmost lane" and
n = lanes − 1 hit every lane centre exactly, which is the closest the equations come to "following the
global path" (the lane centre lines). Chapter 4 draws both.

Tie-break: where d_f lies exactly half-way between two grid points the lower index (smaller y) wins,
the first minimiser, as ``numpy.argmin`` would pick. Targets outside the span snap to its nearest end.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: default proportionality coefficient κ of n = ⌊κη + σ⌋
KAPPA: float = 1.0
#: default offset coefficient σ of n = ⌊κη + σ⌋
SIGMA: float = 0.0
#: the η range the SAC action's η dimension is mapped to (chapter 3's action map)
ETA_MIN: float = 1.0
ETA_MAX: float = 12.0
#: a fixed η for the ``bc_rho`` baseline: n = 2, i.e. the three lane centres of the default 3-lane road
#: on the ``'lane_centres'`` span
ETA_DEFAULT: float = 2.0
#: the spans a grid may cover
SPANS: tuple[str, ...] = ("edges", "lane_centres")
DEFAULT_SPAN: str = "lane_centres"


def _finite(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r}: expected a finite real number")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} = {value!r}: expected a finite real number")
    return v


def _check_span(l_min: Any, l_max: Any) -> tuple[float, float]:
    lo, hi = _finite("l_min", l_min), _finite("l_max", l_max)
    if not hi > lo:
        raise ValueError(f"l_max = {hi!r} must be larger than l_min = {lo!r} (road-frame y, m)")
    return lo, hi


def _check_n(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        if isinstance(n, (float, np.floating)) and math.isfinite(n) and float(n).is_integer():
            n = int(n)
        else:
            raise ValueError(f"n = {n!r}: expected an integer layer count >= 1")
    if n < 1:
        raise ValueError(f"n = {n!r}: expected an integer layer count >= 1")
    return int(n)


def layer_count(eta: float, kappa: float = KAPPA, sigma: float = SIGMA) -> int:
    """The paper's layer count n = ⌊κ·η + σ⌋, clipped to at least 1.

    Args:
        eta: discretisation factor η (dimensionless, finite).
        kappa: proportionality coefficient κ.
        sigma: offset coefficient σ.
    Raises:
        ValueError: for non-finite inputs.
    """
    e, k, s = _finite("eta", eta), _finite("kappa", kappa), _finite("sigma", sigma)
    # tiny tolerance so that e.g. κη+σ = 2.9999999999 from float noise still floors to 3
    return max(1, int(math.floor(k * e + s + 1e-9)))


def lateral_grid(l_min: float, l_max: float, n: int) -> np.ndarray:
    """The n + 1 grid points P_i = l_min + i·Δx, Δx = (l_max − l_min)/n (road-frame y, m), shape ``(n+1,)``."""
    lo, hi = _check_span(l_min, l_max)
    n = _check_n(n)
    dx = (hi - lo) / n
    grid = lo + dx * np.arange(n + 1, dtype=float)
    grid[-1] = hi  # exact end point despite rounding
    return grid


def snap_lateral(d_f: Any, l_min: float, l_max: float, n: int) -> Any:
    """δf_closest: the grid point P_i closest to the lateral target ``d_f`` (m).

    ``d_f`` may be a scalar (returns a float) or an array (returns an array of the same shape).
    Ties go to the lower index; targets outside [l_min, l_max] snap to the nearest end.
    """
    lo, hi = _check_span(l_min, l_max)
    n = _check_n(n)
    d = np.asarray(d_f, dtype=float) if not isinstance(d_f, (str, bytes)) else None
    if d is None or not np.all(np.isfinite(d)):
        raise ValueError(f"d_f = {d_f!r}: expected finite lateral target(s) in metres")
    dx = (hi - lo) / n
    # index of the closest point; ceil(r - 0.5) keeps the lower index on an exact tie
    i = np.clip(np.ceil((d - lo) / dx - 0.5), 0, n)
    out = np.where(i >= n, hi, lo + i * dx)
    if out.ndim == 0:
        return float(out)
    return out


def grid_span(scene: Any, span: str = DEFAULT_SPAN) -> tuple[float, float]:
    """The (l_min, l_max) the grid covers for a :class:`~selfevo_lite.scene.Scene`.

    ``'edges'``: the road edges ``scene.l_min, scene.l_max`` (the paper's literal definition).
    ``'lane_centres'``: the outermost lane centres (edges moved inwards by half a lane width); for a
    one-lane road both ends coincide, and the grid falls back to the edges.
    """
    if span not in SPANS:
        raise ValueError(f"span = {span!r}: expected one of {SPANS}")
    lo, hi = _check_span(scene.l_min, scene.l_max)
    if span == "edges":
        return lo, hi
    centres = sorted(float(c) for c in scene.lane_centers) if scene.lane_centers else []
    if len(centres) >= 2:
        return centres[0], centres[-1]
    half = float(scene.lane_width) / 2.0
    if hi - lo > 2 * half + 1e-9:
        return lo + half, hi - half
    return lo, hi


def snap_for_scene(scene: Any, d_f: float, eta: float, kappa: float = KAPPA, sigma: float = SIGMA,
                   span: str = DEFAULT_SPAN) -> float:
    """n = layer_count(η, κ, σ), then δf_closest on the scene's grid span (m)."""
    lo, hi = grid_span(scene, span)
    return snap_lateral(d_f, lo, hi, layer_count(eta, kappa, sigma))
