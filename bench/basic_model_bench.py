"""Bench (chapter 2): inference latency of the shipped basic model for ONE state on ONE CPU thread, and the
training time recorded in the shipped model's JSON (goals: ≤ 1 ms median latency, ≤ 10 min training).

    python bench/basic_model_bench.py                 # prints JSON
    python bench/basic_model_bench.py --out FILE      # also writes it to FILE
    python bench/basic_model_bench.py --retrain       # also re-times `train-bc` (both models, minutes)

Latency is measured through the public call the SAC wrapper makes, ``model.predict(obs)`` with obs a
(259,) float32 numpy array (so it includes the numpy↔torch conversion), after a warm-up, over a set of
real demonstration states. Nothing is written under data/: ``--retrain`` trains into the git-ignored
``runs_local/``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from selfevo_lite import manifest, paths
from selfevo_lite.bc.basic_model import DEFAULT_PATHS, load_basic_model, read_model_json
from selfevo_lite.bc.demos import load_demos


def latency(model, states: list[np.ndarray], n: int, warmup: int = 200) -> dict:
    """Per-call latency of ``model.predict(state)`` over ``n`` calls (ms: median, p90, p99, mean)."""
    for i in range(warmup):
        model.predict(states[i % len(states)])
    ts = np.empty(n)
    for i in range(n):
        s = states[i % len(states)]
        t0 = time.perf_counter()
        model.predict(s)
        ts[i] = time.perf_counter() - t0
    ms = ts * 1e3
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "p99_ms": float(np.percentile(ms, 99)), "mean_ms": float(ms.mean()), "calls": n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--retrain", action="store_true", help="re-time the train-bc commands (to runs_local/)")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON to this file")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    log = load_demos()
    rng = np.random.default_rng(0)
    states = [log.obs[i].copy() for i in rng.choice(len(log), 256, replace=False)]
    out = {"threads": torch.get_num_threads(), "torch": torch.__version__, "cpu_count": os.cpu_count(),
           "load_avg_1min": os.getloadavg()[0], "goal_latency_median_ms": 1.0, "goal_train_time_s": 600.0,
           "models": {}}
    for kind, path in DEFAULT_PATHS.items():
        model = load_basic_model(path)
        meta = read_model_json(path)
        r = {"n_params": model.n_params(), "latency_single_state": latency(model, states, a.calls),
             "train_time_s_recorded": meta["train_time_s"], "train_command": meta["provenance"]["command"],
             "train_threads": meta["train_config"]["threads"], "steps_run": meta["metrics"]["steps_run"],
             "val_mae_v_mps": meta["metrics"]["val_mae_v_mps"], "val_mae_d_m": meta["metrics"]["val_mae_d_m"]}
        # batch of 64 states, for reference (the SAC update does not call the model in batches, the wrapper does per step)
        batch = np.stack(states[:64])
        t0 = time.perf_counter()
        for _ in range(50):
            model.predict(batch)
        r["latency_batch64_ms"] = (time.perf_counter() - t0) / 50 * 1e3
        if a.retrain:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "selfevo_lite", "train-bc", "--model", kind, "--no-record",
                            "--out", str(paths.ROOT / "runs_local" / f"bench_{path.name}")], cwd=paths.ROOT, check=True,
                           stdout=subprocess.DEVNULL)
            r["train_wall_s_retimed"] = time.perf_counter() - t0
        out["models"][kind] = r
    t = out["models"]["transformer"]
    out["meets_latency_goal"] = t["latency_single_state"]["median_ms"] <= 1.0
    out["meets_train_time_goal"] = t["train_time_s_recorded"] <= 600.0
    out["provenance"] = manifest.provenance("python bench/basic_model_bench.py " + " ".join(argv or sys.argv[1:]))
    text = json.dumps(out, indent=2, sort_keys=True)
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
