"""Chapter 2 — behavioural cloning of the basic model (paper Sec. IV.B): the training loop, the checkpoint
it writes and the ``train-bc`` command.

:func:`train_bc` fits a :mod:`selfevo_lite.bc.basic_model` network (transformer or MLP baseline) to the
demonstration log's labels ã = [v_f, d_f] (:class:`BCTrainConfig`: split by episode, AdamW with cosine decay,
early stopping on the validation loss); :func:`save_model` writes ``<path>`` (state_dict) and ``<path>.json``,
which :func:`selfevo_lite.bc.basic_model.load_basic_model` reads back; :func:`cli_train_bc` is
``python -m selfevo_lite train-bc``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from tqdm.auto import tqdm

from selfevo_lite import manifest, paths
from selfevo_lite.bc import demos
from selfevo_lite.bc.basic_model import ACTION_HISTORY, DEFAULT_PATHS, BasicModelConfig, Normalised, build_model
from selfevo_lite.config import (ArgumentParser, check, finite, from_dict, non_negative_int, output_file, positive_float,
                                 positive_int)
from selfevo_lite.config import asdict as cfg_asdict


# ----------------------------------------------------------------------------------------- training
@dataclass
class BCTrainConfig:
    """Behavioural-cloning training.

    | field | meaning |
    |---|---|
    | seed | seeds the episode split, the initialisation and the batch order |
    | horizon_s | label horizon T_c, s |
    | val_fraction | fraction of *episodes* held out for validation (split by episode, never by record) |
    | batch_size | records per gradient step |
    | lr | AdamW learning rate (cosine decay over max_steps) |
    | weight_decay | AdamW weight decay |
    | max_steps | gradient-step budget |
    | eval_every | steps between validation passes (early stopping looks at these) |
    | patience | stop after this many validation passes without improvement; best weights are kept |
    | threads | torch CPU threads |
    | max_train_episodes | use only the first k training episodes (0 = all): the overfitting exercise |
    """

    seed: int = 0
    horizon_s: float = demos.DEFAULT_HORIZON_S
    val_fraction: float = 0.2
    batch_size: int = 128
    lr: float = 2e-3
    weight_decay: float = 1e-4
    max_steps: int = 2500
    eval_every: int = 100
    patience: int = 8
    threads: int = 1
    max_train_episodes: int = 0

    def __post_init__(self) -> None:
        n = type(self).__name__
        for f in ("batch_size", "max_steps", "eval_every", "patience", "threads"):
            v = getattr(self, f)
            check(isinstance(v, int) and v >= 1, n, f, v, "an integer >= 1")
        check(isinstance(self.seed, int), n, "seed", self.seed, "an integer")
        check(isinstance(self.max_train_episodes, int) and self.max_train_episodes >= 0, n,
              "max_train_episodes", self.max_train_episodes, "an integer >= 0")
        check(finite(self.horizon_s) and self.horizon_s > 0, n, "horizon_s", self.horizon_s, "seconds > 0")
        check(finite(self.val_fraction) and 0 < self.val_fraction < 1, n, "val_fraction", self.val_fraction,
              "a fraction in (0, 1)")
        check(finite(self.lr) and self.lr > 0, n, "lr", self.lr, "a positive number")
        check(finite(self.weight_decay) and self.weight_decay >= 0, n, "weight_decay", self.weight_decay, ">= 0")


def split_episodes(episode_ids: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded split of the *episode ids* into (train_ids, val_ids); at least one of each."""
    ids = np.unique(np.asarray(episode_ids))
    if ids.size < 2:
        raise ValueError(f"split_episodes: need at least 2 episodes to split by episode, got {ids.size}")
    perm = np.random.default_rng(seed).permutation(ids)
    n_val = int(min(max(1, round(val_fraction * ids.size)), ids.size - 1))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


@dataclass
class TrainResult:
    """What :func:`train_bc` returns: the best model (eval mode) and the record for its JSON."""

    model: Normalised
    history: dict[str, list[float]]
    metrics: dict[str, Any]
    split: dict[str, list[int]]
    train_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)


def mae(model: Normalised, obs: np.ndarray, labels: np.ndarray, batch: int = 4096) -> np.ndarray:
    """Mean absolute error per label component [v_f m/s, d_f m] of ``model`` on (obs, labels)."""
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(obs), batch):
            out.append(model(torch.from_numpy(obs[i:i + batch])).numpy())
    pred = np.concatenate(out) if out else np.zeros((0, 2), np.float32)
    return np.abs(pred - labels).mean(axis=0)


