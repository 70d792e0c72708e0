"""A meshcat 3D replay of a recorded episode (chapter 7): road, lanes, vehicles as boxes, pedestrians as
cylinders, the ego's planned RHO trajectory as a line, animated over time.

Two ways to show it:

* **Static HTML** (the default; what the book embeds): :class:`OfflineWindow` is a stand-in for
  meshcat's ``ViewerWindow`` that keeps the scene tree *in this process* — the same bookkeeping
  meshcat's zmq server does — so ``meshcat.Visualizer(window=OfflineWindow())`` works with no server,
  no socket and no network, and ``vis.static_html()`` returns one self-contained page: meshcat's
  three.js bundle (``viewer/dist/main.min.js``) inline and every scene command inline as base64
  msgpack, decoded with ``atob`` (no ``fetch``, no URL). :func:`iframe_html` wraps it in an
  ``<iframe class="selfevo-replay3d" srcdoc=...>`` for a notebook cell / the built book.
* **Live viewer** (opt-in, Jupyter): ``replay(log, live=True)`` starts meshcat's own zmq/tornado server
  (a local subprocess) and returns a ``meshcat.Visualizer``; show it with ``vis.jupyter_cell()``.

Coordinates. The road frame of the book (x along the road, y to the *right* of a vehicle heading +x,
heading φ positive towards +y) is left-handed seen from above with z up, so the scene maps
(x, y) ↦ (x, −y) and a heading φ ↦ a rotation of −φ about z. The whole world node is animated by
−x_ego(t) along x, so the ego stays near the origin where meshcat's camera looks.

Animation: one keyframe per ``stride`` frames of the log (0.1 s each), played at real time; three.js
interpolates linearly between keyframes. Participants not present in a frame (the cut-in vehicle before
it appears) are parked 100 m under the road. The plan line is ``PLAN_SEGMENTS`` thin boxes, each
keyframed (position, rotation, length) onto the latest plan's predicted ζ_0..ζ_Np.
"""

from __future__ import annotations

import base64
import html as _html
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from selfevo_lite import manifest
from selfevo_lite.config import ArgumentParser, output_file, positive_int
from selfevo_lite.figures.figstyle import rgb_int
from selfevo_lite.study.episode_log import EpisodeLog

PARK_Z = -100.0
CAR_HEIGHT_M = 1.5
PED_HEIGHT_M = 1.75
OBSTACLE_HEIGHT_M = 1.4
#: Road users in the book's palette (:mod:`selfevo_lite.figures.figstyle`); the 3D scene's own surfaces (asphalt,
#: lane paint, grass) and the planned path add theirs.
COLORS = {"ego": rgb_int("ego"), "vehicle": rgb_int("vehicle"), "obstacle": rgb_int("obstacle"),
          "pedestrian": rgb_int("pedestrian"), "cut_in": rgb_int("cut_in"),
          "road": 0x3a3a3a, "line": 0xffffff, "plan": 0xffd700, "grass": 0x6b8e23}


def _meshcat():
    """``(meshcat, meshcat.geometry, meshcat.transformations)``, imported on first use."""
    import meshcat  # optional dependency, only needed for the 3D replay
    from meshcat import geometry, transformations  # optional: meshcat is only needed for the 3D replay

    return meshcat, geometry, transformations


def meshcat_bundle_path() -> Path:
    """meshcat's three.js viewer bundle (``viewer/dist/main.min.js``)."""
    import meshcat  # optional: meshcat is only needed for the 3D replay

    return Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"


# ----------------------------------------------------------------------------------------------- window
class OfflineWindow:
    """In-process stand-in for ``meshcat.visualizer.ViewerWindow``: records commands, serves ``get_scene``.

    It keeps the scene tree exactly as meshcat's server does (``set_object`` replaces a node's object
    and clears its properties, ``delete`` removes a subtree, the last ``set_transform`` /
    ``set_animation`` of a node wins) and packs floats as float32 msgpack to halve the page size.
    """

    web_url = None

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree  # optional: meshcat is only needed for the 3D replay

        self._SceneTree = SceneTree
        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        import umsgpack  # optional: meshcat is only needed for the 3D replay
        from meshcat.servers.tree import find_node  # optional: meshcat is only needed for the 3D replay

        data = command.lower()
        kind = data["type"]
        blob = umsgpack.packb(data, force_float_precision="single")
        path = [p for p in str(data.get("path", "")).split("/") if p]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = blob
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = blob
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(blob)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = blob
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._SceneTree()
        else:
            raise ValueError(f"OfflineWindow: command type {kind!r} is not supported offline "
                             "(use replay(..., live=True) for a live viewer)")

    def commands(self) -> list[bytes]:
        """The msgpack blobs in the order meshcat's server would send them."""
        from meshcat.servers.tree import walk  # optional: meshcat is only needed for the 3D replay

        out = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                out.append(node.animation)
        return out

    def get_scene(self) -> str:
        """The self-contained HTML page (see :func:`static_page`)."""
        return static_page(self.commands())

    def open(self):  # pragma: no cover - nothing to open
        raise RuntimeError("OfflineWindow has no server: use vis.static_html() or replay(..., live=True)")

    def wait(self):  # pragma: no cover
        raise RuntimeError("OfflineWindow has no server to wait for")

    def get_image(self):  # pragma: no cover
        raise RuntimeError("OfflineWindow cannot capture images (no browser attached)")

    def close(self) -> None:
        pass


