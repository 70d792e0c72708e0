"""Chapter 6 plumbing: training, checkpoints, exact resume, evaluation JSON (with a fake RHO + basic model)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel, FakePlanner  # noqa: E402

from selfevo_lite import agents as A  # noqa: E402
from selfevo_lite import experiments as E  # noqa: E402

torch.set_num_threads(1)
ENV = {"decision_steps": 5, "duration_s": 12.0, "vehicles_count": 4, "pedestrians_count": 1}
TINY = dict(learning_starts=20, batch_size=16, buffer_size=1000, net_arch=(16, 16), eval_every=40,
            eval_episodes=1, checkpoint_every=30, env=ENV)


def fake_factory(cfg):
    if cfg.method == "rl":
        return A.make_env("rl", cfg.env)
    return A.make_env(cfg.method, cfg.env, cfg.wrapper, basic_model=FakeBasicModel(), planner=FakePlanner())


def tiny_cfg(method="proposed", **kw):
    vals = dict(TINY)
    vals.update(kw)
    return E.load_train_config(method, **vals)


def actor_params(trainer):
    return torch.cat([p.detach().flatten() for p in trainer.model.policy.parameters()])


def test_config_validation_names_the_field(tmp_path):
    with pytest.raises(ValueError, match="gamma"):
        E.load_train_config("proposed", gamma=1.5)
    with pytest.raises(ValueError, match="unknown config key"):
        E.load_train_config("proposed", gammma=0.9)
    with pytest.raises(ValueError, match="method"):
        E.load_train_config("rule")
    bad = tmp_path / "bad.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="bad.yaml"):
        E.load_train_config("rl", bad)
    with pytest.raises(ValueError, match="eval_seed"):
        E.load_train_config("rl", eval_seed=E.EVAL_SEED_LIMIT)


def test_train_and_eval_seeds_are_disjoint():
    cfg = E.load_train_config("proposed")
    evals = set(range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)) | set(range(1000, 1100))
    trains = {E.train_episode_seed(s, i) for s in range(3) for i in range(5000)}
    assert not evals & trains
    with pytest.raises(ValueError, match="seed"):
        E.evaluate("rule", 1, seed=E.EVAL_SEED_LIMIT)


def test_resume_reproduces_the_uninterrupted_run(tmp_path):
    """Train 90 decisions in one go vs. stop at the first checkpoint (~30), reload, continue: same updates."""
    cfg = tiny_cfg(total_steps=90)
    full = E.Trainer(cfg, 3, tmp_path / "a" / "run", tmp_path / "a" / "ckpt", fake_factory, progress=False)
    info_full = full.run()
    assert info_full["num_timesteps"] >= 90
    part_cfg = tiny_cfg(total_steps=30)
    part = E.Trainer(part_cfg, 3, tmp_path / "b" / "run", tmp_path / "b" / "ckpt", fake_factory, progress=False)
    info_part = part.run()
    stopped = info_part["num_timesteps"]
    assert 30 <= stopped < info_full["num_timesteps"]
    with pytest.raises(ValueError, match="--resume"):
        E.Trainer(cfg, 3, tmp_path / "b" / "run", tmp_path / "b" / "ckpt", fake_factory, progress=False).run()
    resumed = E.Trainer(cfg, 3, tmp_path / "b" / "run", tmp_path / "b" / "ckpt", fake_factory, progress=False)
    info_res = resumed.run(resume=True)
    assert info_res["num_timesteps"] == info_full["num_timesteps"]
    assert resumed.model._n_updates == full.model._n_updates
    assert torch.equal(actor_params(resumed), actor_params(full))
    assert torch.equal(resumed.model.log_ent_coef.detach(), full.model.log_ent_coef.detach())
    # same replay buffer content, same episode log and learning curve
    n = full.model.replay_buffer.pos
    assert np.array_equal(resumed.model.replay_buffer.actions[:n], full.model.replay_buffer.actions[:n])
    ep_a = E.read_csv(tmp_path / "a" / "run" / "train_episodes.csv")
    ep_b = E.read_csv(tmp_path / "b" / "run" / "train_episodes.csv")
    assert [r["return"] for r in ep_a] == [r["return"] for r in ep_b]
    cur_a = E.read_csv(tmp_path / "a" / "run" / "learning_curve.csv")
    cur_b = E.read_csv(tmp_path / "b" / "run" / "learning_curve.csv")
    assert [(r["step"], r["eval_return_mean"]) for r in cur_a] == [(r["step"], r["eval_return_mean"]) for r in cur_b]
    # two timing segments, the step counts chain
    segs = info_res["timing"]["segments"]
    assert segs[0]["start_step"] == 0 and segs[0]["end_step"] == stopped and segs[-1]["start_step"] == stopped


def test_shipped_files_and_policy_export(tmp_path):
    cfg = tiny_cfg("rl_rho", total_steps=25, eval_every=1000)
    tr = E.Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False)
    tr.run()
    rd = tmp_path / "run"
    for name in ("learning_curve.csv", "train_episodes.csv", "policy.pt", "policy.json", "run.json"):
        assert (rd / name).exists(), name
    curve = E.read_csv(rd / "learning_curve.csv")
    assert [r["step"] for r in curve] == [0.0]  # evaluations at multiples of eval_every only
    pol = A.ExportedPolicy.load(rd / "policy.pt")
    obs = np.random.default_rng(0).normal(size=(5, 259)).astype(np.float32)
    sb3, _ = tr.model.predict(obs, deterministic=True)
    assert np.allclose(pol.act(obs), sb3, atol=1e-6)
    assert pol.act(obs).shape == (5, 3)
    run = json.loads((rd / "run.json").read_text())
    assert run["timing"]["decisions"] == tr.model.num_timesteps and run["timing"]["decisions_per_s"] > 0
    assert E.run_decisions(rd / "run.json") == tr.model.num_timesteps
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "nokey.json").write_text('{"config": {}}')
    for bad in ("missing.json", "bad.json", "nokey.json"):  # what the staging scripts treat as "no run"
        assert E.run_decisions(tmp_path / bad) is None, bad
    # a damaged policy file is refused with the file's name
    (rd / "policy.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="policy.pt"):
        A.ExportedPolicy.load(rd / "policy.pt")


def test_basic_model_stays_frozen_during_sac_updates(tmp_path):
    bm = FakeBasicModel()
    before = {k: v.clone() for k, v in bm.state_dict().items()}

    def factory(cfg):
        return A.make_env(cfg.method, cfg.env, cfg.wrapper, basic_model=bm, planner=FakePlanner())

    cfg = tiny_cfg(total_steps=40, eval_every=1000)
    tr = E.Trainer(cfg, 1, tmp_path / "run", tmp_path / "ckpt", factory, progress=False)
    tr.run()
    assert tr.model._n_updates > 0
    assert all(torch.equal(before[k], v) for k, v in bm.state_dict().items())
    assert not any(p.requires_grad for p in bm.parameters())
    # and the SAC's optimiser holds none of the basic model's tensors
    ids = {id(p) for p in bm.parameters()}
    for opt in (tr.model.actor.optimizer, tr.model.critic.optimizer):
        assert not ids & {id(p) for g in opt.param_groups for p in g["params"]}


def test_proposed_starts_at_the_basic_model(tmp_path):
    cfg = tiny_cfg(total_steps=1)
    tr = E.Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False)
    tr.model = tr._new_model(fake_factory(cfg))
    pol = A.ExportedPolicy.from_sb3(tr.model)
    raw = pol.act(np.random.default_rng(1).normal(size=(20, 259)).astype(np.float32))
    lam = (raw[:, 2] + 1) / 2
    assert np.all(np.abs(lam - cfg.init_lambda) < 0.01)
    eta = 1.0 + (raw[:, 3] + 1) / 2 * 11.0  # discretise's η range [1, 12]
    assert np.all(np.abs(eta - 2.5) < 0.1)  # the middle of the band n = ⌊η⌋ = 2 of bc_rho


def test_statistics():
    s = E.mean_ci([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == 2.5 and math.isclose(s["std"], 1.2909944, rel_tol=1e-6)
    assert math.isclose(s["ci95"][1] - 2.5, 3.1824 * 1.2909944 / 2, rel_tol=1e-4)
    assert math.isclose(E.t_quantile_975(30), 2.0423, abs_tol=2e-3)
    assert math.isclose(E.t_quantile_975(10), 2.2281, abs_tol=5e-3)
    lo, hi = E.wilson(0, 30)
    assert lo == 0.0 and 0.10 < hi < 0.12


def test_evaluate_json_schema(tmp_path):
    cfg = tiny_cfg("proposed", total_steps=10, eval_every=1000)
    E.Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False).run()
    env = fake_factory(cfg)
    res = E.evaluate("proposed", 2, seed=1000, policies=[(0, tmp_path / "run" / "policy.pt")], env=env,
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
        E.evaluate("rl", 1, policies=[], progress=False)


def test_tiny_end_to_end_train_evaluate_figures(tmp_path, monkeypatch):
    """Quick mode end to end: train rl_rho + proposed briefly, evaluate all five methods, draw every figure."""
    import matplotlib

    matplotlib.use("Agg")
    from selfevo_lite import plots

    runs_root, res_dir = tmp_path / "runs", tmp_path / "results"
    for m in ("rl", "rl_rho", "proposed"):
        cfg = tiny_cfg(m, total_steps=15, eval_every=10, checkpoint_every=10)
        E.Trainer(cfg, 0, runs_root / m / "0", tmp_path / "ck" / m, fake_factory, progress=False).run()
    results = {}
    for m in A.METHODS:
        cfg = tiny_cfg(m if m in A.LEARNED else "proposed")
        env = fake_factory(E.load_train_config("rl" if m in ("rl", "rule") else "proposed", env=ENV)) \
            if m not in ("bc_rho",) else A.make_env("bc_rho", ENV, basic_model=FakeBasicModel(), planner=FakePlanner())
        if m == "rl_rho":
            env = fake_factory(E.load_train_config("rl_rho", env=ENV))
        pols = [(0, runs_root / m / "0" / "policy.pt")] if m in A.LEARNED else None
        results[m] = E.evaluate(m, 2, seed=1000, policies=pols, env=env, progress=False, trace_episodes=1)
        (res_dir).mkdir(exist_ok=True)
        (res_dir / f"eval_{m}.json").write_text(json.dumps(results[m]))
    # as if proposed had continued under a changed RHO at decision 10 (train --rho-change): the curves mark it
    rj = runs_root / "proposed" / "0" / "run.json"
    info = json.loads(rj.read_text())
    info["rho_history"] = [{"from_step": 0, "rho": {}}, {"from_step": 10, "rho": {}}]
    rj.write_text(json.dumps(info))
    runs = plots.load_runs(runs_root)
    assert set(runs) == {"rl", "rl_rho", "proposed"}
    assert plots.rho_changes(runs) == {10: ["proposed 0"]}
    fig = plots.fig_learning_curve(runs, plots.load_results(res_dir), refs={})
    assert any("RHO changed" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    matplotlib.pyplot.close(fig)
    # two changes of different fields (sessions 5 and 6) are two groups, each with its own line
    info["rho_history"] = [{"from_step": 0, "rho": {}}, {"from_step": 10, "rho": {}, "changed": ["recheck"]},
                           {"from_step": 20, "rho": {}, "changed": ["merge_guard_cap"]}]
    rj.write_text(json.dumps(info))
    runs = plots.load_runs(runs_root)
    groups = plots.rho_change_groups(runs)
    assert [(g["changed"], g["steps"]) for g in groups] == [(["recheck"], [10]), (["merge_guard_cap"], [20])]
    fig = plots.fig_learning_curve(runs, plots.load_results(res_dir), refs={})
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("recheck" in t for t in labels) and any("merge_guard_cap" in t for t in labels), labels
    matplotlib.pyplot.close(fig)
    loaded = plots.load_results(res_dir)
    assert set(loaded) == set(A.METHODS)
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


def test_cli_train_resume_and_evaluate_quick_mode(tmp_path, monkeypatch, capsys):
    """`train` / `train --resume` / `evaluate` through the CLI in quick mode (real env, rl: no RHO needed)."""
    monkeypatch.setenv("SELFEVO_QUICK", "1")
    rd, cd = tmp_path / "run", tmp_path / "root" / "rl" / "4" / "ckpt"
    common = ["--method", "rl", "--seed", "4", "--run-dir", str(rd), "--ckpt-dir", str(cd), "--no-progress",
              "--set", "env={decision_steps: 5, duration_s: 6.0}"]
    assert E.cli_train(common + ["--steps", "15"]) == 0
    first = json.loads((rd / "run.json").read_text())["num_timesteps"]
    with pytest.raises(ValueError, match="--resume"):
        E.cli_train(common + ["--steps", "30"])
    assert E.cli_train(common + ["--steps", "30", "--resume"]) == 0
    run = json.loads((rd / "run.json").read_text())
    assert run["num_timesteps"] >= 30 > first and len(run["timing"]["segments"]) == 2
    # train-status reads the checkpoint: decisions done, the last segment's rate, what is left
    st = E.train_status(tmp_path / "root", ["rl", "proposed"], [4], target=100, workers=1)
    rl, missing = st["runs"]
    assert rl["decisions"] == run["num_timesteps"] and rl["rate"] > 0 and "state.json" in missing["missing"]
    assert st["remaining_decisions"] == 100 - rl["decisions"] + 100
    # the run not started yet is counted at the rate of the one that has a rate (no proposed run has one)
    assert st["eta_estimated"] and st["eta_h"] == pytest.approx((200 - rl["decisions"]) / rl["rate"] / 3600)
    alone = E.train_status(tmp_path / "root", ["rl"], [4], target=100, workers=1)
    assert not alone["eta_estimated"] and alone["eta_h"] == pytest.approx((100 - rl["decisions"]) / rl["rate"] / 3600)
    none = E.train_status(tmp_path / "root", ["proposed"], [4, 5], target=100, workers=2)
    assert none["eta_h"] is None and none["remaining_decisions"] == 200
    capsys.readouterr()
    assert E.cli_train_status(["--root", str(tmp_path / "root"), "--methods", "rl", "--seeds", "4",
                               "--target", "100"]) == 0
    assert f"rl           4 {rl['decisions']:9d}" in capsys.readouterr().out
    out = tmp_path / "eval.json"
    assert E.cli_evaluate(["--method", "rl", "--episodes", "2", "--seed", "1000", "--json", str(out),
                           "--policy", str(rd / "policy.pt"), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    assert res["episodes"] == 2 and res["train_seeds"] == [4] and res["policy_steps"] == [run["num_timesteps"]]
    assert "rl:" in capsys.readouterr().out
    # the same evaluation, split per training seed and merged, equals the joint one
    out2 = tmp_path / "merged.json"
    assert E.cli_evaluate(["--merge", str(out), str(out), "--json", str(out2)]) == 0
    merged = json.loads(out2.read_text())
    assert merged["episodes_total"] == 4 and merged["train_seeds"] == [4, 4]
    assert merged["cumulative_reward"]["mean"] == pytest.approx(res["cumulative_reward"]["mean"])
    # keeping the first episode of each part: the 1-episode view
    assert E.cli_evaluate(["--merge", str(out), "--episodes", "1", "--json", str(out2)]) == 0
    one = json.loads(out2.read_text())
    assert one["episodes"] == 1 and [r["seed"] for r in one["episode_records"]] == [1000]
    assert one["cumulative_reward"]["mean"] == pytest.approx(res["episode_records"][0]["return"])


def test_checkpoint_has_no_pickle_and_damage_is_named(tmp_path):
    """The checkpoint is state_dicts (weights_only), npz without pickle and JSON; damaged files are named."""
    cfg = tiny_cfg("proposed", total_steps=25, eval_every=1000)
    ck = tmp_path / "ckpt"
    E.Trainer(cfg, 0, tmp_path / "run", ck, fake_factory, progress=False).run()
    assert sorted(p.name for p in ck.iterdir()) == sorted(E.CKPT_FILES)
    torch.load(ck / "sac.pt", weights_only=True)
    for name in ("buffer.npz", "rng.npz"):
        with np.load(ck / name, allow_pickle=False) as z:
            assert all(z[k].dtype != object for k in z.files)
    assert json.loads((ck / "state.json").read_text())["format"] == E.CKPT_FORMAT

    def resume():
        return E.Trainer(tiny_cfg("proposed", total_steps=40, eval_every=1000), 0, tmp_path / "run", ck,
                         fake_factory, progress=False).run(resume=True)

    good = (ck / "sac.pt").read_bytes()
    (ck / "sac.pt").write_bytes(good[:100])
    with pytest.raises(ValueError, match="sac.pt"):
        resume()
    (ck / "sac.pt").write_bytes(good)
    state = (ck / "state.json").read_text()
    (ck / "state.json").write_text(state[:50])
    with pytest.raises(ValueError, match="state.json"):
        resume()
    (ck / "state.json").write_text(state)
    buf = (ck / "buffer.npz").read_bytes()
    (ck / "buffer.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="buffer.npz"):
        resume()
    (ck / "buffer.npz").write_bytes(buf)
    assert resume()["num_timesteps"] >= 40
    # a first-session (pickle) checkpoint is not unpickled: the error names the converter
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "state.pkl").write_bytes(b"not read")
    with pytest.raises(ValueError, match="migrate_legacy_ckpt"):
        E.Trainer(cfg, 0, tmp_path / "run2", legacy, fake_factory, progress=False).run(resume=True)


def test_a_run_continues_only_with_the_rho_it_was_trained_with(tmp_path):
    """The RHO is part of the env's dynamics: the checkpoint and policy JSON carry the full RHOConfig."""
    cfg = tiny_cfg("rl_rho", total_steps=25, eval_every=1000)
    ck, rd = tmp_path / "ckpt", tmp_path / "run"
    E.Trainer(cfg, 0, rd, ck, fake_factory, progress=False).run()
    meta = json.loads((rd / "policy.json").read_text())
    assert meta["rho"] == A.resolved_rho("rl_rho") and meta["rho"]["safe_stop"] == "every_step"
    assert A.policy_rho_config("rl_rho", meta) == meta["rho"]
    state = json.loads((ck / "state.json").read_text())
    assert state["rho"] == meta["rho"]
    with pytest.raises(ValueError, match="different RHO.*margin_lon_m"):
        E.Trainer(tiny_cfg("rl_rho", total_steps=40, eval_every=1000, rho={"margin_lon_m": 2.0}), 0, rd, ck,
                  fake_factory, progress=False).run(resume=True)
    assert "rho_history" not in json.loads((rd / "run.json").read_text())  # the same RHO throughout