def train_bc(log: demos.DemoLog, model_cfg: BasicModelConfig | dict | None = None,
             cfg: BCTrainConfig | dict | None = None, progress: bool = True) -> TrainResult:
    """Behavioural cloning of ã = [v_f, d_f] on a demonstration log (MSE on normalised labels).

    Split by episode (``cfg.val_fraction``), AdamW with cosine decay, validation every ``eval_every``
    steps, early stopping with ``patience``, best-validation weights restored. Seeded by ``cfg.seed``.
    """
    cfg = cfg if isinstance(cfg, BCTrainConfig) else from_dict(BCTrainConfig, cfg or {})
    mcfg = model_cfg if isinstance(model_cfg, BasicModelConfig) else from_dict(BasicModelConfig, model_cfg or {})
    torch.set_num_threads(cfg.threads)
    (x_tr, y_tr, x_va, y_va), (tr_ids, va_ids) = _split(log, cfg)

    torch.manual_seed(cfg.seed)
    model = build_model(mcfg)
    model.set_label_stats(y_tr.mean(0), y_tr.std(0))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    warmup = max(1, min(100, cfg.max_steps // 10))  # linear warm-up, then cosine decay to 0 at max_steps
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda k: 0.5 * (1 + math.cos(math.pi * min(k, cfg.max_steps) / cfg.max_steps)) * min(1.0, (k + 1) / warmup))
    xt, yt = torch.from_numpy(x_tr), torch.from_numpy(y_tr)
    yn = (yt - model.y_mean) / model.y_std
    gen = torch.Generator().manual_seed(cfg.seed)

    hist: dict[str, list[float]] = {"step": [], "train_loss": [], "val_loss": [], "val_mae_v": [], "val_mae_d": []}
    best = (math.inf, None, 0)
    bad, run_loss, run_n = 0, 0.0, 0
    t0 = time.perf_counter()
    bar = _tqdm(cfg.max_steps, f"train-bc {mcfg.kind}", progress)
    perm, pos = torch.randperm(len(xt), generator=gen), 0
    step = 0
    for step in range(1, cfg.max_steps + 1):
        model.train()
        if pos + cfg.batch_size > len(perm):
            perm, pos = torch.randperm(len(xt), generator=gen), 0
        bi = perm[pos:pos + cfg.batch_size]
        pos += cfg.batch_size
        loss = F.mse_loss(model.forward_normalised(xt[bi]), yn[bi])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        run_loss += loss.item() * len(bi)
        run_n += len(bi)
        bar.update(1)
        if step % cfg.eval_every == 0 or step == cfg.max_steps:
            m = mae(model, x_va, y_va)
            vl = _norm_mse(model, x_va, y_va)
            hist["step"].append(step)
            hist["train_loss"].append(run_loss / run_n)
            hist["val_loss"].append(vl)
            hist["val_mae_v"].append(float(m[0]))
            hist["val_mae_d"].append(float(m[1]))
            run_loss, run_n = 0.0, 0
            bar.set_postfix(val_loss=f"{vl:.4f}", mae_v=f"{m[0]:.3f}", mae_d=f"{m[1]:.3f}")
            if vl < best[0] - 1e-6:
                best, bad = (vl, {k: v.detach().clone() for k, v in model.state_dict().items()}, step), 0
            else:
                bad += 1
                if bad >= cfg.patience:
                    break
    bar.close()
    train_time = time.perf_counter() - t0
    if best[1] is not None:
        model.load_state_dict(best[1])
    model.eval()
    metrics = _final_metrics(model, x_tr, y_tr, x_va, y_va, best_step=int(best[2]), steps_run=int(step))
    return TrainResult(model, hist, metrics, {"train": [int(i) for i in tr_ids], "val": [int(i) for i in va_ids]},
                       train_time)


def _split(log: demos.DemoLog, cfg: BCTrainConfig) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, np.ndarray]]:
    """``(x_tr, y_tr, x_va, y_va), (train episode ids, validation episode ids)``: the log's labelled records
    split by episode (:func:`split_episodes`), the training episodes capped at ``max_train_episodes``."""
    obs, lab, ep = demos.labels_for(log, cfg.horizon_s)
    if len(obs) == 0:
        raise ValueError(f"train_bc: no labelled records (episodes shorter than T_c = {cfg.horizon_s} s?)")
    tr_ids, va_ids = split_episodes(ep, cfg.val_fraction, cfg.seed)
    if cfg.max_train_episodes:
        tr_ids = tr_ids[:cfg.max_train_episodes]
    tr, va = np.isin(ep, tr_ids), np.isin(ep, va_ids)
    return (obs[tr], lab[tr], obs[va], lab[va]), (tr_ids, va_ids)


def _final_metrics(model: Any, x_tr: np.ndarray, y_tr: np.ndarray, x_va: np.ndarray, y_va: np.ndarray, *,
                   best_step: int, steps_run: int) -> dict:
    """The trained model's MAE (m/s, m) on validation and training records, beside the constant
    predictor's (the training mean) and the run's sizes."""
    m_va, m_tr = mae(model, x_va, y_va), mae(model, x_tr, y_tr)
    return {"val_mae_v_mps": float(m_va[0]), "val_mae_d_m": float(m_va[1]),
            "train_mae_v_mps": float(m_tr[0]), "train_mae_d_m": float(m_tr[1]),
            "best_step": best_step, "steps_run": steps_run, "n_params": model.n_params(),
            "n_train_records": int(len(x_tr)), "n_val_records": int(len(x_va)),
            "baseline_val_mae_v_mps": float(np.abs(y_va[:, 0] - y_tr[:, 0].mean()).mean()),
            "baseline_val_mae_d_m": float(np.abs(y_va[:, 1] - y_tr[:, 1].mean()).mean())}


