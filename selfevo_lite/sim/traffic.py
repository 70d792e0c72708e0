"""Traffic neighbour queries computed once per sim step (chapter 1's road, same answers as highway-env).

highway-env's IDM + MOBIL vehicles ask ``Road.neighbour_vehicles(vehicle, lane_index)`` for the
preceding and following entity on a lane, about a dozen times per 0.1 s sim step on our road; each
call projects *every* other entity on that lane with ``lane.local_coordinates`` and ``lane.on_lane``.
Nothing moves while the vehicles decide (``Road.act``), so :class:`TrafficRoad` projects every entity
on a lane once per ``act`` and keeps, per lane, the on-lane entities sorted by their longitudinal
coordinate s (m); a query is then a binary search.

The answers are exactly highway-env's (same objects, so bit-identical trajectories):

* candidates are ``road.vehicles + road.objects`` in that order, minus the vehicle itself and
  ``Landmark`` objects, that are on the lane with a 1 m margin (``lane.on_lane(..., margin=1)``);
* s of the vehicle and of each candidate is the lane's ``local_coordinates``;
* the front is the smallest s_v with s ≤ s_v (of equal s_v, the *last* in list order), the rear the
  largest s_v with s_v < s (of equal s_v, the *first*).

For a ``StraightLane`` along +x (direction exactly (1, 0), our road) ``local_coordinates`` is exactly
(x − x₀, y − y₀): the dot products multiply by 1 and 0, so the lanes are projected as whole arrays.
Other lanes are projected with their own ``local_coordinates``/``on_lane`` (still once per step).
Queries outside ``act`` (positions may have been changed by hand), queries with
``neighbour_vehicles_connected_lanes`` and ``fast_neighbours = False`` use highway-env's own method.
"""

from __future__ import annotations

from bisect import bisect_left

import numpy as np
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.objects import Landmark

ON_LANE_MARGIN_M = 1.0
"""The margin (m) of highway-env's on-lane test in ``Road.neighbour_vehicles``."""


def _along_x(lane: AbstractLane) -> bool:
    """True for a StraightLane along +x whose geometry methods are highway-env's own."""
    return (type(lane).local_coordinates is StraightLane.local_coordinates
            and type(lane).on_lane is AbstractLane.on_lane
            and type(lane).width_at is StraightLane.width_at
            and float(lane.direction[0]) == 1.0 and float(lane.direction[1]) == 0.0)


class _LaneOrder:
    """The on-lane candidates of one lane at one moment: ``s`` sorted ascending (m), ``objs`` alike
    (equal s in list order)."""

    __slots__ = ("s", "objs")

    def __init__(self, s: list[float], objs: list) -> None:
        self.s, self.objs = s, objs

    def neighbours(self, vehicle, s: float):
        """(front, rear) of a vehicle at longitudinal coordinate s (m) on this lane; see the module docstring."""
        if s != s:  # NaN: highway-env's comparisons are all False
            return None, None
        ss, objs, n = self.s, self.objs, len(self.s)
        i = bisect_left(ss, s)  # ss[:i] < s <= ss[i:]
        front = None
        j = i
        while j < n and objs[j] is vehicle:
            j += 1
        if j < n:
            val, k = ss[j], j
            while k + 1 < n and ss[k + 1] == val:
                k += 1
            while objs[k] is vehicle:
                k -= 1
            front = objs[k]
        rear = None
        j = i - 1
        while j >= 0 and objs[j] is vehicle:
            j -= 1
        if j >= 0:
            val = ss[j]
            while j - 1 >= 0 and ss[j - 1] == val:
                j -= 1
            while objs[j] is vehicle:
                j += 1
            rear = objs[j]
        return front, rear


class TrafficRoad(Road):
    """highway-env's ``Road`` whose ``neighbour_vehicles`` is answered from per-lane sorted orders built
    once per ``act`` (see the module docstring).

    Args (besides ``Road``'s): fast_neighbours: True → the per-step orders; False → highway-env's own
    scan for every query (same answers, slower; for checking or reading highway-env's code path).
    """

    def __init__(self, network: RoadNetwork = None, vehicles=None, road_objects=None, np_random=None,
                 record_history: bool = False, neighbour_vehicles_connected_lanes: bool = False,
                 fast_neighbours: bool = True) -> None:
        super().__init__(network, vehicles, road_objects, np_random, record_history,
                         neighbour_vehicles_connected_lanes)
        self.fast_neighbours = bool(fast_neighbours)
        self._acting = False
        self._orders: dict[int, _LaneOrder] = {}
        self._cands: list | None = None
        self._cands_xy: np.ndarray | None = None
        self._counts = (0, 0)

    def act(self) -> None:
        """Decide the actions of each entity; neighbour queries meanwhile use this moment's lane orders."""
        self._orders, self._cands, self._acting = {}, None, True
        try:
            super().act()
        finally:
            self._acting, self._orders, self._cands = False, {}, None

    def _candidates(self) -> tuple[list, np.ndarray]:
        counts = (len(self.vehicles), len(self.objects))
        if self._cands is None or counts != self._counts:  # (an entity added during act: rebuild)
            self._orders, self._counts = {}, counts
            self._cands = [v for v in self.vehicles + self.objects if not isinstance(v, Landmark)]
            self._cands_xy = np.array([v.position for v in self._cands], dtype=float).reshape(-1, 2)
        return self._cands, self._cands_xy

    def _order(self, lane: AbstractLane) -> _LaneOrder:
        cands, xy = self._candidates()
        order = self._orders.get(id(lane))
        if order is not None:
            return order
        if _along_x(lane):
            s = xy[:, 0] - lane.start[0]
            lat = xy[:, 1] - lane.start[1]
            on = ((np.abs(lat) <= lane.width / 2 + ON_LANE_MARGIN_M) & (-lane.VEHICLE_LENGTH <= s)
                  & (s < lane.length + lane.VEHICLE_LENGTH))
            idx = np.flatnonzero(on)
            s_on = s[idx]
            perm = np.argsort(s_on, kind="stable")
            order = _LaneOrder(s_on[perm].tolist(), [cands[int(idx[p])] for p in perm])
        else:
            rows = []
            for k, v in enumerate(cands):
                s_v, lat_v = lane.local_coordinates(v.position)
                if lane.on_lane(v.position, s_v, lat_v, margin=ON_LANE_MARGIN_M):
                    rows.append((s_v, k))
            rows.sort()
            order = _LaneOrder([r[0] for r in rows], [cands[r[1]] for r in rows])
        self._orders[id(lane)] = order
        return order

    def neighbour_vehicles(self, vehicle, lane_index: LaneIndex = None):
        """(preceding, following) entity of ``vehicle`` on ``lane_index`` (default its lane), exactly as
        highway-env's ``Road.neighbour_vehicles``."""
        if not (self.fast_neighbours and self._acting) or self.neighbour_vehicles_connected_lanes:
            return super().neighbour_vehicles(vehicle, lane_index)
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        s = lane.local_coordinates(vehicle.position)[0]
        return self._order(lane).neighbours(vehicle, s)