def test_rho_change_continues_a_run_under_a_new_rho_and_records_it(tmp_path):
    """--rho-change: a checkpoint trained with one RHO continues with another; run.json, policy.json and the
    checkpoint carry rho_history (each RHO with the step it started at); a further plain resume keeps it."""
    cfg = tiny_cfg("rl_rho", total_steps=25, eval_every=1000, rho={"recheck": False, "merge_guard_mps": 0.0})
    ck, rd = tmp_path / "ckpt", tmp_path / "run"
    first = E.Trainer(cfg, 0, rd, ck, fake_factory, progress=False).run()["num_timesteps"]
    new = tiny_cfg("rl_rho", total_steps=50, eval_every=1000, rho={"recheck": True, "merge_guard_mps": 2.0})
    with pytest.raises(ValueError, match="different RHO.*--rho-change"):
        E.Trainer(new, 0, rd, ck, fake_factory, progress=False).run(resume=True)
    info = E.Trainer(new, 0, rd, ck, fake_factory, progress=False, command="cmd2", rho_change=True).run(resume=True)
    hist = info["rho_history"]
    assert [h["from_step"] for h in hist] == [0, first] and hist[1]["command"] == "cmd2"
    assert hist[0]["rho"]["recheck"] is False and hist[1]["rho"]["recheck"] is True
    assert sorted(hist[1]["changed"]) == ["merge_guard_mps", "recheck"]
    meta = json.loads((rd / "policy.json").read_text())
    assert meta["rho_history"] == hist and meta["rho"] == hist[1]["rho"]
    more = tiny_cfg("rl_rho", total_steps=70, eval_every=1000, rho={"recheck": True, "merge_guard_mps": 2.0})
    info = E.Trainer(more, 0, rd, ck, fake_factory, progress=False).run(resume=True)
    assert info["num_timesteps"] >= 70 and info["rho_history"] == hist