def _norm_mse(model: Normalised, x: np.ndarray, y: np.ndarray) -> float:
    with torch.inference_mode():
        xt, yt = torch.from_numpy(x), torch.from_numpy(y)
        return float(F.mse_loss(model.forward_normalised(xt), (yt - model.y_mean) / model.y_std))


def _tqdm(total: int, desc: str, enable: bool):
    return tqdm(total=total, desc=desc, disable=not enable, leave=False, mininterval=1.0)


# ------------------------------------------------------------------------------------------- save
def save_model(result: TrainResult, path: str | Path, command: str, data_path: str | Path,
               cfg: BCTrainConfig, record: bool = True) -> dict:
    """Write ``<path>`` (state_dict) and ``<path>.json``; record both in data/MANIFEST when under data/."""
    path = Path(path)
    model = result.model
    with manifest.atomic_path(path) as tmp:
        torch.save({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}, tmp)
    meta = {
        "kind": model.cfg.kind,
        "model_config": cfg_asdict(model.cfg),
        "train_config": cfg_asdict(cfg),
        "label_stats": {"mean": model.y_mean.tolist(), "std": model.y_std.tolist(),
                        "components": ["v_f_mps", "d_f_m"]},
        "weights_file": path.name,
        "weights_sha256": manifest.sha256_of(path),
        "data_file": _rel(Path(data_path)),
        "data_sha256": manifest.sha256_of(data_path),
        "metrics": result.metrics,
        "history": result.history,
        "split": result.split,
        "train_time_s": result.train_time_s,
        "provenance": manifest.provenance(command, cfg.seed),
    }
    jpath = path.with_suffix(".json")
    manifest.dump_json(meta, jpath)
    if record and _under_data(path):
        manifest.record(path, command)
        manifest.record(jpath, command)
    return meta


def _under_data(p: Path) -> bool:
    try:
        p.resolve().relative_to(paths.DATA)
        return True
    except ValueError:
        return False


def _rel(p: Path) -> str:
    try:
        return p.resolve().relative_to(paths.ROOT).as_posix()
    except ValueError:
        return str(p)


# ---------------------------------------------------------------------------------------------- CLI
def cli_train_bc(argv: list[str]) -> int:
    """Train the basic model (transformer, or the MLP baseline) on the demonstration log and ship it."""
    p = ArgumentParser(prog="python -m selfevo_lite train-bc", description=cli_train_bc.__doc__)
    p.add_argument("--model", choices=("transformer", "mlp"), default="transformer")
    p.add_argument("--demos", type=Path, default=demos.DEFAULT_DEMOS, help="demonstration log (.npz)")
    p.add_argument("--out", type=output_file, default=None,
                   help="checkpoint path (default data/models/<basic|mlp>_model.pt; quick mode runs_local/quick_*.pt)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--steps", type=positive_int, default=None,
                   help=f"gradient steps (default {BCTrainConfig.max_steps}; quick mode 300)")
    p.add_argument("--quick", action="store_true", help="a few hundred steps (also on with SELFEVO_QUICK=1)")
    p.add_argument("--threads", type=positive_int, default=BCTrainConfig.threads,
                   help="torch CPU threads (1 is fastest when other jobs share the 2 cores)")
    p.add_argument("--horizon", type=positive_float, default=demos.DEFAULT_HORIZON_S, help="label horizon T_c, s")
    p.add_argument("--neutral-features", default="",
                   help="comma-separated ego features hidden from the model, or 'action_history' for "
                        + ",".join(ACTION_HISTORY))
    p.add_argument("--no-record", action="store_true", help="do not write data/MANIFEST lines")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    quick = a.quick or paths.quick()
    steps = a.steps or (300 if quick else BCTrainConfig.max_steps)
    cfg = BCTrainConfig(seed=a.seed, max_steps=steps, threads=a.threads, horizon_s=a.horizon,
                      eval_every=50 if quick else BCTrainConfig.eval_every)
    out = a.out or (paths.ROOT / "runs_local" / f"quick_{DEFAULT_PATHS[a.model].name}" if quick
                    else DEFAULT_PATHS[a.model])
    manifest.refuse_unforced(out, a.force, "--out" if a.out else "output", f"e.g. --out runs_local/{Path(out).name}")
    log = demos.load_demos(a.demos)
    cmd = "python -m selfevo_lite train-bc " + " ".join(argv)
    neutral = ACTION_HISTORY if a.neutral_features == "action_history" else \
        tuple(f for f in a.neutral_features.split(",") if f)
    res = train_bc(log, BasicModelConfig(kind=a.model, neutral_features=neutral), cfg)
    save_model(res, out, cmd.strip(), a.demos, cfg, record=not a.no_record)
    m = res.metrics
    print(json.dumps({"model": a.model, "out": str(out), "n_params": m["n_params"],
                      "val_mae_v_mps": round(m["val_mae_v_mps"], 4), "val_mae_d_m": round(m["val_mae_d_m"], 4),
                      "best_step": m["best_step"], "steps_run": m["steps_run"],
                      "train_time_s": round(res.train_time_s, 1)}, indent=1))
    return 0
