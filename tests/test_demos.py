"""Chapter 2 — demonstration logs: label slicing, file format and errors (demos), the expert (expert), the recorder (demo_recorder)."""

import numpy as np
import pytest

from selfevo_lite import manifest, paths
from selfevo_lite.bc import demo_recorder, demos, expert


# ----------------------------------------------------------------------------------------- labels
def test_label_slicing_hand_made_trajectory():
    # episode 0: 6 records, episode 1: 3 records; T_c = 0.2 s = 2 records
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.0, 0.1, 0.2])
    v = np.array([5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 1.0, 2.0, 3.0])
    y = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 8.0, 7.0, 6.0])
    ep = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1])
    idx, lab = demos.make_labels(t, v, y, ep, horizon_s=0.2)
    assert idx.tolist() == [0, 1, 2, 3, 6]  # the last two of each episode have no window
    np.testing.assert_allclose(lab, [[7, 0.2], [8, 0.3], [9, 0.4], [10, 0.5], [3, 6.0]], atol=1e-6)


def test_label_slicing_default_horizon_is_rho_horizon():
    assert demos.DEFAULT_HORIZON_S == pytest.approx(20 * 0.1)
    n = 50
    t = np.arange(n) * 0.1
    idx, lab = demos.make_labels(t, np.arange(n, dtype=float), np.zeros(n), np.zeros(n, int))
    assert idx.size == n - 20
    np.testing.assert_allclose(lab[:, 0], idx + 20)


def test_label_slicing_rejects_bad_input():
    with pytest.raises(ValueError, match="horizon_s"):
        demos.make_labels(np.arange(3.0), np.ones(3), np.ones(3), np.zeros(3), horizon_s=-1)
    with pytest.raises(ValueError, match="equal length"):
        demos.make_labels(np.arange(3.0), np.ones(2), np.ones(3), np.zeros(3))
    with pytest.raises(ValueError, match="increase"):
        demos.make_labels(np.array([0.0, 0.2, 0.1]), np.ones(3), np.ones(3), np.zeros(3))


# ------------------------------------------------------------------------------------------ format
def _tiny_log(n_ep=3, n=30, seed=0):
    rng = np.random.default_rng(seed)
    N = n_ep * n
    return demos.DemoLog(obs=rng.random((N, 259), dtype=np.float32), x=np.tile(np.arange(n) * 1.0, n_ep),
                         y=rng.normal(4, 1, N), speed=rng.uniform(0, 15, N), heading=np.zeros(N),
                         t=np.tile(np.arange(n) * 0.1, n_ep), episode=np.repeat(np.arange(n_ep), n),
                         action=rng.uniform(-1, 1, (N, 2)), ped_gap_m=np.full(N, demos.NO_PEDESTRIAN_M),
                         meta={"producer": "test"})


def test_roundtrip(tmp_path):
    log = _tiny_log()
    p = demos.save_demos(log, tmp_path / "d.npz")
    back = demos.load_demos(p)
    for k in ("obs", "x", "y", "speed", "heading", "t", "episode", "action", "ped_gap_m"):
        np.testing.assert_array_equal(getattr(back, k), getattr(log, k))
    assert back.meta["producer"] == "test" and back.meta["format_version"] == demos.FORMAT_VERSION
    assert back.n_episodes == 3 and len(back.select_episodes([1])) == 30


