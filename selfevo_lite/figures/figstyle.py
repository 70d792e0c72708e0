"""The book's one palette: every figure colours the ego, the other road users, the road and the five
methods from :data:`COLORS`, so a pedestrian or a method looks the same in every chapter.

| key | colour | drawn for |
|---|---|---|
| ``ego`` | blue | the ego vehicle (the bird's-eye views of chapters 1, 5, 7) |
| ``vehicle`` ``pedestrian`` ``obstacle`` | grey, red, brown | the other participants, by ``Participant.kind`` |
| ``cut_in`` | cyan | the vehicle that cuts in (chapter 7), picked out from the grey traffic |
| ``road`` ``road_edge`` ``lane_line`` | light grey, black, black | the road surface, its edges l_min / l_max, the dashed lane lines |
| ``destination`` | green | the destination line at x = road_length |
| ``lidar`` | orange | lidar rays and scans |
| ``rl`` ``rule`` ``bc_rho`` ``rl_rho`` ``proposed`` | red, grey, purple, orange, blue | the five methods' lines, bands and bars |
"""

from __future__ import annotations

COLORS: dict[str, str] = {
    # road users
    "ego": "#1f77b4",
    "vehicle": "#7f7f7f",
    "pedestrian": "#d62728",
    "obstacle": "#8c564b",
    "cut_in": "#17becf",
    # the road
    "road": "#e8e8e8",
    "road_edge": "k",
    "lane_line": "k",
    "destination": "green",
    "lidar": "orange",
    # the five methods
    "rl": "tab:red",
    "rule": "tab:gray",
    "bc_rho": "tab:purple",
    "rl_rho": "tab:orange",
    "proposed": "tab:blue",
}


def rgb_int(name: str) -> int:
    """``COLORS[name]`` as a 0xRRGGBB integer (the form three.js / meshcat materials take); ``name`` must
    hold a ``#rrggbb`` colour."""
    value = COLORS[name]
    if not (value.startswith("#") and len(value) == 7):
        raise ValueError(f"figstyle.COLORS[{name!r}] = {value!r}: expected a '#rrggbb' colour")
    return int(value[1:], 16)
