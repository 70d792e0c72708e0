"""Chapter 7's recorded episodes (:mod:`selfevo_lite.study.episode_log`): plans recorded on every decision,
the basic model a log says drove, sensor traces that match the states, logs that round-trip byte for byte,
the event helpers and the diagnosis."""

import json

import numpy as np
import pytest

from selfevo_lite import manifest, paths
from selfevo_lite.config import UserError
from selfevo_lite.kinematics import WHEELBASE_M
from selfevo_lite.method_setup import MethodSetup
from selfevo_lite.study.episode_log import (
    EpisodeLog,
    crossing_intervals,
    diagnose,
    lateral_acceleration,
    lead_changes,
    record_episode,
    sensor_traces,
    yaw_rate,
)
from selfevo_lite.train_config import book_basic_model

from _fakes_ch03 import FakePlan, PlannerFakeBase


class LaneKeeper(PlannerFakeBase):
    """Test-only 'basic model' + 'planner' pair for the wrapped methods (no learning, no NLP)."""

    def __init__(self, v=8.0, y=0.0, n_p=20):
        self.v, self.y, self.n_p = v, y, n_p

    def predict(self, obs):
        return np.array([self.v, self.y])

    def solve(self, scene, v_f, d_f):
        e = scene.ego
        delta = float(np.clip(0.08 * (d_f - e.y) - 0.8 * e.heading, -0.2, 0.2))

        return FakePlan(np.tile([float(v_f), delta], (self.n_p, 1)), status="test")


def test_wrapped_method_records_plans_on_every_decision():
    lk = LaneKeeper(v=8.0, y=0.0)
    log = record_episode("bc_rho", "real_vehicle_test", 0, basic_model=lk, planner=lk, max_decisions=30)
    assert len(log.plans) == len(log.decisions) == 30
    k = log.meta["decision_steps"]
    assert [p["k"] for p in log.plans] == [i * k for i in range(30)]
    p = log.plans[4]
    assert p["states"].shape == (21, 3)
    f = log.frames[p["k"]]["ego"]
    assert np.allclose(p["states"][0], [f["x"], f["y"], f["heading"]], atol=1e-9)
    # the recorded plan is the bicycle rollout of the controls: its first k steps are where the ego went
    f2 = log.frames[p["k"] + k]["ego"]
    assert np.allclose(p["states"][k, :2], [f2["x"], f2["y"]], atol=1e-6)


def test_recorded_proposed_episode_drives_with_the_policys_own_basic_model():
    """A proposed policy trained with another basic model than the default is recorded driving with that
    model (found by the sha256 its JSON records), and the log says which one drove."""

    pol = paths.DATA / "runs_fast" / "proposed" / "0" / "policy.pt"
    want = json.loads(pol.with_suffix(".json").read_text())["basic_model_sha256"]
    assert want != manifest.sha256_of(paths.MODELS / "basic_model.pt")  # the case this test is about
    log = record_episode("proposed", "real_vehicle_test", 0, policy=pol, max_decisions=2)
    assert log.meta["basic_model_sha256"] == want
    bc = record_episode("bc_rho", "real_vehicle_test", 0, max_decisions=2)  # the book's BC+RHO: its model
    assert bc.meta["basic_model_sha256"] == manifest.sha256_of(book_basic_model())
    assert record_episode("rule", "real_vehicle_test", 0, max_decisions=2).meta["basic_model_sha256"] is None


@pytest.fixture(scope="module")
def rule_log():
    return record_episode("rule", "real_vehicle_test", 0)


@pytest.fixture(scope="module")
def controls_log():
    lk = LaneKeeper(v=9.0, y=0.0)
    return record_episode("bc_rho", "real_vehicle_test", 2, basic_model=lk, planner=lk, max_decisions=40)