def test_missing_truncated_corrupted_files_raise_naming_the_file(tmp_path):
    with pytest.raises(demos.DemoFileError, match="nope.npz.*not found"):
        demos.load_demos(tmp_path / "nope.npz")
    p = demos.save_demos(_tiny_log(), tmp_path / "d.npz")
    raw = p.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(demos.DemoFileError, match="trunc.npz.*corrupted or truncated"):
        demos.load_demos(trunc)
    bad = tmp_path / "bad.npz"
    b = bytearray(raw)
    b[len(b) // 2: len(b) // 2 + 64] = b"\x00" * 64
    bad.write_bytes(bytes(b))
    with pytest.raises(demos.DemoFileError, match="bad.npz"):
        demos.load_demos(bad)
    other = tmp_path / "other.npz"
    np.savez(other, obs=np.zeros((2, 259)))
    with pytest.raises(demos.DemoFileError, match="other.npz.*missing array"):
        demos.load_demos(other)


def test_malformed_log_rejected():
    log = _tiny_log()
    with pytest.raises(ValueError, match=r"DemoLog.obs: expected shape \(90, 259\)"):
        demos.DemoLog(**{**{k: getattr(log, k) for k in demos._ARRAYS}, "obs": np.zeros((90, 258))})
    with pytest.raises(ValueError, match=r"DemoLog.speed: expected shape \(90,\)"):
        demos.DemoLog(**{**{k: getattr(log, k) for k in demos._ARRAYS}, "speed": np.zeros(89)})
    with pytest.raises(ValueError, match="contiguous"):
        demos.DemoLog(**{**{k: getattr(log, k) for k in demos._ARRAYS}, "episode": log.episode[::-1].copy()})


def test_lane_change_count_has_hysteresis():
    y = np.concatenate([np.zeros(10), np.linspace(0, 4, 20), np.full(10, 4.0), 2.0 + 0.1 * np.sin(np.arange(30))])
    lanes = demos.lane_index(y)
    assert np.count_nonzero(np.diff(lanes)) == 1  # 0 → 1, wobbling on the line at y = 2 is not counted


# ------------------------------------------------------------------------------------ shipped demos
def test_shipped_demos_load_match_manifest_and_card():
    log = demos.load_demos()  # checks the sha256 against data/MANIFEST
    assert manifest.read()["demos/expert_demos.npz"]["sha256"] == manifest.sha256_of(demos.DEFAULT_DEMOS)
    m = log.meta
    assert 20 <= log.n_episodes <= 100
    assert demos.DEFAULT_DEMOS.stat().st_size < 20e6
    assert all(e["outcome"] == "arrived" for e in m["episodes"])  # zero collisions kept
    assert m["collisions_kept"] == 0 and len(m["episodes"]) == log.n_episodes
    assert m["command"].startswith("python -m selfevo_lite make-demos")
    card = (paths.DEMOS / "README.md").read_text()
    s = demos.summarise(log)
    assert f"| records (0.1 s each) | {s['records']} |" in card
    assert f"| lane changes (total) | {s['lane_changes']['total']} |" in card
    assert "**collisions in the kept episodes** | **0**" in card
    assert s["lane_changes"]["total"] > 0 and s["pedestrians"]["records_with_pedestrian_on_road_ahead_30m"] > 0
    # the per-episode behaviour really varies
    v0 = [e["params"]["target_speed_mps"] for e in m["episodes"]]
    assert np.std(v0) > 0.5


# ------------------------------------------------------------------------------------------ expert
def test_expert_short_episode_is_collision_free_and_seeded():
    import gymnasium as gym

    import selfevo_lite.sim.env  # noqa: F401

    env = gym.make("selfevo_lite/MixedTraffic-v0")
    p = expert.CarefulExpert.sample(np.random.default_rng([0, 0]))
    runs = []
    for _ in range(2):
        log, info = expert.run_expert_episode(env, expert.CarefulExpert(p, seed=3), seed=0, max_steps=120)
        runs.append(log)
        assert info["outcome"] not in ("collision", "off_road"), info
    np.testing.assert_array_equal(runs[0].obs, runs[1].obs)
    assert len(runs[0]) == 120 and runs[0].obs.shape == (120, 259)
    assert runs[0].speed.mean() > 3.0


def test_expert_guard_brakes_for_an_obstacle_ahead():
    from selfevo_lite.scene import EgoView, Participant, Scene

    ex = expert.CarefulExpert(expert.ExpertParams(steer_noise=0.0))
    ego = EgoView(x=0.0, y=0.0, heading=0.0, speed=12.0)
    far = Scene(0.0, ego, ())
    near = Scene(0.1, ego, (Participant("pedestrian", 1, 14.0, 0.0, 0.6, 0.6, 1.57, 0.0),))
    assert ex.act(far)[0] > -0.1
    assert ex.act(near)[0] <= -0.5


# ----------------------------------------------------------------------------------------- recorder
def _ev(pygame, kind, **kw):
    return pygame.event.Event(kind, **kw)


def test_recorder_keyboard_injected_events_write_a_loadable_log(tmp_path, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    def hook(step):
        key = dict(mod=0, unicode="", scancode=0)
        if step == 0:
            pygame.event.post(_ev(pygame, pygame.KEYDOWN, key=pygame.K_UP, **key))
        if step == 8:
            pygame.event.post(_ev(pygame, pygame.KEYUP, key=pygame.K_UP, **key))
            pygame.event.post(_ev(pygame, pygame.KEYDOWN, key=pygame.K_DOWN, **key))
        if step == 12:
            pygame.event.post(_ev(pygame, pygame.KEYDOWN, key=pygame.K_r, **key))  # next episode
        if step == 20:
            pygame.event.post(_ev(pygame, pygame.KEYDOWN, key=pygame.K_ESCAPE, **key))

    log = demo_recorder.record_human(env_config={"ego_lane": 1}, seed=5, n_episodes=3, realtime=False, event_hook=hook,
                             window=(300, 120))
    out = demos.save_demos(log, tmp_path / "human.npz")
    back = demos.load_demos(out)
    # frames 0-11 drive episode 1, frame 12 restarts, frames 13-19 drive episode 2, frame 20 quits
    assert back.n_episodes == 2 and len(back) == 12 + 7
    assert [e["outcome"] for e in back.meta["episodes"]] == ["restarted", "quit"]
    assert back.t[12] == 0.0 and back.episode[12] == 1
    np.testing.assert_array_equal(back.action[:8, 0], 1.0)
    np.testing.assert_array_equal(back.action[8:12, 0], -1.0)
    assert back.speed[7] > back.speed[0]  # throttle sped the car up
    assert back.meta["input_mapping"]["device"] == "keyboard"
    idx, lab = demos.make_labels(back.t, back.speed, back.y, back.episode, 0.5)
    assert idx.size == 19 - 2 * 5


def test_recorder_joystick_axis_mapping(tmp_path, monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    import pygame

    mapping = demo_recorder.InputMapping(device="joystick", steer_axis=0, throttle_axis=2, brake_axis=3)

    def hook(step):
        if step == 0:  # G29: wheel slightly right, throttle half down (+1 up … −1 down)
            pygame.event.post(_ev(pygame, pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=0, value=0.02 + 0.05))
            pygame.event.post(_ev(pygame, pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=2, value=0.0))

    log = demo_recorder.record_human(env_config={"ego_lane": 1}, mapping=mapping, seed=2, n_episodes=1, realtime=False,
                             event_hook=hook, max_steps=6, window=(300, 120))
    np.testing.assert_allclose(log.action[:, 0], 0.5, atol=1e-6)
    np.testing.assert_allclose(log.action[:, 1], 0.07, atol=1e-6)

    st = demo_recorder.InputState(demo_recorder.InputMapping(device="joystick", throttle_axis=1, brake_axis=1, invert_steer=True))
    st.handle(_ev(pygame, pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=1, value=0.6))   # stick down = brake
    st.handle(_ev(pygame, pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=0, value=0.5))
    np.testing.assert_allclose(st.action(), [-0.6, -0.5], atol=1e-6)
    with pytest.raises(ValueError, match="InputMapping.device"):
        demo_recorder.InputMapping(device="wheel")


def test_cli_help():
    from selfevo_lite.cli import main

    for cmd in ("make-demos", "record-demos"):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code == 0


@pytest.mark.parametrize("content", [None, b"not an npz"], ids=["missing", "damaged"])
def test_a_bad_demonstration_log_is_a_one_line_error_on_the_command_line(tmp_path, capsys, content):
    """train-bc on a missing or damaged log exits 2 with one line naming the file, no traceback."""
    from selfevo_lite.cli import main

    log = tmp_path / "demos.npz"
    if content is not None:
        log.write_bytes(content)
    assert main(["train-bc", "--demos", str(log), "--out", str(tmp_path / "m.pt"), "--no-record"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "demos.npz" in err[0], err
