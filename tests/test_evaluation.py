"""Chapter 6 evaluation: the JSON schema, every figure end to end, the RHO each policy runs with, the
shipped evaluations reproduced episode by episode, the episode metrics (on hand-built traces and on real
episodes) and the claims' verdicts."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel, FakePlanner  # noqa: E402
from _fakes_ch06 import ENV, fake_factory, tiny_cfg  # noqa: E402

from selfevo_lite import agents, manifest, paths  # noqa: E402
from selfevo_lite.config import UserError  # noqa: E402
from selfevo_lite.figures import plots, results_table
from selfevo_lite.kinematics import DT_S  # noqa: E402
from selfevo_lite.method_setup import SetupChanges  # noqa: E402
from selfevo_lite.rho import RHOConfig, rho_from_record  # noqa: E402
from selfevo_lite.scene import EgoView, Participant, Scene  # noqa: E402
from selfevo_lite.study import metrics
from selfevo_lite.study.evaluation import (evaluate, evaluate_scenario, evaluation_of_seeds, merge_evaluations,  # noqa: E402
                                     shipped_policy_env, timed_out, truncate_evaluation)
from selfevo_lite.study.evaluation_cli import cli_evaluate  # noqa: E402
from selfevo_lite.study.stats import METRIC_FIELDS, summarise_metrics  # noqa: E402
from selfevo_lite.train.training import Trainer  # noqa: E402
from selfevo_lite.train_config import book_basic_model, book_env_config, load_train_config  # noqa: E402


def test_evaluate_json_schema(tmp_path):
    cfg = tiny_cfg("proposed", total_steps=10, eval_every=1000)
    Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False).run()
    env = fake_factory(cfg)
    res = evaluate("proposed", 2, seed=1000, policies=[(0, tmp_path / "run" / "policy.pt")], env=env,
                     progress=False, traces=1)
    for key in ("method", "episodes", "seed", "cumulative_reward", "avg_speed", "collision_rate", "success_rate",
                "rho_fallback_rate", "lambda_mean", "eta_mean"):
        assert key in res, key
    assert res["method"] == "proposed" and res["episodes"] == 2 and res["seed"] == 1000
    assert set(res["cumulative_reward"]) >= {"mean", "std", "ci95"} and len(res["cumulative_reward"]["ci95"]) == 2
    assert set(res["avg_speed"]) == {"mean", "std"}
    assert 0 <= res["collision_rate"] <= 1 and 0 <= res["lambda_mean"] <= 1
    assert [e["seed"] for e in res["episode_records"]] == [1000, 1001]
    # the fake planner has no re-check: 0 re-solves, counted per decision
    assert res["rho_replans_per_decision"] == 0.0 and all(e["rho_replans"] == 0 for e in res["episode_records"])
    assert res["traces"] and {"a_tilde_v", "a_v", "a_mix_v", "lam", "eta", "n"} <= set(res["traces"][0]["rows"][0])
    json.dumps(res)  # serialisable
    with pytest.raises(ValueError, match="no policy"):
        evaluate("rl", 1, policies=[], progress=False)


def test_chunks_of_one_evaluation_merge_into_it(tmp_path):
    """evaluate --merge of the same policy on consecutive episode seeds (2 + 2 episodes) gives the
    evaluation of all 4 at once: the same episodes, statistics and recorded keys."""
    cfg = tiny_cfg("proposed", total_steps=10, eval_every=1000)
    Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False).run()
    pol = [(0, tmp_path / "run" / "policy.pt")]
    env = fake_factory(cfg)
    whole = evaluate("proposed", 4, seed=1000, policies=pol, env=env, progress=False)
    parts = [evaluate("proposed", 2, seed=s, policies=pol, env=env, progress=False) for s in (1002, 1000)]
    for p, s in zip(parts, (1002, 1000)):
        p["provenance"]["command"] = f"evaluate --seed {s}"
    merged = merge_evaluations(parts)
    strip = lambda e: {k: v for k, v in e.items() if k != "wall_s"}  # noqa: E731
    assert [strip(e) for e in merged["episode_records"]] == [strip(e) for e in whole["episode_records"]]
    assert (merged["seed"], merged["episodes"], merged["collisions"]) == (1000, 4, whole["collisions"])
    assert merged["cumulative_reward"] == whole["cumulative_reward"]
    assert merged["per_seed"][0]["cumulative_reward"] == whole["per_seed"][0]["cumulative_reward"]
    assert merged["merged_from"] == ["evaluate --seed 1002", "evaluate --seed 1000"]
    with pytest.raises(UserError, match="differ in method/episodes/seed"):  # a gap is not a chunk
        merge_evaluations([parts[1], evaluate("proposed", 2, seed=1003, policies=pol, env=env, progress=False)])
    # the first 2 of the 4 are the evaluation of 2: every summary recomputed, the top level's included
    first = truncate_evaluation(whole, 2)
    assert [strip(e) for e in first["episode_records"]] == [strip(e) for e in parts[1]["episode_records"]]
    for key in ("episodes", "collisions", "collision_ci95", "success_rate", "cumulative_reward", "avg_speed"):
        assert first[key] == parts[1][key], key
    assert first["per_seed"][0]["cumulative_reward"] == parts[1]["per_seed"][0]["cumulative_reward"]
    # two training seeds merged, then one of them taken back: that seed's evaluation
    Trainer(cfg, 1, tmp_path / "run1", tmp_path / "ckpt1", fake_factory, progress=False).run()
    other = evaluate("proposed", 4, seed=1000, policies=[(1, tmp_path / "run1" / "policy.pt")], env=env, progress=False)
    whole["provenance"]["command"], other["provenance"]["command"] = "evaluate seed 0", "evaluate seed 1"
    both = merge_evaluations([other, whole])
    assert both["train_seeds"] == [0, 1] and both["episodes_total"] == 8
    one = evaluation_of_seeds(both, [0])
    assert [strip(e) for e in one["episode_records"]] == [strip(e) for e in whole["episode_records"]]
    for key in ("train_seeds", "episodes_total", "collisions", "cumulative_reward", "avg_speed", "policy_steps"):
        assert one[key] == whole[key], key
    assert evaluation_of_seeds(both, [1, 0]) is both
    with pytest.raises(UserError, match=r"training seed\(s\) \[2\]"):
        evaluation_of_seeds(both, [2])


def test_tiny_end_to_end_train_evaluate_figures(tmp_path, monkeypatch):
    """Quick mode end to end: train rl_rho + proposed briefly, evaluate all five methods, draw every figure."""
    matplotlib.use("Agg")
    runs_root, res_dir = tmp_path / "runs", tmp_path / "results"
    for m in ("rl", "rl_rho", "proposed"):
        cfg = tiny_cfg(m, total_steps=15, eval_every=10, checkpoint_every=10)
        Trainer(cfg, 0, runs_root / m / "0", tmp_path / "ck" / m, fake_factory, progress=False).run()
    results = {}
    for m in agents.METHODS:
        cfg = tiny_cfg(m if m in agents.LEARNED else "proposed")
        env = fake_factory(load_train_config("rl" if m in ("rl", "rule") else "proposed", env=ENV)) \
            if m not in ("bc_rho",) else agents.make_env("bc_rho", ENV, basic_model=FakeBasicModel(), planner=FakePlanner())
        if m == "rl_rho":
            env = fake_factory(load_train_config("rl_rho", env=ENV))
        pols = [(0, runs_root / m / "0" / "policy.pt")] if m in agents.LEARNED else None
        results[m] = evaluate(m, 2, seed=1000, policies=pols, env=env, progress=False, traces=1)
        (res_dir).mkdir(exist_ok=True)
        (res_dir / f"eval_{m}.json").write_text(json.dumps(results[m]))
    runs = plots.load_runs(runs_root)
    assert set(runs) == {"rl", "rl_rho", "proposed"}
    loaded = plots.load_results(res_dir)
    assert set(loaded) == set(agents.METHODS)
    st = plots.run_status(runs)
    assert "PARTIAL" in plots.status_line(st) and "1 seed(s)" in plots.status_line(st)
    md, data = results_table.results_table(loaded, runs, refs={})
    assert "30-run view" in md and "Full view" in md and "PARTIAL" in md
    assert data["claims"] == []  # results given without a folder of 300-episode evaluations: nothing tested
    assert data["views"]["full"]["rule"]["episodes_total"] == 2
    for name, fn in plots.FIGURES.items():
        fig = fn(runs, loaded)
        assert fig.axes, name
        matplotlib.pyplot.close(fig)


def test_evaluate_uses_the_rho_each_policy_was_trained_with(tmp_path, monkeypatch):
    """evaluate / evaluate_scenario build the env with the RHOConfig of the policy's JSON, unless --rho
    overrides are given (on the defaults, or with rho_on_trained on the policy's own RHO)."""
    seen = []

    class Stop(Exception):
        pass

    def spy(method, env_config=None, wrapper=None, basic_model=None, planner=None, rho=None, scenario=None,
            seed=0, record=True):
        seen.append((rho, scenario))
        raise Stop

    monkeypatch.setattr(agents, "make_env", spy)
    pol = tmp_path / "policy.pt"
    full = RHOConfig(margin_lat_m=0.5)
    agents.ExportedPolicy(259, 4, (8,)).save(pol, extra={"method": "proposed", "env": ENV, "wrapper": {},
                                                         "rho": agents.rho_record(full)})
    for rho_arg, on_trained, want in ((None, False, full), ({"margin_lon_m": 2.0}, False, RHOConfig(margin_lon_m=2.0)),
                                      ({"static_detour": False}, True,
                                       RHOConfig(margin_lat_m=0.5, static_detour=False))):
        with pytest.raises(Stop):
            evaluate("proposed", 1, policies=[(0, pol)], changes=SetupChanges(rho=rho_arg, rho_on_trained=on_trained),
                     progress=False)
        assert seen[-1] == (want, None)
        with pytest.raises(Stop):
            evaluate_scenario("proposed", "real_vehicle_test", 1, policies=[(0, pol)],
                              changes=SetupChanges(rho=rho_arg, rho_on_trained=on_trained), progress=False)
        assert seen[-1] == (want, "real_vehicle_test")
    with pytest.raises(UserError, match="--rho-on-trained needs --rho"):
        cli_evaluate(["--method", "proposed", "--out", str(tmp_path / "x.json"), "--rho-on-trained"])


def test_a_policy_trained_with_another_reward_is_scored_with_the_papers(tmp_path, monkeypatch):
    """evaluate builds the env of a policy trained with c_c = -2000 with the paper's reward (``reward: {}``)
    and keeps the rest of its env config, in a variant too; the policy's own reward is not lost."""
    seen = []

    class Stop(Exception):
        pass

    def spy(method, env_config=None, wrapper=None, basic_model=None, planner=None, rho=None, scenario=None,
            seed=0, record=True):
        seen.append(env_config)
        raise Stop

    monkeypatch.setattr(agents, "make_env", spy)
    pol = tmp_path / "policy.pt"
    trained_env = {**ENV, "direct_steer_max_rad": 0.1, "reward": {"c_c": -2000.0}}
    agents.ExportedPolicy(259, 2, (8,)).save(pol, extra={"method": "rl", "env": trained_env, "wrapper": {}})
    for variant in (None, "calibrated"):
        with pytest.raises(Stop):
            evaluate("rl", 1, policies=[(0, pol)], changes=SetupChanges(variant=variant), progress=False)
        assert seen[-1]["reward"] == {} and seen[-1]["direct_steer_max_rad"] == 0.1
        assert (seen[-1].get("pedestrian_close_share", 0) > 0) == (variant == "calibrated")
    assert agents.ExportedPolicy.load(pol).meta["env"]["reward"] == {"c_c": -2000.0}


def test_a_policy_drives_with_the_basic_model_it_was_trained_with(tmp_path, monkeypatch):
    """evaluate gives a proposed policy the shipped model its JSON names by sha256; a --basic-model that
    is another one is refused; bc_rho drives with --basic-model when given."""
    seen = []

    class Stop(Exception):
        pass

    def spy(method, env_config=None, wrapper=None, basic_model=None, **kw):
        seen.append(basic_model.weights_sha256)
        raise Stop

    monkeypatch.setattr(agents, "make_env", spy)
    mlp = paths.MODELS / "mlp_model.pt"
    sha = manifest.sha256_of(mlp)
    pol = tmp_path / "policy.pt"
    agents.ExportedPolicy(259, 4, (8,)).save(pol, extra={"method": "proposed", "env": ENV, "wrapper": {},
                                                         "rho": agents.rho_record(RHOConfig()),
                                                         "basic_model_sha256": sha})
    with pytest.raises(Stop):
        evaluate("proposed", 1, policies=[(0, pol)], progress=False)
    assert seen == [sha]
    with pytest.raises(UserError, match="trained with the basic model of sha256"):
        evaluate("proposed", 1, policies=[(0, pol)], changes=SetupChanges(basic_model=paths.MODELS / "basic_model.pt"),
                 progress=False)
    with pytest.raises(Stop):
        evaluate("bc_rho", 1, changes=SetupChanges(basic_model=mlp), progress=False)
    assert seen[-1] == sha
    with pytest.raises(Stop):
        evaluate("bc_rho", 1, progress=False)
    assert seen[-1] == manifest.sha256_of(book_basic_model())  # the book's BC+RHO: the proposed config's model


def test_evaluate_all_redoes_bc_rho_driven_by_another_basic_model(tmp_path, monkeypatch):
    """evaluate-all keeps eval_bc_rho.json only when it records the book's basic model."""
    from selfevo_lite.study import evaluation_cli

    monkeypatch.setattr(paths, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")
    (tmp_path / "results").mkdir()
    calls = []
    monkeypatch.setattr(evaluation_cli, "cli_evaluate", lambda argv: calls.append(argv) or 0)
    out = tmp_path / "results" / "eval_bc_rho.json"
    shipped = manifest.sha256_of(book_basic_model())
    for recorded, redone in ((shipped, False), ("0" * 64, True), (None, True)):
        out.write_text(json.dumps({"episodes": 3, **({"basic_model_sha256": recorded} if recorded else {})}))
        calls.clear()
        assert evaluation_cli.cli_evaluate_all(["--methods", "bc_rho", "--episodes", "3"]) == 0
        assert bool(calls) is redone, recorded


def test_evaluate_scenario_has_chapter6_schema():
    res = evaluate_scenario("rule", "real_vehicle_test", 2, seed=0, progress=False)
    ref = evaluate("rule", 1, seed=0, env=agents.make_env("rule", scenario="mixed_traffic", seed=0), progress=False)
    assert set(res) == set(ref) | {"scenario"} and res["scenario"] == "real_vehicle_test"
    assert res["episodes_total"] == 2 and res["collision_rate"] == 0.0 and res["success_rate"] == 1.0
    r0, r1 = res["episode_records"]
    assert r0["seed"] == 0 and r1["seed"] == 1 and r0["return"] != r1["return"]  # seeded variants


SHIPPED_SAMPLE = [("bc_rho", "eval_bc_rho.json", None, None, 1e-4),
                  ("proposed", "parts/eval_proposed_s0.json", 0, None, 1e-4),
                  ("bc_rho", "real_vehicle_test_bc_rho.json", None, "real_vehicle_test", 1e-4)]


@pytest.mark.parametrize("method,result,train_seed,scenario,return_tol", SHIPPED_SAMPLE)
def test_shipped_evaluation_is_reproduced(method, result, train_seed, scenario, return_tol):
    """The first shipped episode of bc_rho and of proposed (training seed 0), and of bc_rho on chapter 7's
    course, rerun with the shipped policy and the RHO its JSON records: the same decisions, collision,
    arrival and RHO, and the same return.

    The decisions are reproduced exactly, the return to 1e-4: the basic model's and the SAC actor's float32
    matrix products round differently on CPUs with other vector units (torch picks the kernel at run
    time), and the RHO then sees targets that differ in the last bits (a return of ≈ 642 that differed by
    3e-5 between two machines). A change to the method moves the decisions or the return far more.
    """
    shipped = json.loads((paths.RESULTS / result).read_text())
    rec = shipped["episode_records"][0]
    pols = [(train_seed, paths.RUNS / method / str(train_seed) / "policy.pt")] if train_seed is not None else None
    if scenario is None:
        res = evaluate(method, 1, seed=rec["seed"], policies=pols, progress=False)
    else:
        res = evaluate_scenario(method, scenario, 1, seed=rec["seed"], policies=pols, progress=False)
    got = res["episode_records"][0]
    keys = ("seed", "decisions", "crashed", "arrived", "rho_replans", "rho_detours")
    assert {k: got[k] for k in keys} == {k: rec[k] for k in keys}
    if return_tol:
        assert got["return"] == pytest.approx(rec["return"], rel=0, abs=return_tol)
    else:
        assert got["return"] == rec["return"]
    got_rho, shipped_rho = res["per_seed"][0]["rho"], shipped["per_seed"][0]["rho"]
    assert {k: got_rho[k] for k in shipped_rho} == shipped_rho
    # RHOConfig fields the shipped record does not name sit at what the record meant (rho.rho_from_record:
    # a record without pedestrian_prediction predicted pedestrians at constant velocity), so its RHO is as it was
    meant = agents.rho_record(rho_from_record(shipped_rho))
    assert {k: v for k, v in got_rho.items() if k not in shipped_rho} == {
        k: meant[k] for k in got_rho if k not in shipped_rho}


def test_shipped_policy_env_drives_an_evaluation_episode_again():
    """The first shipped episode of proposed (training seed 0), driven decision by decision in
    shipped_policy_env, takes as many decisions and ends as the evaluation recorded; rho_changes reach the
    wrapper's RHO and leave its other fields as the policy's own."""
    rec = json.loads((paths.RESULTS / "eval_proposed.json").read_text())["episode_records"][0]
    env, agent = shipped_policy_env("proposed", rec["train_seed"])
    obs, _ = env.reset(seed=rec["seed"])
    n = 0
    while True:
        obs, _, term, trunc, info = env.step(agent.act(obs, env))
        n += 1
        if term or trunc:
            break
    assert (n, bool(info["crashed"]), bool(info["arrived"])) == (rec["decisions"], rec["crashed"], rec["arrived"])
    trained = agents.load_policy(agents.default_policy_path("proposed", rec["train_seed"]))[1]
    changed, _ = shipped_policy_env("proposed", rec["train_seed"], {"standstill_cold_start": True})
    assert changed.planner.cfg == agents.rho_with(trained, {"standstill_cold_start": True}) != trained


def test_timed_out_is_neither_a_collision_nor_an_arrival():
    assert timed_out({"crashed": False, "arrived": False})
    assert not timed_out({"crashed": True, "arrived": False})
    assert not timed_out({"crashed": False, "arrived": True})
    assert timed_out({"crashed": "0.0", "arrived": "0.0"}) and not timed_out({"crashed": "1.0", "arrived": "0.0"})


# --------------------------------------------------------------------------------------------------
# the episode metrics
# --------------------------------------------------------------------------------------------------
def _scene(ego_speed=10.0, parts=(), ego_y=0.0):
    return Scene(time_s=0.0, ego=EgoView(0.0, ego_y, 0.0, ego_speed), participants=tuple(parts))


def _ped(x, y, heading, speed, size=0.5):
    return Participant("pedestrian", 7, x, y, size, size, heading, speed)


def test_comfort_of_hand_built_traces():
    dt, k = 0.1, np.arange(10)
    # a = j t: v = j t² / 2; backward differences give the jerk j exactly
    c = metrics.comfort(0.5 * 2.0 * (k * dt) ** 2, np.zeros(10), dt)
    assert c["peak_abs_lon_jerk_mps3"] == pytest.approx(2.0) and c["peak_abs_jerk_mps3"] == pytest.approx(2.0)
    assert c["peak_abs_lat_accel_mps2"] == 0.0 and c["comfortable_share"] == 1.0
    c = metrics.comfort(0.5 * 5.0 * (k * dt) ** 2, np.zeros(10), dt)  # 5 > 4.13 m/s³ from the second step on
    assert c["peak_abs_lon_jerk_mps3"] == pytest.approx(5.0) and c["comfortable_share"] == pytest.approx(1 / 9)
    # 10 m/s on a yaw rate of 0.5 rad/s: a_y = 5 m/s² > 4.89
    c = metrics.comfort(np.full(10, 10.0), 0.05 * k, dt)
    assert c["peak_abs_lat_accel_mps2"] == pytest.approx(5.0) and c["comfortable_share"] == 0.0
    assert c["peak_abs_lon_jerk_mps3"] == pytest.approx(0.0, abs=1e-9)
    assert metrics.comfort([3.0], [0.0])["comfortable_share"] is None


def test_ttc_clearance_and_route_completion_of_hand_built_scenes():
    lead = Participant("vehicle", 1, 30.0, 0.0, 5.0, 2.0, 0.0, 5.0)
    assert metrics.lead_ttc(_scene(10.0, [lead])) == pytest.approx(25.0 / 5.0)  # 25 m bumper gap, closing 5 m/s
    assert metrics.lead_ttc(_scene(4.0, [lead])) is None  # the lead is faster
    assert metrics.lead_ttc(_scene(10.0, [Participant("vehicle", 1, 30.0, 4.0, 5.0, 2.0, 0.0, 0.0)])) is None  # next lane
    # a pedestrian walking towards the ego's path (+y at 1.5 m/s) from 3 m to its left, its near edge 17.5 m
    # ahead of the ego's front: the ego's front gets there in 1.75 s, when the pedestrian is at y = -0.375
    towards = _ped(20.25, -3.0, math.pi / 2, 1.5)
    assert metrics.pedestrian_ttc(_scene(10.0, [towards])) == pytest.approx(1.75)
    assert metrics.pedestrian_ttc(_scene(10.0, [_ped(20.25, -3.0, -math.pi / 2, 1.5)])) is None  # walking away
    assert metrics.pedestrian_ttc(_scene(10.0, [_ped(20.25, 0.5, 0.0, 0.0)])) == pytest.approx(1.75)  # standing in the path
    assert metrics.pedestrian_ttc(_scene(10.0, [_ped(20.25, 5.0, 0.0, 0.0)])) is None  # standing on the kerb
    assert metrics.pedestrian_clearance(_scene(0.0, [_ped(5.0, 0.0, 0.0, 0.0)])) == pytest.approx(2.25)
    assert metrics.pedestrian_clearance(_scene(0.0, [_ped(4.5, 3.0, 0.0, 0.0)])) == pytest.approx(math.sqrt(2) * 1.75)
    assert metrics.pedestrian_clearance(_scene(0.0, [_ped(2.0, 0.5, 0.3, 0.0)])) == 0.0  # overlapping
    assert metrics.pedestrian_clearance(_scene(0.0, [lead])) is None
    assert metrics.route_completion(10.0, 60.0, 110.0, False) == 0.5
    assert metrics.route_completion(10.0, 200.0, 110.0, False) == 1.0
    assert metrics.route_completion(10.0, 20.0, 110.0, True) == 1.0


def test_collisions_per_1000km():
    eps = [{"distance_m": 500.0, "collision_type": "pedestrian"}, {"distance_m": 1500.0, "collision_type": None}]
    per = summarise_metrics(eps)["collisions_per_1000km"]
    assert per["pedestrian"] == pytest.approx(500.0) and per["all"] == pytest.approx(500.0) and per["vehicle"] == 0.0
    old = summarise_metrics([{"return": 1.0}])  # an evaluation recorded before the metrics: undefined, not zero
    assert old["km_driven"] is None and old["collisions_per_1000km"] is None and old["route_completion"]["n"] == 0


@pytest.mark.parametrize("method", ["rule", "bc_rho"])
def test_metrics_of_real_episodes(method):
    """One evaluation episode of a method with the real env (and for bc_rho the shipped basic model and the
    RHO): every metric field is there, finite where defined, and consistent with the episode."""
    res = evaluate(method, 1, seed=1000, progress=False)
    e = res["episode_records"][0]
    env = agents.make_env(method, book_env_config())  # the env evaluate runs them in
    period = env.unwrapped.env_cfg.decision_steps * DT_S
    fields = set(METRIC_FIELDS) | {"distance_m", "collision_type"}
    assert fields <= set(e)
    for f in METRIC_FIELDS:
        assert e[f] is None or math.isfinite(e[f]), f
    assert e["arrived"] and not e["crashed"] and e["collision_type"] is None
    assert e["route_completion"] == 1.0
    assert (e["decisions"] - 1) * period < e["time_to_destination_s"] <= e["decisions"] * period + 1e-9
    start = env.unwrapped.env_cfg.ego_start_x_m
    assert 0.95 * (env.unwrapped.env_cfg.road_length_m - start - 5.0) < e["distance_m"] < 1.1 * (
        env.unwrapped.env_cfg.road_length_m - start)
    assert e["min_clearance_pedestrian_m"] is None or e["min_clearance_pedestrian_m"] >= 0.0
    for f in ("min_ttc_lead_s", "min_ttc_pedestrian_s", "peak_abs_jerk_mps3", "peak_abs_lat_accel_mps2"):
        assert e[f] is None or e[f] >= 0.0, f
    assert 0.0 <= e["comfortable_share"] <= 1.0 and e["peak_abs_jerk_mps3"] is not None
    wrapped = method in agents.WRAPPED
    for f in ("rho_speed_gap_mps", "rho_lateral_gap_m", "rho_target_shift_m"):
        assert (e[f] is not None and e[f] >= 0.0) if wrapped else e[f] is None, f
    m = res["metrics"]
    assert m["route_completion"]["n"] == 1 and m["km_driven"] == pytest.approx(e["distance_m"] / 1000.0)
    assert m["collisions_per_1000km"]["all"] == 0.0