def test_sensor_traces_are_consistent_with_the_states(controls_log, rule_log):
    for log in (controls_log, rule_log):
        e = log.ego()
        s = sensor_traces(log)
        K = len(e["t"])
        assert all(len(s[k]) == K - 1 for k in s)
        dphi = np.diff(e["heading"]) / 0.1
        assert np.allclose(np.radians(s["yaw_rate_dps"]), dphi)
        assert np.allclose(s["accel_lon_mps2"], np.diff(e["speed"]) / 0.1)
        assert np.allclose(s["accel_lat_mps2"], e["speed"][1:] * dphi)
        assert np.allclose(s["accel_lon_mps2"], e["accel"][1:], atol=1e-6)  # the env's own Δv/T
        assert np.allclose(np.radians(s["heading_deg"]), e["heading"][1:])
        assert np.abs(s["yaw_rate_dps"]).max() > 0.5, "the episode should turn somewhere"
    # control mode (the RHO's path): yaw rate = v tan(δ_f)/L exactly
    e, s = controls_log.ego(), sensor_traces(controls_log)
    assert np.allclose(np.radians(s["yaw_rate_dps"]), e["speed"][1:] * np.tan(e["steering"][1:]) / WHEELBASE_M)
    assert np.allclose(yaw_rate(e["heading"]), np.diff(e["heading"]) / 0.1)
    assert np.allclose(lateral_acceleration(e["speed"], e["heading"]), s["accel_lat_mps2"])


def test_log_round_trip_and_deterministic_bytes(tmp_path, controls_log):
    p1 = controls_log.save(tmp_path / "a.json.gz")
    p2 = controls_log.save(tmp_path / "b.json.gz")
    assert p1.read_bytes() == p2.read_bytes()
    back = EpisodeLog.load(p1)
    assert len(back.frames) == len(controls_log.frames)
    assert np.allclose(back.ego()["x"], controls_log.ego()["x"], atol=1e-4)
    assert np.allclose(back.plans[3]["states"], controls_log.plans[3]["states"], atol=1e-4)
    assert back.events == json.loads(json.dumps(controls_log.events)) or len(back.events) == len(controls_log.events)
    (tmp_path / "bad.json.gz").write_bytes(b"not gzip")
    with pytest.raises(UserError, match="bad.json.gz"):  # a UserError: one line on the command line
        EpisodeLog.load(tmp_path / "bad.json.gz")
    with pytest.raises(UserError, match="not found"):
        EpisodeLog.load(tmp_path / "missing.json.gz")


def test_event_helpers(rule_log):
    cr = crossing_intervals(rule_log)
    assert len(cr) == 1 and cr[0]["t_end"] > cr[0]["t_start"]
    ch = lead_changes(rule_log)
    cid = rule_log.events_of("cut_in_appears")[0]["id"]
    assert any(c["to"] == cid for c in ch), "the cut-in vehicle should become the lead vehicle"


def test_diagnose_reads_the_outcome(rule_log):

    assert diagnose(rule_log)[0].startswith("Rule based: arrived")
    lk = LaneKeeper(v=6.0, y=4.0)  # keeps the middle lane: the planner stand-in drives into the parked car
    log = record_episode("bc_rho", "real_vehicle_test", 0, basic_model=lk, planner=lk)
    assert log.outcome["crashed"] and "collision with the obstacle" in diagnose(log)[0]


def test_a_setup_records_the_same_episode_as_the_method_and_its_policy():
    """``record_episode(MethodSetup.of_policy_file(...))`` drives as ``record_episode(method, policy=...)``;
    ``with_rho`` changes the RHO the episode records and nothing else."""
    pol = paths.RUNS / "proposed" / "0" / "policy.pt"
    setup = MethodSetup.of_policy_file("proposed", pol)
    by_name = record_episode("proposed", "real_vehicle_test", 1, policy=pol, max_decisions=4)
    by_setup = record_episode(setup, "real_vehicle_test", 1, max_decisions=4)
    assert by_setup.decisions == by_name.decisions and by_setup.outcome == by_name.outcome
    assert {k: v for k, v in by_setup.meta.items() if k != "provenance"} == \
        {k: v for k, v in by_name.meta.items() if k != "provenance"}
    with pytest.raises(ValueError, match="names its policy"):
        record_episode(setup, "real_vehicle_test", 1, policy=pol)
