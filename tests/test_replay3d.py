"""The meshcat replay: the static page is self-contained, carries every object and an animation whose
keyframes are the logged poses (mapped to meshcat's frame), and needs no server."""

import base64
import math
import re

import numpy as np
import pytest
import umsgpack

from selfevo_lite.figures import replay3d
from _fakes_ch03 import FakePlan, PlannerFakeBase
from selfevo_lite.study.episode_log import record_episode


class LaneKeeper(PlannerFakeBase):
    def predict(self, obs):
        return np.array([9.0, 0.0])

    def solve(self, scene, v_f, d_f):
        e = scene.ego
        delta = float(np.clip(0.08 * (d_f - e.y) - 0.8 * e.heading, -0.2, 0.2))

        return FakePlan(np.tile([float(v_f), delta], (20, 1)), status="test")


@pytest.fixture(scope="module")
def log():
    lk = LaneKeeper()
    return record_episode("bc_rho", "real_vehicle_test", 0, basic_model=lk, planner=lk, max_decisions=60)


@pytest.fixture(scope="module")
def page_and_window(log):
    vis = replay3d.replay(log, stride=2)
    return vis.static_html(), vis.window


def _decoded(page):
    script = page.split("var cmds = [", 1)[1].split("];", 1)[0]
    blobs = re.findall(r'"([A-Za-z0-9+/=]+)"', script)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_static_html_is_self_contained(page_and_window):
    page, _ = page_and_window
    assert replay3d.external_urls(page) == []
    assert "<script src" not in page.lower() and "<link" not in page.lower()
    assert "fetch(" not in page.split("</script>", 1)[1], "commands must be inline, not fetched"
    bundle = replay3d.meshcat_bundle_path().read_text(encoding="utf-8")
    assert bundle[:2000] in page and len(page) > len(bundle), "meshcat's three.js bundle must be inline"
    # the checker itself catches what it should
    bad = page.replace("<body", '<body><img src="https://cdn.example.org/x.png"><script src="//cdn.example.org/a.js"></script', 1)
    found = replay3d.external_urls(bad)
    assert "https://cdn.example.org/x.png" in found and "//cdn.example.org/a.js" in found
    assert replay3d.external_urls("new WebSocket('wss://example.com/socket')") == ["wss://example.com/socket"]


def test_page_contains_every_object_and_the_animation(log, page_and_window):
    page, win = page_and_window
    cmds = _decoded(page)
    assert len(cmds) == len(win.commands()) > 0
    objs = {c["path"]: c for c in cmds if c["type"] == "set_object"}
    world = "/meshcat/replay/world"
    assert f"{world}/ego" in objs and f"{world}/road" in objs and f"{world}/lines" in objs
    pids = log.participant_ids()
    kinds = {pid: log.participant(pid)["kind"] for pid in pids}
    for pid, kind in kinds.items():
        geom = objs[f"{world}/{kind}_{pid}"]["object"]["geometries"][0]["type"]
        assert geom == ("CylinderGeometry" if kind == "pedestrian" else "BoxGeometry"), (kind, geom)
    assert sum(p.startswith(f"{world}/plan/seg") for p in objs) == replay3d.PLAN_SEGMENTS
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    n_keys = len(range(0, len(log.frames), 2)) + (0 if (len(log.frames) - 1) % 2 == 0 else 1)
    ego_clip = clips[f"{world}/ego"]
    pos = next(t for t in ego_clip["tracks"] if t["name"] == ".position")
    assert len(pos["keys"]) == n_keys
    # keyframe k carries the logged pose mapped to meshcat's frame: (x, -y), rotation -heading about z
    for key in pos["keys"][::7]:
        f = log.frames[int(round(key["time"]))]["ego"]
        assert np.allclose(key["value"][:2], [f["x"], -f["y"]], atol=1e-3 * max(1.0, abs(f["x"])))
    quat = next(t for t in ego_clip["tracks"] if t["name"] == ".quaternion")
    for key in quat["keys"][::9]:
        f = log.frames[int(round(key["time"]))]["ego"]
        qx, qy, qz, qw = key["value"]
        err = 2 * math.atan2(qz, qw) + f["heading"]
        assert abs(math.remainder(err, 2 * math.pi)) < 1e-4
    # the world follows the ego; the cut-in vehicle is parked below the road before it appears
    wpos = next(t for t in clips[world]["tracks"] if t["name"] == ".position")
    assert np.allclose([k["value"][0] for k in wpos["keys"]][:3],
                       [-log.frames[int(round(k["time"]))]["ego"]["x"] for k in wpos["keys"][:3]], rtol=1e-5)
    seg = next(t for t in clips[f"{world}/plan/seg00"]["tracks"] if t["name"] == ".scale")
    assert all(k["value"][0] > 0.1 for k in seg["keys"]), "plan segments have their lengths"


def test_parked_before_appearing():
    log = record_episode("rule", "real_vehicle_test", 1)
    cut = [e for e in log.events if e["kind"] == "cut_in_appears"]
    if not cut:
        pytest.fail(f"the cut-in vehicle never appeared (outcome {log.outcome})")
    page = replay3d.replay(log, stride=5).static_html()
    cmds = _decoded(page)
    anim = next(c for c in cmds if c["type"] == "set_animation")
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    pos = next(t for t in clips[f"/meshcat/replay/world/vehicle_{cut[0]['id']}"]["tracks"] if t["name"] == ".position")
    t_app = cut[0]["t"]
    z = [(k["time"] * 0.1, k["value"][2]) for k in pos["keys"]]
    assert all(v == replay3d.PARK_Z for t, v in z if t < t_app - 0.2)
    assert all(v > 0 for t, v in z if t > t_app + 0.2)


def test_offline_window_is_not_a_server():
    win = replay3d.OfflineWindow()
    assert win.web_url is None
    with pytest.raises(RuntimeError):
        win.open()
    html = replay3d.iframe_html(replay3d.static_page([]))
    assert 'class="selfevo-replay3d"' in html and "srcdoc=" in html and "<script" not in html.split("srcdoc=")[0]