def static_page(commands: list[bytes], title: str = "selfevo-lite 3D replay") -> str:
    """One HTML page: meshcat's bundle inline, then each command decoded from inline base64 (no URLs).

    The body gets ``data-webgl`` = ``webgl2`` / ``webgl`` once three.js has its context, ``none`` if
    WebGL is unavailable (then a note replaces the canvas), and ``data-commands`` = how many commands
    were applied.
    """
    js = meshcat_bundle_path().read_text(encoding="utf-8")
    js = js.replace("</script", "<\\/script")  # cannot occur in practice; keeps the inline block well-formed
    payload = ",\n".join('"' + base64.b64encode(c).decode("ascii") + '"' for c in commands)
    return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{_html.escape(title)}</title>
<style>body {{ margin: 0; background: #dfe7ef; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#replay-note {{ position: absolute; left: 8px; bottom: 6px; font-size: 12px; color: #222;
  background: rgba(255,255,255,.7); padding: 2px 6px; border-radius: 3px; pointer-events: none; }}</style>
</head>
<body data-webgl="pending" data-commands="0">
<div id="meshcat-pane"></div>
<div id="replay-note">drag: rotate · scroll: zoom · right-drag: pan · Animations menu (top right): play / scrub</div>
<script>
{js}
</script>
<script>
(function () {{
  var cmds = [
{payload}
  ];
  function bytes(b64) {{
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }}
  var viewer;
  try {{
    viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  }} catch (err) {{
    document.body.dataset.webgl = "none";
    document.getElementById("replay-note").textContent = "3D replay unavailable: this browser has no WebGL (" + err + ")";
    return;
  }}
  window.viewer = viewer;
  var gl = viewer.renderer && viewer.renderer.getContext ? viewer.renderer.getContext() : null;
  document.body.dataset.webgl = gl ? ((typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext) ? "webgl2" : "webgl") : "none";
  var n = 0;
  for (var i = 0; i < cmds.length; i++) {{ viewer.handle_command_bytearray(bytes(cmds[i])); n++; }}
  document.body.dataset.commands = String(n);
}})();
</script>
</body>
</html>
"""


def offline_visualizer():
    """``meshcat.Visualizer`` on an :class:`OfflineWindow` (no server)."""
    import meshcat  # optional: meshcat is only needed for the 3D replay

    return meshcat.Visualizer(window=OfflineWindow())


def iframe_html(page: str, height_px: int = 480) -> str:
    """``<iframe class="selfevo-replay3d" srcdoc=...>``: embeds a static page in a notebook / the book."""
    esc = page.replace("&", "&amp;").replace('"', "&quot;")
    return (f'<div class="selfevo-replay3d-wrap" style="width:100%;height:{int(height_px)}px;resize:both;overflow:hidden">'
            f'<iframe class="selfevo-replay3d" title="3D replay" srcdoc="{esc}" '
            f'style="width:100%;height:100%;border:1px solid #ccc"></iframe></div>')


# ----------------------------------------------------------------------------------------------- scene
PLAN_SEGMENTS = 20


def _pose(transforms, x: float, y: float, z: float, heading: float) -> np.ndarray:
    """Road-frame pose → meshcat 4×4 (x, −y, z; rotation −φ about z)."""
    T = transforms.rotation_matrix(-heading, [0, 0, 1])
    T[:3, 3] = [x, -y, z]
    return T


def build_scene(vis: Any, log: EpisodeLog) -> dict[int, str]:
    """Draw the static road and create one object per participant; returns {participant id: node path}."""
    _, geometry, transforms = _meshcat()
    road = log.road
    length = float(road["road_length"]) + 60.0
    l_min, l_max = float(road["l_min"]), float(road["l_max"])
    w = float(road["lane_width"])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    world = vis["replay"]["world"]
    # road surface and verges (thin boxes just under z = 0)
    T = transforms.translation_matrix([length / 2 - 30.0, -(l_min + l_max) / 2, -0.06])
    world["road"].set_object(geometry.Box([length, l_max - l_min, 0.1]),
                             geometry.MeshLambertMaterial(color=COLORS["road"]))
    world["road"].set_transform(T)
    for name, yc in (("verge_left", l_min - 5.0), ("verge_right", l_max + 5.0)):
        world[name].set_object(geometry.Box([length, 10.0, 0.1]), geometry.MeshLambertMaterial(color=COLORS["grass"]))
        world[name].set_transform(transforms.translation_matrix([length / 2 - 30.0, -yc, -0.07]))
    # lane lines: edges continuous, inner lines dashed (3 m dash, 6 m gap)
    pts = []
    for yl in (l_min, l_max):
        pts += [[-30.0, -yl, 0.01], [length - 30.0, -yl, 0.01]]
    for i in range(1, int(road["lanes_count"])):
        yl = l_min + i * w
        for x0 in np.arange(0.0, length - 30.0, 9.0):
            pts += [[x0, -yl, 0.01], [x0 + 3.0, -yl, 0.01]]
    world["lines"].set_object(geometry.LineSegments(geometry.PointsGeometry(np.asarray(pts, dtype=np.float32).T),
                                                    geometry.LineBasicMaterial(color=COLORS["line"])))
    # destination line
    x_end = float(road["road_length"])
    world["finish"].set_object(geometry.Box([0.4, l_max - l_min, 0.02]), geometry.MeshLambertMaterial(color=0xffffff))
    world["finish"].set_transform(transforms.translation_matrix([x_end, -(l_min + l_max) / 2, 0.01]))
    # ego and participants
    e = log.frames[0]["ego"]
    ego_len = float(log.meta.get("ego_length", 5.0))
    ego_w = float(log.meta.get("ego_width", 2.0))
    world["ego"].set_object(geometry.Box([ego_len, ego_w, CAR_HEIGHT_M]),
                            geometry.MeshLambertMaterial(color=COLORS["ego"]))
    world["ego"].set_transform(_pose(transforms, e["x"], e["y"], CAR_HEIGHT_M / 2, e["heading"]))
    nodes: dict[int, str] = {}
    cut_ids = {ev["id"] for ev in log.events if ev["kind"].startswith("cut_in")}
    for pid in log.participant_ids():
        tr = log.participant(pid)
        kind = tr["kind"]
        name = f"{kind}_{pid}"
        if kind == "pedestrian":
            # meshcat's cylinder axis is its local y: rotate it upright in the intrinsic transform
            obj = geometry.Cylinder(PED_HEIGHT_M, radius=0.5 * tr["width"])
            world[name].set_object(obj, geometry.MeshLambertMaterial(color=COLORS["pedestrian"]))
        elif kind == "obstacle":
            world[name].set_object(geometry.Box([tr["length"], tr["width"], OBSTACLE_HEIGHT_M]),
                                   geometry.MeshLambertMaterial(color=COLORS["obstacle"]))
        else:
            color = COLORS["cut_in"] if pid in cut_ids else COLORS["vehicle"]
            world[name].set_object(geometry.Box([tr["length"], tr["width"], CAR_HEIGHT_M]),
                                   geometry.MeshLambertMaterial(color=color))
        nodes[pid] = name
    if log.plans:
        for j in range(PLAN_SEGMENTS):
            world["plan"][f"seg{j:02d}"].set_object(geometry.Box([1.0, 0.25, 0.06]),
                                                    geometry.MeshBasicMaterial(color=COLORS["plan"]))
    return nodes


def _part_pose(transforms, kind: str, x: float, y: float, heading: float) -> np.ndarray:
    if kind == "pedestrian":
        T = transforms.rotation_matrix(math.pi / 2, [1, 0, 0])  # cylinder axis (local y) → z
        T[:3, 3] = [x, -y, PED_HEIGHT_M / 2]
        return T
    h = OBSTACLE_HEIGHT_M if kind == "obstacle" else CAR_HEIGHT_M
    return _pose(transforms, x, y, h / 2, heading)


def build_animation(vis: Any, log: EpisodeLog, nodes: dict[int, str], stride: int = 2, follow: bool = True):
    """Keyframe every ``stride``-th frame (and the last); returns the ``meshcat.animation.Animation``."""
    from meshcat.animation import Animation  # optional: meshcat is only needed for the 3D replay

    _, _, transforms = _meshcat()
    if stride < 1:
        raise ValueError(f"build_animation: stride = {stride!r}: expected an integer >= 1")
    fps = 1.0 / log.dt_s
    anim = Animation(default_framerate=fps)
    K = len(log.frames)
    ks = list(range(0, K, stride))
    if ks[-1] != K - 1:
        ks.append(K - 1)
    world = vis["replay"]["world"]
    parked = transforms.translation_matrix([0.0, 0.0, PARK_Z])
    for k in ks:
        f = log.frames[k]
        e = f["ego"]
        present = {int(p[0]): p for p in f["parts"]}
        with anim.at_frame(vis, k) as fr:
            w = fr["replay"]["world"]
            if follow:
                w.set_transform(transforms.translation_matrix([-e["x"], 0.0, 0.0]))
            w["ego"].set_transform(_pose(transforms, e["x"], e["y"], CAR_HEIGHT_M / 2, e["heading"]))
            for pid, name in nodes.items():
                p = present.get(pid)
                if p is None:
                    w[name].set_transform(parked)
                else:
                    w[name].set_transform(_part_pose(transforms, p[1], p[2], p[3], p[6]))
            if log.plans:
                plan = log.plan_at(k)
                st = None if plan is None else np.asarray(plan["states"], dtype=float)
                for j in range(PLAN_SEGMENTS):
                    seg = w["plan"][f"seg{j:02d}"]
                    if st is None or j + 1 >= len(st):
                        seg.set_transform(parked)
                        continue
                    (x0, y0), (x1, y1) = st[j, :2], st[j + 1, :2]
                    L = max(math.hypot(x1 - x0, y1 - y0), 1e-3)
                    T = _pose(transforms, 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.08, math.atan2(y1 - y0, x1 - x0))
                    seg.set_transform(T)
                    seg.set_property("scale", "vector3", [L, 1.0, 1.0])
    del world
    return anim


def _camera(vis: Any) -> None:
    # meshcat's default camera sits in a y-up "rotated" frame: [x, up, -y]; look at the ego from behind-left-above
    vis["/Cameras/default/rotated/<object>"].set_property("position", [-22.0, 16.0, 14.0])


def replay(log: EpisodeLog, live: bool = False, stride: int = 2, play: bool = True, vis: Any = None):
    """Build the animated 3D replay of ``log``.

    Args:
        log: a recorded :class:`~selfevo_lite.study.episode_log.EpisodeLog`.
        live: start meshcat's local server (Jupyter: show with ``vis.jupyter_cell()``); False = offline.
        stride: keyframe every ``stride`` frames (0.1 s each).
        play: start playing when the page opens.
        vis: an existing ``meshcat.Visualizer`` to draw into (overrides ``live``).

    Returns:
        the ``meshcat.Visualizer``; for an offline one, ``vis.static_html()`` is the self-contained page.
    """
    if vis is None:
        if live:
            import meshcat  # optional: meshcat is only needed for the 3D replay

            vis = meshcat.Visualizer()
        else:
            vis = offline_visualizer()
    nodes = build_scene(vis, log)
    _camera(vis)
    anim = build_animation(vis, log, nodes, stride=stride)
    vis.set_animation(anim, play=play, repetitions=1)
    return vis


def static_replay_html(log: EpisodeLog, stride: int = 2) -> str:
    """The self-contained HTML page of the replay of ``log`` (offline, no server)."""
    return replay(log, live=False, stride=stride).static_html()


def external_urls(page: str) -> list[str]:
    """URLs in ``page`` that a browser could fetch: http(s)/ws(s)/protocol-relative in src/href/url()/
    import/fetch, or any http(s)/ws(s) literal other than the XML namespace identifiers three.js uses
    (``http://www.w3.org/...``, which name a namespace and are never fetched) and the bundle's
    ``ws://${location.host}`` template (same origin, used only by ``viewer.connect()``, which a static
    page never calls)."""
    out = []
    for m in re.finditer(r"""(?:https?|wss?)://[^\s"'<>)\\]+""", page):
        u = m.group(0)
        if u.startswith(("http://www.w3.org/", "https://www.w3.org/")) or u.split("//", 1)[1].startswith("${location."):
            continue
        out.append(u)
    for m in re.finditer(r"""(?:src|href)\s*=\s*["']\s*(//[^"']+)""", page, flags=re.I):
        out.append(m.group(1))
    return out


def write_replay(log: EpisodeLog, path: str | os.PathLike, stride: int = 2) -> Path:
    """Write the static replay page of ``log`` to ``path`` (an .html file you can open offline)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(static_replay_html(log, stride=stride), encoding="utf-8")
    return path


def cli_replay3d(argv: list[str]) -> int:
    """Write the self-contained 3D replay page (static HTML, opens offline) of a recorded episode."""
    p = ArgumentParser(prog="python -m selfevo_lite replay3d", description=cli_replay3d.__doc__)
    p.add_argument("episode", help="an episode log (data/episodes/*.json.gz, from 'record-episodes')")
    p.add_argument("--out", required=True, type=output_file, help="output .html path")
    p.add_argument("--stride", type=positive_int, default=2, help="keyframe every N frames of 0.1 s")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(a.out, a.force, "--out", f"e.g. --out runs_local/{a.out.name}")
    path = write_replay(EpisodeLog.load(a.episode), a.out, stride=a.stride)
    print(f"{path} ({path.stat().st_size / 1e6:.1f} MB): open it in a browser, no network needed")
    return 0
