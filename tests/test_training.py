"""Chapter 6 training: exact resume, shipped files, frozen basic model, checkpoints, the run's RHO (fake RHO + basic model)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _fakes_ch03 import FakeBasicModel, FakePlanner  # noqa: E402
from _fakes_ch06 import ENV, actor_params, fake_factory, tiny_cfg  # noqa: E402

from selfevo_lite import agents  # noqa: E402
from selfevo_lite.config import UserError  # noqa: E402
from selfevo_lite.rho import RHOConfig  # noqa: E402
from selfevo_lite.study.evaluation_cli import cli_evaluate  # noqa: E402
from selfevo_lite.train.train_status import cli_train_status, train_status  # noqa: E402
from selfevo_lite.train.training import CKPT_FILES, CKPT_FORMAT, Trainer, read_csv, run_decisions  # noqa: E402
from selfevo_lite.train.training_cli import cli_train  # noqa: E402

pytestmark = pytest.mark.slow  # every test here trains SAC (make test-fast leaves them out)


@pytest.mark.parametrize("train_freq", [1, 2])
def test_resume_reproduces_the_uninterrupted_run(tmp_path, train_freq):
    """Train 90 decisions in one go vs. stop at the first checkpoint (~30), reload, continue: same updates.
    With one update every 2 decisions (the fast preset) an episode can end on the first of the two, so a
    checkpoint must wait for an episode that ends on the second."""
    env = {**ENV, "duration_s": 15.5}  # 31 decisions: an episode that times out ends on an odd decision
    cfg = tiny_cfg(total_steps=90, train_freq=train_freq, env=env)
    full = Trainer(cfg, 3, tmp_path / "a" / "run", tmp_path / "a" / "ckpt", fake_factory, progress=False)
    info_full = full.run()
    assert info_full["num_timesteps"] >= 90
    part_cfg = tiny_cfg(total_steps=30, train_freq=train_freq, env=env)
    part = Trainer(part_cfg, 3, tmp_path / "b" / "run", tmp_path / "b" / "ckpt", fake_factory, progress=False)
    info_part = part.run()
    stopped = info_part["num_timesteps"]
    assert 30 <= stopped < info_full["num_timesteps"]
    with pytest.raises(ValueError, match="--resume"):
        Trainer(cfg, 3, tmp_path / "b" / "run", tmp_path / "b" / "ckpt", fake_factory, progress=False).run()
    resumed = Trainer(cfg, 3, tmp_path / "b" / "run", tmp_path / "b" / "ckpt", fake_factory, progress=False)
    info_res = resumed.run(resume=True)
    assert info_res["num_timesteps"] == info_full["num_timesteps"]
    assert resumed.model._n_updates == full.model._n_updates
    assert torch.equal(actor_params(resumed), actor_params(full))
    assert torch.equal(resumed.model.log_ent_coef.detach(), full.model.log_ent_coef.detach())
    # same replay buffer content, same episode log and learning curve
    n = full.model.replay_buffer.pos
    assert np.array_equal(resumed.model.replay_buffer.actions[:n], full.model.replay_buffer.actions[:n])
    ep_a = read_csv(tmp_path / "a" / "run" / "train_episodes.csv")
    ep_b = read_csv(tmp_path / "b" / "run" / "train_episodes.csv")
    assert [r["return"] for r in ep_a] == [r["return"] for r in ep_b]
    cur_a = read_csv(tmp_path / "a" / "run" / "learning_curve.csv")
    cur_b = read_csv(tmp_path / "b" / "run" / "learning_curve.csv")
    assert [(r["step"], r["eval_return_mean"]) for r in cur_a] == [(r["step"], r["eval_return_mean"]) for r in cur_b]
    # two timing segments, the step counts chain
    segs = info_res["timing"]["segments"]
    assert segs[0]["start_step"] == 0 and segs[0]["end_step"] == stopped and segs[-1]["start_step"] == stopped


def test_shipped_files_and_policy_export(tmp_path):
    cfg = tiny_cfg("rl_rho", total_steps=25, eval_every=1000)
    tr = Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False)
    tr.run()
    rd = tmp_path / "run"
    for name in ("learning_curve.csv", "train_episodes.csv", "policy.pt", "policy.json", "run.json"):
        assert (rd / name).exists(), name
    curve = read_csv(rd / "learning_curve.csv")
    assert [r["step"] for r in curve] == [0.0]  # evaluations at multiples of eval_every only
    pol = agents.ExportedPolicy.load(rd / "policy.pt")
    obs = np.random.default_rng(0).normal(size=(5, 259)).astype(np.float32)
    sb3, _ = tr.model.predict(obs, deterministic=True)
    assert np.allclose(pol.act(obs), sb3, atol=1e-6)
    assert pol.act(obs).shape == (5, 3)
    run = json.loads((rd / "run.json").read_text())
    assert run["timing"]["decisions"] == tr.model.num_timesteps and run["timing"]["decisions_per_s"] > 0
    assert run_decisions(rd / "run.json") == tr.model.num_timesteps
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "nokey.json").write_text('{"config": {}}')
    for bad in ("missing.json", "bad.json", "nokey.json"):  # what the staging scripts treat as "no run"
        assert run_decisions(tmp_path / bad) is None, bad
    # a damaged policy file is refused with the file's name
    (rd / "policy.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="policy.pt"):
        agents.ExportedPolicy.load(rd / "policy.pt")


def test_basic_model_stays_frozen_during_sac_updates(tmp_path):
    bm = FakeBasicModel()
    before = {k: v.clone() for k, v in bm.state_dict().items()}

    def factory(cfg):
        return agents.make_env(cfg.method, cfg.env, cfg.wrapper, basic_model=bm, planner=FakePlanner())

    cfg = tiny_cfg(total_steps=40, eval_every=1000)
    tr = Trainer(cfg, 1, tmp_path / "run", tmp_path / "ckpt", factory, progress=False)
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
    tr = Trainer(cfg, 0, tmp_path / "run", tmp_path / "ckpt", fake_factory, progress=False)
    tr.model = tr._new_model(fake_factory(cfg))
    pol = agents.ExportedPolicy.from_sb3(tr.model)
    raw = pol.act(np.random.default_rng(1).normal(size=(20, 259)).astype(np.float32))
    lam = (raw[:, 2] + 1) / 2
    assert np.all(np.abs(lam - cfg.init_lambda) < 0.01)
    eta = 1.0 + (raw[:, 3] + 1) / 2 * 11.0  # discretise's η range [1, 12]
    assert np.all(np.abs(eta - 2.5) < 0.1)  # the middle of the band n = ⌊η⌋ = 2 of bc_rho


def test_cli_train_resume_and_evaluate_quick_mode(tmp_path, monkeypatch, capsys):
    """`train` / `train --resume` / `evaluate` through the CLI in quick mode (real env, rl: no RHO needed)."""
    monkeypatch.setenv("SELFEVO_QUICK", "1")
    rd, cd = tmp_path / "run", tmp_path / "root" / "rl" / "4" / "ckpt"
    common = ["--method", "rl", "--seed", "4", "--run-dir", str(rd), "--ckpt-dir", str(cd), "--no-progress",
              "--set", "env={decision_steps: 5, duration_s: 6.0}"]
    assert cli_train(common + ["--steps", "15"]) == 0
    first = json.loads((rd / "run.json").read_text())["num_timesteps"]
    with pytest.raises(ValueError, match="--resume"):
        cli_train(common + ["--steps", "30"])
    assert cli_train(common + ["--steps", "30", "--resume"]) == 0
    run = json.loads((rd / "run.json").read_text())
    assert run["num_timesteps"] >= 30 > first and len(run["timing"]["segments"]) == 2
    # train-status reads the checkpoint: decisions done, the last segment's rate, what is left
    st = train_status(tmp_path / "root", ["rl", "proposed"], [4], target=100, workers=1)
    rl, missing = st["runs"]
    assert rl["decisions"] == run["num_timesteps"] and rl["rate"] > 0 and "state.json" in missing["missing"]
    assert st["remaining_decisions"] == 100 - rl["decisions"] + 100
    # the run not started yet is counted at the rate of the one that has a rate (no proposed run has one)
    assert st["eta_estimated"] and st["eta_h"] == pytest.approx((200 - rl["decisions"]) / rl["rate"] / 3600)
    alone = train_status(tmp_path / "root", ["rl"], [4], target=100, workers=1)
    assert not alone["eta_estimated"] and alone["eta_h"] == pytest.approx((100 - rl["decisions"]) / rl["rate"] / 3600)
    none = train_status(tmp_path / "root", ["proposed"], [4, 5], target=100, workers=2)
    assert none["eta_h"] is None and none["remaining_decisions"] == 200
    capsys.readouterr()
    assert cli_train_status(["--root", str(tmp_path / "root"), "--methods", "rl", "--seeds", "4",
                               "--target", "100"]) == 0
    assert f"rl           4 {rl['decisions']:9d}" in capsys.readouterr().out
    out = tmp_path / "eval.json"
    assert cli_evaluate(["--method", "rl", "--episodes", "2", "--seed", "1000", "--out", str(out),
                           "--policy", str(rd / "policy.pt"), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    assert res["episodes"] == 2 and res["train_seeds"] == [4] and res["policy_steps"] == [run["num_timesteps"]]
    assert "rl:" in capsys.readouterr().out
    # the same evaluation, split per training seed and merged, equals the joint one
    out2 = tmp_path / "merged.json"
    assert cli_evaluate(["--merge", str(out), str(out), "--out", str(out2)]) == 0
    merged = json.loads(out2.read_text())
    assert merged["episodes_total"] == 4 and merged["train_seeds"] == [4, 4]
    assert merged["cumulative_reward"]["mean"] == pytest.approx(res["cumulative_reward"]["mean"])
    # keeping the first episode of each part: the 1-episode view
    assert cli_evaluate(["--merge", str(out), "--episodes", "1", "--out", str(out2)]) == 0
    one = json.loads(out2.read_text())
    assert one["episodes"] == 1 and [r["seed"] for r in one["episode_records"]] == [1000]
    assert one["cumulative_reward"]["mean"] == pytest.approx(res["episode_records"][0]["return"])


def test_checkpoint_has_no_pickle_and_damage_is_named(tmp_path):
    """The checkpoint is state_dicts (weights_only), npz without pickle and JSON; damaged files are named."""
    cfg = tiny_cfg("proposed", total_steps=25, eval_every=1000)
    ck = tmp_path / "ckpt"
    Trainer(cfg, 0, tmp_path / "run", ck, fake_factory, progress=False).run()
    assert sorted(p.name for p in ck.iterdir()) == sorted(CKPT_FILES)
    torch.load(ck / "sac.pt", weights_only=True)
    for name in ("buffer.npz", "rng.npz"):
        with np.load(ck / name, allow_pickle=False) as z:
            assert all(z[k].dtype != object for k in z.files)
    assert json.loads((ck / "state.json").read_text())["format"] == CKPT_FORMAT

    def resume():
        return Trainer(tiny_cfg("proposed", total_steps=40, eval_every=1000), 0, tmp_path / "run", ck,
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


def test_a_run_continues_only_with_the_rho_it_was_trained_with(tmp_path):
    """The RHO is part of the env's dynamics: the checkpoint and the policy JSON carry the full RHOConfig,
    the policy loads with it, and a checkpoint resumes only with the RHO it was trained with."""
    cfg = tiny_cfg("rl_rho", total_steps=25, eval_every=1000, rho={"margin_lat_m": 0.5})
    ck, rd = tmp_path / "ckpt", tmp_path / "run"
    Trainer(cfg, 0, rd, ck, fake_factory, progress=False).run()
    meta = json.loads((rd / "policy.json").read_text())
    assert meta["rho"] == agents.rho_record(RHOConfig(margin_lat_m=0.5))
    _, trained = agents.load_policy(rd / "policy.pt")
    assert trained == RHOConfig(margin_lat_m=0.5)
    assert json.loads((ck / "state.json").read_text())["rho"] == meta["rho"]
    with pytest.raises(UserError, match="different RHO.*margin_lat_m"):
        Trainer(tiny_cfg("rl_rho", total_steps=40, eval_every=1000), 0, rd, ck, fake_factory,
                progress=False).run(resume=True)
    same = tiny_cfg("rl_rho", total_steps=40, eval_every=1000, rho={"margin_lat_m": 0.5})
    assert Trainer(same, 0, rd, ck, fake_factory, progress=False).run(resume=True)["num_timesteps"] >= 40
    # a wrapped method's policy without its RHO is refused, naming the file
    meta = json.loads((rd / "policy.json").read_text())
    del meta["rho"]
    (rd / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(UserError, match="policy.json: no 'rho' block"):
        agents.load_policy(rd / "policy.pt")


def test_a_checkpoint_resumes_at_the_default_of_a_field_it_predates(tmp_path):
    """A config field the checkpoint has no record of ran at its default: resuming with the default
    continues, with another value it is refused, naming the field."""
    cfg = tiny_cfg("rl_rho", total_steps=25, eval_every=1000)
    ck, rd = tmp_path / "ckpt", tmp_path / "run"
    Trainer(cfg, 0, rd, ck, fake_factory, progress=False).run()
    state = json.loads((ck / "state.json").read_text())
    del state["cfg"]["basic_model"]
    (ck / "state.json").write_text(json.dumps(state))
    with pytest.raises(UserError, match="different config.*basic_model"):
        Trainer(tiny_cfg("rl_rho", total_steps=40, eval_every=1000, basic_model="other.pt"), 0, rd, ck,
                fake_factory, progress=False).run(resume=True)
    assert Trainer(tiny_cfg("rl_rho", total_steps=40, eval_every=1000), 0, rd, ck, fake_factory,
                   progress=False).run(resume=True)["num_timesteps"] >= 40


def test_a_proposed_policy_records_its_basic_model(tmp_path):
    """The policy JSON of a proposed run names the basic model it mixed with by sha256."""
    class Named(FakeBasicModel):
        weights_sha256 = "ab" * 32

    def factory(cfg):
        return agents.make_env(cfg.method, cfg.env, cfg.wrapper, basic_model=Named(), planner=FakePlanner())

    rd = tmp_path / "run"
    Trainer(tiny_cfg("proposed", total_steps=25, eval_every=1000), 0, rd, tmp_path / "ckpt", factory,
            progress=False).run()
    assert json.loads((rd / "policy.json").read_text())["basic_model_sha256"] == "ab" * 32