def test_evaluate_uses_the_rho_each_policy_was_trained_with(tmp_path, monkeypatch):
    """evaluate / evaluate_scenario build the env with the policy JSON's RHO (no rho block: the defaults),
    unless an RHO is given explicitly."""
    from selfevo_lite import scenarios as SC

    seen = []

    class Stop(Exception):
        pass

    def spy(method, env_config=None, wrapper=None, basic_model=None, planner=None, rho_config=None):
        seen.append(rho_config)
        raise Stop

    monkeypatch.setattr(A, "make_env", spy)
    pol = tmp_path / "policy.pt"
    A.ExportedPolicy(259, 4, (8,)).save(pol, extra={"env": ENV, "wrapper": {}})  # no "rho" block
    for rho_arg in (None, {"margin_lon_m": 2.0}):
        with pytest.raises(Stop):
            E.evaluate("proposed", 1, policies=[(0, pol)], rho=rho_arg, progress=False)
    full = A.resolved_rho("proposed", {"margin_lat_m": 0.5})
    A.ExportedPolicy(259, 4, (8,)).save(pol, extra={"env": ENV, "wrapper": {}, "rho": full})
    with pytest.raises(Stop):
        E.evaluate("proposed", 1, policies=[(0, pol)], progress=False)
    assert seen == [{}, {"margin_lon_m": 2.0}, full]
    captured = []
    monkeypatch.setattr(SC, "make_scenario_env", lambda *a, **k: captured.append(k["rho_config"]) or (_ for _ in ()).throw(Stop()))
    with pytest.raises(Stop):
        SC.evaluate_scenario("proposed", "real_vehicle_test", 1, policies=[(0, pol)], progress=False)
    assert captured == [full]
    # --rho ... --rho-on-trained: the overrides go on the policy's own RHO, not on today's defaults
    with pytest.raises(Stop):
        E.evaluate("proposed", 1, policies=[(0, pol)], rho={"static_detour": False}, rho_on_trained=True,
                   progress=False)
    assert seen[-1] == {**full, "static_detour": False}
    with pytest.raises(Stop):
        SC.evaluate_scenario("proposed", "real_vehicle_test", 1, policies=[(0, pol)], progress=False,
                             rho_config={"static_detour": False}, rho_on_trained=True)
    assert captured[-1] == {**full, "static_detour": False}
    with pytest.raises(SystemExit):
        E.cli_evaluate(["--method", "proposed", "--json", str(tmp_path / "x.json"), "--rho-on-trained"])
