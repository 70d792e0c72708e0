"""Chapter 2 — the transformer basic model: attention, shapes, the pre-LN block, training, checkpoints."""

import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from selfevo_lite import manifest, paths
from selfevo_lite.bc import basic_model, bc_training
from selfevo_lite.bc import demos

torch.set_num_threads(1)


def test_own_attention_matches_torch():
    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(3, 4, 28, 16, generator=g) for _ in range(3))
    theta, w = basic_model.scaled_dot_product_attention(q, k, v)
    torch.testing.assert_close(theta, F.scaled_dot_product_attention(q, k, v), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(w.sum(-1), torch.ones(3, 4, 28))


def test_shapes_and_token_layout():
    m = basic_model.BasicModel().eval()
    c = m.cfg
    assert c.n_tokens == 1 + 1 + 2 + 24
    s = torch.rand(5, 259)
    z = m.tokenizer(s)
    assert z.shape == (5, 28, c.d_model)
    y, maps = m.encode(s)
    assert y.shape == (5, 28, c.d_model) and len(maps) == c.n_layers
    assert maps[0].shape == (5, c.n_heads, 28, 28)
    assert m(s).shape == (5, 2)
    assert m.predict(np.random.rand(259)).shape == (2,)
    assert m.predict(np.random.rand(7, 259)).shape == (7, 2)
    att = m.attention_maps(np.random.rand(259))
    assert att.shape == (c.n_layers, c.n_heads, 28, 28)
    np.testing.assert_allclose(att.sum(-1), 1.0, atol=1e-5)
    assert m.tokenizer.token_names()[:4] == ["readout", "ego", "navi0", "navi1"]
    assert 20_000 < m.n_params() <= 500_000
    with pytest.raises(ValueError, match=r"\(259,\)"):
        m.predict(np.zeros(258))


def test_tokenizer_uses_the_right_slices():
    """Changing lidar sector k only changes token 4 + k before attention."""
    m = basic_model.BasicModel().eval()
    s = torch.rand(1, 259)
    s2 = s.clone()
    s2[0, 19 + 30: 19 + 40] += 1.0  # sector 3 = rays 30..39
    d = (m.tokenizer(s2) - m.tokenizer(s)).abs().sum(-1)[0]
    assert torch.nonzero(d).flatten().tolist() == [4 + 3]


def test_encoder_block_is_the_papers_pre_ln_form():
    torch.manual_seed(0)
    blk = basic_model.EncoderBlock(32, 4, 2.0).eval()
    z = torch.randn(2, 10, 32)
    out, _ = blk(z)
    z1 = blk.msa(blk.ln1(z))[0] + z            # z'_l = MSA(LN(z_{l-1})) + z_{l-1}
    z2 = blk.mlp(blk.ln2(z1)) + z1             # z_l = MLP(LN(z'_l)) + z'_l
    torch.testing.assert_close(out, z2)
    m = basic_model.BasicModel({"d_model": 32, "n_heads": 4, "n_layers": 1}).eval()
    s = torch.rand(3, 259)
    y, _ = m.encode(s)
    torch.testing.assert_close(y, m.ln_f(m.blocks[0](m.tokenizer(s))[0]))  # y = LN(z_L)


def test_config_validation():
    with pytest.raises(ValueError, match="d_model"):
        basic_model.BasicModelConfig(d_model=30, n_heads=4)
    with pytest.raises(ValueError, match="n_lidar_tokens"):
        basic_model.BasicModelConfig(n_lidar_tokens=7)
    with pytest.raises(ValueError, match="unknown config key"):
        basic_model.BasicModel({"width": 3})
    with pytest.raises(ValueError, match="val_fraction"):
        bc_training.BCTrainConfig(val_fraction=1.5)


def _synthetic_log(n_ep=16, n=40, seed=0):
    """A log whose labels are learnable: speed / y ramps encoded in the ego features."""
    rng = np.random.default_rng(seed)
    parts = []
    for e in range(n_ep):
        v = np.clip(rng.uniform(2, 18) + np.cumsum(rng.normal(0, 0.2, n)), 0, 20)
        y = np.clip(rng.uniform(-1, 9) + np.cumsum(rng.normal(0, 0.05, n)), -1.5, 9.5)
        obs = rng.random((n, 259), dtype=np.float32) * 0.1 + 0.45
        obs[:, 0] = (y + 2) / 12
        obs[:, 3] = v / 20
        parts.append(demos.DemoLog(obs=obs, x=np.cumsum(v) * 0.1, y=y, speed=v, heading=np.zeros(n),
                                   t=np.arange(n) * 0.1, episode=np.full(n, e), action=np.zeros((n, 2)),
                                   ped_gap_m=np.full(n, demos.NO_PEDESTRIAN_M)))
    return demos.DemoLog.concatenate(parts)


@pytest.mark.parametrize("kind", ["transformer", "mlp"])
def test_training_reduces_loss_and_splits_by_episode(kind):
    log = _synthetic_log()
    mcfg = {"kind": kind, "d_model": 16, "n_heads": 2, "n_layers": 1, "mlp_hidden": [32]}
    res = bc_training.train_bc(log, mcfg, {"max_steps": 200, "eval_every": 20, "batch_size": 64, "lr": 1e-2,
                                  "patience": 100, "horizon_s": 0.5}, progress=False)
    h = res.history
    assert h["train_loss"][-1] < 0.5 * h["train_loss"][0]
    assert min(h["val_loss"]) < h["val_loss"][0]
    assert not set(res.split["train"]) & set(res.split["val"])
    assert res.metrics["val_mae_v_mps"] < res.metrics["baseline_val_mae_v_mps"]
    assert not res.model.training


def test_split_is_seeded_and_by_episode():
    ep = np.repeat(np.arange(10), 5)
    a = bc_training.split_episodes(ep, 0.2, 3)
    b = bc_training.split_episodes(ep, 0.2, 3)
    assert [x.tolist() for x in a] == [x.tolist() for x in b]
    assert len(a[1]) == 2 and len(a[0]) == 8
    with pytest.raises(ValueError, match="2 episodes"):
        bc_training.split_episodes(np.zeros(5), 0.2, 0)


def _save_tiny(tmp_path):
    log = _synthetic_log(n_ep=3, n=40)
    d = demos.save_demos(log, tmp_path / "d.npz")
    cfg = bc_training.BCTrainConfig(max_steps=5, eval_every=5, batch_size=16, horizon_s=0.5)
    res = bc_training.train_bc(log, {"d_model": 16, "n_heads": 2, "n_layers": 1}, cfg, progress=False)
    p = tmp_path / "m.pt"
    bc_training.save_model(res, p, "test", d, cfg)
    return p, res


def test_a_model_is_found_by_its_sha256(tmp_path):
    """model_with_sha256: the checkpoint in a folder with that sha256, else an error listing what is there;
    a loaded model carries its sha256 (policies record it)."""
    p, _ = _save_tiny(tmp_path)
    sha = manifest.sha256_of(p)
    assert basic_model.model_with_sha256(sha, tmp_path) == p
    assert basic_model.load_basic_model(p).weights_sha256 == sha
    with pytest.raises(basic_model.CheckpointError, match=r"no model checkpoint with sha256 000000000000.*m\.pt"):
        basic_model.model_with_sha256("0" * 64, tmp_path)


def test_save_load_roundtrip_frozen(tmp_path):
    p, res = _save_tiny(tmp_path)
    m = basic_model.load_basic_model(p)
    x = np.random.rand(4, 259).astype(np.float32)
    np.testing.assert_allclose(m.predict(x), res.model.predict(x), atol=1e-6)
    assert not m.training and not any(q.requires_grad for q in m.parameters())
    meta = json.loads(p.with_suffix(".json").read_text())
    assert meta["weights_sha256"] == manifest.sha256_of(p) and meta["label_stats"]["components"] == ["v_f_mps", "d_f_m"]


def test_corrupted_truncated_missing_checkpoint_raise_naming_the_file(tmp_path):
    p, _ = _save_tiny(tmp_path)
    raw = p.read_bytes()
    with pytest.raises(basic_model.CheckpointError, match="nothere.pt.*not found"):
        basic_model.load_basic_model(tmp_path / "nothere.pt")
    p.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(basic_model.CheckpointError, match=r"m\.pt.*corrupted or truncated"):
        basic_model.load_basic_model(p)
    b = bytearray(raw)
    b[-200] ^= 0xFF
    p.write_bytes(bytes(b))
    with pytest.raises(basic_model.CheckpointError, match=r"m\.pt.*sha256"):
        basic_model.load_basic_model(p)
    # a consistent hash but garbage bytes: torch.load itself must fail with a clear error
    p.write_bytes(b"not a zip" * 10)
    meta = json.loads(p.with_suffix(".json").read_text())
    meta["weights_sha256"] = manifest.sha256_of(p)
    p.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(basic_model.CheckpointError, match=r"m\.pt.*corrupted or truncated"):
        basic_model.load_basic_model(p)
    p.with_suffix(".json").unlink()
    with pytest.raises(basic_model.CheckpointError, match=r"m\.json.*not found"):
        basic_model.load_basic_model(p)


# --------------------------------------------------------------------------------- shipped models
@pytest.mark.parametrize("kind", ["transformer", "mlp"])
def test_shipped_checkpoint_loads_and_reproduces_its_val_mae(kind):
    path = basic_model.DEFAULT_PATHS[kind]
    m = basic_model.load_basic_model(path)  # checks sha256 against its JSON and data/MANIFEST
    meta = basic_model.read_model_json(path)
    assert meta["kind"] == kind and meta["data_sha256"] == manifest.sha256_of(demos.DEFAULT_DEMOS)
    for f in (path, path.with_suffix(".json")):
        assert manifest.read()[f.relative_to(paths.DATA).as_posix()]["sha256"] == manifest.sha256_of(f)
    log = demos.load_demos()
    obs, lab, ep = demos.labels_for(log, meta["train_config"]["horizon_s"])
    va = np.isin(ep, meta["split"]["val"])
    err = np.abs(m.predict(obs[va]) - lab[va]).mean(0)
    assert err[0] == pytest.approx(meta["metrics"]["val_mae_v_mps"], rel=1e-4, abs=1e-5)
    assert err[1] == pytest.approx(meta["metrics"]["val_mae_d_m"], rel=1e-4, abs=1e-5)
    assert err[0] < 0.5 * meta["metrics"]["baseline_val_mae_v_mps"]  # learnt something real
    assert meta["train_time_s"] > 0 and meta["provenance"]["command"].startswith("python -m selfevo_lite train-bc")
    if kind == "transformer":
        assert isinstance(basic_model.BasicModel.load(), basic_model.BasicModel)


def test_cli_quick_mode_trains_a_few_hundred_steps(tmp_path):
    from selfevo_lite.cli import main

    out = tmp_path / "q.pt"
    assert main(["train-bc", "--quick", "--model", "mlp", "--out", str(out), "--steps", "60"]) == 0
    meta = basic_model.read_model_json(out)
    assert meta["metrics"]["steps_run"] <= 60 and basic_model.load_basic_model(out).predict(np.zeros(259)).shape == (2,)


def test_neutral_features_hide_the_action_history():
    m = basic_model.BasicModel({"neutral_features": ["last_accel", "last_steer"]}).eval()
    s = torch.rand(2, 259)
    s2 = s.clone()
    s2[:, 5:7] = torch.rand(2, 2)  # last_accel, last_steer
    torch.testing.assert_close(m(s), m(s2))
    s2[:, 3] += 0.1  # speed is still seen
    assert not torch.allclose(m(s), m(s2))
    with pytest.raises(ValueError, match="neutral_features"):
        basic_model.BasicModelConfig(neutral_features=("speedd",))
    from selfevo_lite.cli import main

    with pytest.raises(SystemExit) as e:
        main(["train-bc", "--help"])
    assert e.value.code == 0


def test_training_is_seeded_and_reproducible():
    log = _synthetic_log(n_ep=4, n=30)
    runs = [bc_training.train_bc(log, {"d_model": 16, "n_heads": 2, "n_layers": 1},
                        {"max_steps": 15, "eval_every": 5, "batch_size": 32, "horizon_s": 0.5, "seed": s},
                        progress=False) for s in (1, 1, 2)]
    sd = [r.model.state_dict() for r in runs]
    assert all(torch.equal(sd[0][k], sd[1][k]) for k in sd[0])
    assert not all(torch.equal(sd[0][k], sd[2][k]) for k in sd[0])


def test_a_damaged_basic_model_is_a_one_line_error_on_the_command_line(tmp_path, capsys):
    """A command that needs the basic model and finds it damaged exits 2 with one line naming the file."""
    from selfevo_lite.cli import main

    bad = tmp_path / "basic_model.pt"
    bad.write_bytes(b"not a checkpoint")
    (tmp_path / "basic_model.json").write_text(json.dumps({"weights_sha256": manifest.sha256_of(bad)}))
    assert main(["evaluate", "--method", "bc_rho", "--basic-model", str(bad), "--episodes", "1",
                 "--out", str(tmp_path / "x.json"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "basic_model.pt" in err[0], err
