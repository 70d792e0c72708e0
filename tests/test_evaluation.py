"""Chapter 6 evaluation: the JSON schema, every figure end to end, the RHO each policy runs with, and the
shipped evaluations reproduced episode by episode."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel, FakePlanner  # noqa: E402
from _fakes_ch06 import ENV, fake_factory, tiny_cfg  # noqa: E402

from selfevo_lite import agents, paths  # noqa: E402
from selfevo_lite.config import UserError  # noqa: E402
from selfevo_lite.rho import RHOConfig  # noqa: E402
from selfevo_lite.evaluation import cli_evaluate, evaluate, evaluate_scenario  # noqa: E402
from selfevo_lite.train_config import load_train_config  # noqa: E402
from selfevo_lite.training import Trainer  # noqa: E402


def test_evaluate_json_schema(tmp_path):
    cfg = tiny_cfg("proposed", total_steps=10, eval_every=1000)
    Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False).run()
    env = fake_factory(cfg)
    res = evaluate("proposed", 2, seed=1000, policies=[(0, tmp_path / "run" / "policy.pt")], env=env,
                     progress=False, trace_episodes=1)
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


def test_tiny_end_to_end_train_evaluate_figures(tmp_path, monkeypatch):
    """Quick mode end to end: train rl_rho + proposed briefly, evaluate all five methods, draw every figure."""
    import matplotlib

    matplotlib.use("Agg")
    from selfevo_lite import plots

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
        results[m] = evaluate(m, 2, seed=1000, policies=pols, env=env, progress=False, trace_episodes=1)
        (res_dir).mkdir(exist_ok=True)
        (res_dir / f"eval_{m}.json").write_text(json.dumps(results[m]))
    runs = plots.load_runs(runs_root)
    assert set(runs) == {"rl", "rl_rho", "proposed"}
    loaded = plots.load_results(res_dir)
    assert set(loaded) == set(agents.METHODS)
    st = plots.run_status(runs)
    assert "PARTIAL" in plots.status_line(st) and "1 seed(s)" in plots.status_line(st)
    md, data = plots.results_table(loaded, runs, refs={})
    assert "30-run view" in md and "Full view" in md and "PARTIAL" in md
    assert {c["claim"] for c in data["claims"]} >= {"the proposed method has 0 collisions",
                                                    "the proposed method has the highest cumulative reward"}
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
            evaluate("proposed", 1, policies=[(0, pol)], rho=rho_arg, rho_on_trained=on_trained, progress=False)
        assert seen[-1] == (want, None)
        with pytest.raises(Stop):
            evaluate_scenario("proposed", "real_vehicle_test", 1, policies=[(0, pol)], rho=rho_arg,
                              rho_on_trained=on_trained, progress=False)
        assert seen[-1] == (want, "real_vehicle_test")
    with pytest.raises(UserError, match="--rho-on-trained needs --rho"):
        cli_evaluate(["--method", "proposed", "--json", str(tmp_path / "x.json"), "--rho-on-trained"])


def test_evaluate_scenario_has_chapter6_schema():
    res = evaluate_scenario("rule", "real_vehicle_test", 2, seed=0, progress=False)
    ref = evaluate("rule", 1, seed=0, env=agents.make_env("rule", scenario="mixed_traffic", seed=0), progress=False)
    assert set(res) == set(ref) | {"scenario"} and res["scenario"] == "real_vehicle_test"
    assert res["episodes_total"] == 2 and res["collision_rate"] == 0.0 and res["success_rate"] == 1.0
    r0, r1 = res["episode_records"]
    assert r0["seed"] == 0 and r1["seed"] == 1 and r0["return"] != r1["return"]  # seeded variants


SHIPPED_SAMPLE = [("bc_rho", "eval_bc_rho.json", None, None, 0.0),
                  ("proposed", "parts/eval_proposed_s0.json", 0, None, 1e-5),
                  ("bc_rho", "real_vehicle_test_bc_rho.json", None, "real_vehicle_test", 0.0)]


@pytest.mark.parametrize("method,result,train_seed,scenario,return_tol", SHIPPED_SAMPLE)
def test_shipped_evaluation_is_reproduced(method, result, train_seed, scenario, return_tol):
    """The first shipped episode of bc_rho and of proposed (training seed 0), and of bc_rho on chapter 7's
    course, rerun with the shipped policy and the RHO its JSON records: the same decisions, collision,
    arrival and RHO, and the same return.

    bc_rho's returns are reproduced bit for bit. The SAC actor's float32 matrix products round differently
    on CPUs with other vector units (torch picks the kernel at run time), and the RHO then sees targets
    that differ in the last bits: proposed's return is compared to 1e-5 (its 65 decisions are equal).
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
    assert res["per_seed"][0]["rho"] == shipped["per_seed"][0]["rho"]
