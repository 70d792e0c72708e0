"""calibrate-env: both drivers in each env variant; the variant options of evaluate and rule-eval."""

import json

import pytest

from selfevo_lite import cli
from selfevo_lite.config import UserError
from selfevo_lite.sim.env_config import EnvConfig, env_variant
from selfevo_lite.study.calibration import DRIVERS, calibrate, driver_config


def test_calibrate_measures_both_drivers_per_variant():
    res = calibrate(["calibrated"], episodes=1, seed=1023)
    entry = res["variants"]["calibrated"]
    assert entry["env"]["decision_steps"] == 5 and entry["env"]["pedestrian_close_share"] > 0
    assert entry["close_step_out_min_m"] == EnvConfig(**env_variant("calibrated")).close_step_out_min_m
    for d in DRIVERS:
        r = entry[d]
        assert r["episodes_total"] == 1 and r["collisions"] == len(r["crashes"])
    v_c = EnvConfig(**env_variant("calibrated")).pedestrian_cautious_speed_mps
    assert entry["rule_cautious"]["target_speed_mps"] == v_c == driver_config("rule_cautious", "calibrated").target_speed_mps
    assert entry["rule"]["target_speed_mps"] > v_c  # the baseline drives faster than the fairness bound
    assert entry["rule"]["close_step_outs"] >= 1  # seed 1023 has a close step-out
    with pytest.raises(UserError, match="'hard'"):
        calibrate(["hard"], episodes=1)


@pytest.mark.parametrize("argv", [["evaluate", "--method", "rule", "--env", "hard", "--out", "x.json"],
                                  ["calibrate-env", "--variants", "hard"],
                                  ["rule-eval", "--env", "hard"],
                                  ["evaluate", "--method", "rule", "--env", "calibrated", "--scenario",
                                   "mixed_traffic", "--out", "x.json"]])
def test_bad_variant_is_one_line_error(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_evaluate_in_a_variant_records_it(tmp_path):
    out = tmp_path / "ev.json"
    assert cli.main(["evaluate", "--method", "rule", "--env", "calibrated", "--episodes", "1", "--seed", "1023",
                     "--out", str(out), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    assert res["env_variant"] == "calibrated" and res["episodes_total"] == 1
