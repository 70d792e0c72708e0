"""The structured, read-only scene view (chapter 1) that the RHO, the rule driver and the plots read.

One frame everywhere (``shared/design.md``): highway-env's road frame, x along the road (m), y lateral
(m) growing to the *right* of a vehicle heading +x, heading φ in rad (positive turns towards +y).

Lateral road edges: ``l_min`` is the smallest road y (the *left* edge when driving +x) and ``l_max`` the
largest (the right edge), so ``l_min < l_max`` always holds and the η grid ``P_i = l_min + iΔx`` of
chapter 4 runs from one to the other. The paper's ego-relative distances to the edges are
``l_min - ego.y`` and ``l_max - ego.y``.

| object | field | unit |
|---|---|---|
| ``EgoView`` | x, y, heading, speed, steering, accel, length, width, wheelbase | m, m, rad, m/s, rad, m/s², m, m, m |
| ``Participant`` | kind ('vehicle' / 'pedestrian' / 'obstacle'), id, x, y, length, width, heading, speed | –, –, m, m, m, m, rad, m/s |
| ``Scene`` | time_s, ego, participants, l_min, l_max, lane_centers, lane_width, road_length, v_max | s, –, –, m, m, m, m, m, m/s |

``Participant.x, y`` is the centre of its footprint; ``length`` runs along its heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class EgoView:
    """The ego vehicle as the planner sees it (centre of the footprint, road frame)."""

    x: float
    y: float
    heading: float
    speed: float
    steering: float = 0.0
    accel: float = 0.0
    length: float = 5.0
    width: float = 2.0
    wheelbase: float = 2.5


@dataclass(frozen=True)
class Participant:
    """Another road user or a static obstacle (speed 0)."""

    kind: str
    id: int
    x: float
    y: float
    length: float
    width: float
    heading: float
    speed: float

    @property
    def vx(self) -> float:
        """Velocity along x, m/s."""
        return self.speed * math.cos(self.heading)

    @property
    def vy(self) -> float:
        """Velocity along y, m/s."""
        return self.speed * math.sin(self.heading)

    def corners(self) -> list[tuple[float, float]]:
        """The four footprint corners (x, y) in the road frame."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        hl, hw = self.length / 2, self.width / 2
        return [
            (self.x + c * dx - s * dy, self.y + s * dx + c * dy)
            for dx, dy in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))
        ]


@dataclass(frozen=True)
class Scene:
    """A snapshot of everything the planner may read at one time step."""

    time_s: float
    ego: EgoView
    participants: tuple[Participant, ...] = field(default_factory=tuple)
    l_min: float = -2.0
    l_max: float = 10.0
    lane_centers: tuple[float, ...] = (0.0, 4.0, 8.0)
    lane_width: float = 4.0
    road_length: float = 430.0
    v_max: float = 20.0
