"""Where each training run stands: decisions, rate, newest evaluation and the hours left (``train-status``).

Reads only checkpoint bookkeeping (``state.json``), so it runs beside a training without disturbing it.

| function | returns |
|---|---|
| :func:`train_status` | one row per (method, seed) and the estimate of the wall time left |
| :func:`cli_train_status` | the ``train-status`` subcommand (a table, or ``--json``) |
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from selfevo_lite import agents
from selfevo_lite.config import ArgumentParser, non_negative_int, positive_int
from selfevo_lite.train.training import LOCAL_RUNS, read_checkpoint_state, segment_timing
from selfevo_lite.train_config import BOOK_SEEDS, BOOK_STEPS


def train_status(root: str | Path | None = None, methods: tuple[str, ...] | list[str] = agents.LEARNED,
                 seeds: tuple[int, ...] | list[int] = BOOK_SEEDS, target: int = BOOK_STEPS,
                 workers: int = 2) -> dict:
    """Where each training run stands, read from its checkpoint's ``state.json`` (nothing is loaded or run).

    Args:
        root: the checkpoint root (:data:`LOCAL_RUNS`, i.e. ``$SELFEVO_CKPT`` or ``runs_local/``); runs are
            read from ``<root>/<method>/<seed>/ckpt``.
        methods, seeds: the runs to look at.
        target: decisions each run should reach (200k for the book).
        workers: runs trained at the same time, one core each, for the estimate of the wall time left.

    Returns:
        ``{"runs": [...], "remaining_decisions", "eta_h"}``. Each run has ``decisions`` (env steps done),
        ``rate`` (decisions/s over its checkpointed segments, as in ``run.json``'s timing: evaluations and
        pauses included; None before a segment), ``wall_h`` (training hours so far), ``last_eval`` (the newest periodic evaluation:
        step, mean return, success rate), ``first_eval_return`` and ``min_eval_return`` (over the curve),
        or ``missing`` with the reason. ``eta_h`` = Σ remaining/rate ÷ workers (hours). A run without a
        rate of its own (not started, or no segment yet) is counted at the mean rate of the same method's
        runs that have one, else of all runs that have one, and ``eta_estimated`` is then True; ``eta_h``
        is None when no run has a rate.
    """
    root = Path(root) if root is not None else LOCAL_RUNS
    runs, left = [], []  # left[i]: decisions run i still needs
    for m in methods:
        for s in seeds:
            row: dict[str, Any] = {"method": m, "seed": int(s), "rate": None}
            runs.append(row)
            try:
                st = read_checkpoint_state(root / m / str(int(s)) / "ckpt")
            except ValueError as exc:
                row["missing"] = str(exc)
                left.append(int(target))
                continue
            _, wall, rate = segment_timing(st.get("segments", []))
            curve = st.get("curve", [])
            rets = [c["eval_return_mean"] for c in curve]
            left.append(max(0, target - int(st["num_timesteps"])))
            row.update(decisions=int(st["num_timesteps"]), rate=rate, wall_h=wall / 3600,
                       last_eval=({k: curve[-1][k] for k in ("step", "eval_return_mean", "success_rate")}
                                  if curve else None),
                       first_eval_return=rets[0] if rets else None, min_eval_return=min(rets) if rets else None)
    known = [r for r in runs if r["rate"]]
    cpu_s, estimated = 0.0, False
    for r, n in zip(runs, left):
        if not n:
            continue
        rate = r["rate"]
        if not rate:
            same = [k["rate"] for k in known if k["method"] == r["method"]] or [k["rate"] for k in known]
            rate, estimated = (sum(same) / len(same) if same else None), True
        cpu_s += n / rate if rate else math.nan
    return {"root": str(root), "target": int(target), "workers": int(workers), "runs": runs,
            "remaining_decisions": sum(left), "eta_estimated": estimated,
            "eta_h": None if math.isnan(cpu_s) else cpu_s / 3600 / max(1, int(workers))}


def cli_train_status(argv: list[str]) -> int:
    """Print where each training run stands (decisions, rate, newest evaluation) and the hours left."""
    p = ArgumentParser(prog="python -m selfevo_lite train-status", description=cli_train_status.__doc__)
    p.add_argument("--root", default=None, help="checkpoint root (default $SELFEVO_CKPT or runs_local/)")
    p.add_argument("--methods", nargs="+", default=list(agents.LEARNED), choices=agents.LEARNED)
    p.add_argument("--seeds", type=non_negative_int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--target", type=positive_int, default=BOOK_STEPS, help="decisions per run (default %(default)s)")
    p.add_argument("--workers", type=positive_int, default=2, help="runs trained at once, for the estimate")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    a = p.parse_args(argv)
    if a.root is not None and not Path(a.root).is_dir():
        p.error(f"--root {a.root}: not a folder; expected the checkpoint root a sweep or train wrote (runs_local/)")
    st = train_status(a.root, a.methods, a.seeds, a.target, a.workers)
    if a.json:
        print(json.dumps(st, indent=1))
        return 0
    print(f"checkpoints in {st['root']}, target {st['target']} decisions per run")
    print(f"{'method':9s} {'seed':>4s} {'decisions':>9s} {'dec/s':>6s} {'hours':>6s} {'eval@step':>9s} "
          f"{'return':>8s} {'success':>7s} {'first':>8s} {'min':>8s}")
    for r in st["runs"]:
        if "missing" in r:
            print(f"{r['method']:9s} {r['seed']:4d}  missing: {r['missing']}")
            continue
        ev = r["last_eval"] or {}
        fmt = lambda v, f: format(v, f) if v is not None else "-"  # noqa: E731
        print(f"{r['method']:9s} {r['seed']:4d} {r['decisions']:9d} {fmt(r['rate'], '6.1f')} {r['wall_h']:6.2f} "
              f"{fmt(ev.get('step'), '9d')} {fmt(ev.get('eval_return_mean'), '8.2f')} "
              f"{fmt(ev.get('success_rate'), '7.2f')} {fmt(r['first_eval_return'], '8.2f')} "
              f"{fmt(r['min_eval_return'], '8.2f')}")
    eta = st["eta_h"]
    print(f"{st['remaining_decisions']} decisions left; "
          + (f"about {eta:.1f} h with {st['workers']} workers" if eta is not None else "time left unknown")
          + (" (runs without a rate of their own counted at their method's, or else all runs', mean rate)"
             if eta is not None and st["eta_estimated"] else ""))
    return 0
