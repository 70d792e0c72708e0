"""Training sweeps on Ray: the book's runs (method × seed) as Ray tasks, here or on a cluster.

``python -m selfevo_lite sweep --methods proposed rl_rho rl --seeds 0 1 2 --steps 200000`` trains every
(method, seed) as one Ray task of one CPU (torch threads 1) through the resumable :class:`Trainer`.
Started again after an interruption it skips the finished runs and resumes the others from their last
checkpoint, so one command trains the whole chapter-6 experiment however often it is stopped.
``--preset fast`` trains every run with the fast :data:`~selfevo_lite.train_config.PRESETS` entry (each
run's ``train`` command then carries it).

| where | command | what happens |
|---|---|---|
| this machine | ``sweep ...`` | a local Ray instance with ``--cpus`` CPUs (default: all) runs that many trainings at once |
| a Ray cluster | ``sweep ... --address auto`` on the head node | the tasks spread over the cluster's CPUs |

Outputs land where the book reads them: the files of ``data/runs/<method>/<seed>/`` come back from each task
to the machine running ``sweep`` (so a cluster needs no shared folder for results), and ``data/MANIFEST``
gets their lines with the ``train`` command that reproduces each run alone. Checkpoints stay where the task
trained (``--ckpt-root``, default ``$SELFEVO_CKPT`` or ``runs_local/``); to resume on a cluster they must
sit on storage every node sees.

| function | returns |
|---|---|
| :func:`plan` | one :class:`RunSpec` per (method, seed) |
| :func:`run_state` | a run's :class:`RunState` read from its checkpoint and shipped ``run.json`` (nothing loaded) |
| :func:`sweep` | the summary rows (one dict per run) after every task ended |
| :func:`cli_sweep` | the ``sweep`` subcommand |
"""

from __future__ import annotations

import csv
import io
import json
import shlex
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from selfevo_lite import manifest, paths
from selfevo_lite.agents import LEARNED
from selfevo_lite.config import ArgumentParser, UserError, non_negative_int, output_folder, positive_float, positive_int
from selfevo_lite.sim.env_config import ENV_VARIANTS
from selfevo_lite.study.raytasks import connect, shutdown
from selfevo_lite.train.training import (LOCAL_RUNS, SHIPPED_FILES, Trainer, check_run_config, read_checkpoint_state,
                                   run_decisions, segment_timing)
from selfevo_lite.train_config import (BOOK_SEEDS, BOOK_STEPS, ENV_HELP, PRESET_HELP, PRESETS, check_preset,
                                       load_train_config, parse_set, quick_overrides, with_env_variant)

@dataclass(frozen=True)
class RunSpec:
    """One training run of a sweep.

    | field | unit | meaning |
    |---|---|---|
    | method | – | 'rl', 'rl_rho' or 'proposed' |
    | seed | – | training seed S |
    | steps | decisions | the run trains to the first episode end at or after this many decisions |
    | run_dir | path | the shipped outputs (``data/runs/<method>/<seed>``) |
    | ckpt_dir | path | the resumable checkpoint |
    | overrides | – | TrainConfig overrides (``--set``), the same for every run |
    | preset | – | the :data:`~selfevo_lite.train_config.PRESETS` entry under the overrides (``--preset``) |
    """

    method: str
    seed: int
    steps: int
    run_dir: Path
    ckpt_dir: Path
    overrides: dict = field(default_factory=dict)
    preset: str = "default"

    @property
    def key(self) -> tuple[str, int]:
        return self.method, self.seed

    @property
    def name(self) -> str:
        return f"{self.method} seed {self.seed}"

    @property
    def command(self) -> str:
        """The ``train`` command that trains (or resumes) this run alone; recorded in run.json and data/MANIFEST."""
        sets = "".join(" " + shlex.quote(f"{k}={json.dumps(v) if isinstance(v, (dict, list)) else v}")
                       for k, v in sorted(self.overrides.items()))  # a mapping as JSON (valid YAML), shell-quoted
        return (f"python -m selfevo_lite train --method {self.method} --steps {self.steps} --seed {self.seed} "
                f"--resume" + (f" --preset {self.preset}" if self.preset != "default" else "")
                + (f" --set{sets}" if sets else ""))


@dataclass(frozen=True)
class RunState:
    """Where a run stands, read from files only.

    | field | unit | meaning |
    |---|---|---|
    | decisions | decisions | the checkpoint's step count (0 without a checkpoint) |
    | shipped_decisions | decisions | the step count of ``run_dir/run.json`` (None if absent) |
    | rate | decisions/s | over the checkpoint's training segments (None before the first) |
    | finished | – | the run reached ``steps`` (by its checkpoint or its shipped run.json) |
    """

    decisions: int
    shipped_decisions: int | None
    rate: float | None
    finished: bool


def plan(methods: list[str], seeds: list[int], steps: int, runs_root: Path | None = None,
         ckpt_root: Path | None = None, overrides: dict | None = None, preset: str = "default") -> list[RunSpec]:
    """One :class:`RunSpec` per (method, seed), seeds outermost so the first runs cover every method."""
    runs_root = Path(runs_root) if runs_root else paths.RUNS
    ckpt_root = Path(ckpt_root) if ckpt_root else LOCAL_RUNS
    for m in methods:
        if m not in LEARNED:
            raise UserError(f"--methods {m!r}: expected some of {list(LEARNED)}")
    check_preset(preset)
    return [RunSpec(m, int(s), int(steps), runs_root / m / str(int(s)), ckpt_root / m / str(int(s)) / "ckpt",
                    dict(overrides or {}), preset) for s in seeds for m in methods]


def run_state(spec: RunSpec) -> RunState:
    """The run's :class:`RunState`; a damaged checkpoint raises :class:`UserError` naming its folder."""
    decisions, rate = 0, None
    if (spec.ckpt_dir / "state.json").exists():
        try:
            st = read_checkpoint_state(spec.ckpt_dir)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        decisions = int(st["num_timesteps"])
        _, _, rate = segment_timing(st.get("segments", []))
    shipped = run_decisions(spec.run_dir / "run.json")
    finished = decisions >= spec.steps or (shipped is not None and shipped >= spec.steps)
    return RunState(decisions, shipped, rate, finished)


def run_config(spec: RunSpec):
    """The :class:`~selfevo_lite.train_config.TrainConfig` ``spec`` trains with (quick mode shrinks it);
    a bad ``--set`` key or value raises :class:`UserError`, also one the env or RHO would reject."""
    ov = dict(quick_overrides() if paths.quick() else {})
    ov.update(spec.overrides)
    ov.update(total_steps=spec.steps, torch_threads=1)
    cfg = load_train_config(spec.method, preset=spec.preset, **ov)
    check_run_config(cfg)
    return cfg


def _train_task(spec: RunSpec) -> dict:
    """Body of one Ray task: train or resume ``spec`` on one CPU; returns run.json's dict and the shipped files."""
    import torch  # already imported by the trainer's modules; here to pin the thread count first

    torch.set_num_threads(1)
    cfg = run_config(spec)
    trainer = Trainer(cfg, spec.seed, run_dir=spec.run_dir, ckpt_dir=spec.ckpt_dir, command=spec.command,
                      record_manifest=False, progress=False)
    info = trainer.run(resume=True)
    files = {name: (spec.run_dir / name).read_bytes() for name in SHIPPED_FILES}
    return {"info": info, "files": files}


def _land(spec: RunSpec, files: dict[str, bytes]) -> None:
    """Write a finished task's files into ``spec.run_dir`` (unchanged ones are left alone) and list them."""
    for name, data in files.items():  # runs outside data/ (tests, scratch sweeps) are not listed
        manifest.land(spec.run_dir / name, data, spec.command)


def _last_eval_return(curve_csv: bytes) -> float | None:
    """The newest periodic evaluation's mean return in a learning_curve.csv (None if it has no row)."""
    rows = list(csv.DictReader(io.StringIO(curve_csv.decode())))
    return float(rows[-1]["eval_return_mean"]) if rows else None


def _hours(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f} h"


def progress_line(spec: RunSpec, st: RunState) -> str:
    """``proposed seed 0:  45000/200000 decisions  12.3 decisions/s  3.5 h left``."""
    left = None if not st.rate else max(0, spec.steps - st.decisions) / st.rate / 3600
    rate = "-" if st.rate is None else f"{st.rate:.1f}"
    return f"{spec.name}: {st.decisions:>7d}/{spec.steps} decisions  {rate} decisions/s  {_hours(left)} left"


def sweep(specs: list[RunSpec], address: str | None = None, cpus: int | None = None, poll_s: float = 60.0,
          out: Callable[[str], None] = print) -> list[dict]:
    """Train every unfinished run of ``specs`` as a Ray task; one progress line per run as checkpoints land.

    Returns one summary row per run: ``method``, ``seed``, ``status`` ('trained', 'finished before',
    'failed: ...'), ``decisions``, ``wall_h`` (this sweep's training hours), ``decisions_per_s`` and
    ``last_eval_return``. Ray is shut down on return, on error and on Ctrl-C; checkpoints stay.
    """
    rows: dict[tuple[str, int], dict] = {}  # (method, seed) -> summary row
    todo = []
    for spec in specs:
        run_config(spec)  # every run's settings checked before Ray starts
    for spec in specs:
        st = run_state(spec)
        if st.finished:
            rows[spec.key] = {"status": "finished before", "decisions": max(st.decisions, st.shipped_decisions or 0)}
        elif st.decisions == 0 and st.shipped_decisions:
            raise UserError(f"{spec.run_dir}: a shipped run of {st.shipped_decisions} decisions but no checkpoint in "
                            f"{spec.ckpt_dir} to continue to {spec.steps}; point --ckpt-root at its checkpoints "
                            "or --runs-root at an empty folder to train from zero")
        else:
            todo.append(spec)
    if todo:
        ray = connect(address, cpus)
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(_train_task)
            started = time.monotonic()
            pending = {task.remote(spec): spec for spec in todo}
            out(f"sweep: {len(todo)} runs to train, {len(specs) - len(todo)} finished before, "
                f"{int(ray.cluster_resources().get('CPU', 0))} CPUs")
            shown: dict[tuple[str, int], str] = {}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=poll_s)
                for ref in done:
                    spec = pending.pop(ref)
                    try:
                        res = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        rows[spec.key] = {"status": f"failed: {str(exc).strip().splitlines()[-1][:200]}"}
                        out(f"{spec.name}: FAILED ({rows[spec.key]['status'][8:]})")
                        continue
                    _land(spec, res["files"])
                    info = res["info"]
                    rows[spec.key] = {"status": "trained", "decisions": int(info["num_timesteps"]),
                                  "wall_h": (time.monotonic() - started) / 3600,
                                  "decisions_per_s": info["timing"]["decisions_per_s"],
                                  "last_eval_return": _last_eval_return(res["files"]["learning_curve.csv"])}
                    out(f"{spec.name}: done, {info['num_timesteps']} decisions")
                for spec in pending.values():
                    line = progress_line(spec, run_state(spec))
                    if shown.get(spec.key) != line:
                        shown[spec.key] = line
                        out(line)
        finally:
            shutdown()
    return [{"method": s.method, "seed": s.seed, **rows.get(s.key, {"status": "interrupted"})} for s in specs]


def summary_table(rows: list[dict]) -> str:
    """The end-of-sweep table (markdown)."""
    lines = ["| method | seed | status | decisions | decisions/s | last evaluation return |", "|---|---|---|---|---|---|"]
    for r in rows:
        rate, ret = r.get("decisions_per_s"), r.get("last_eval_return")
        lines.append(f"| {r['method']} | {r['seed']} | {r['status']} | {r.get('decisions', '-')} | "
                     f"{'-' if rate is None else f'{rate:.1f}'} | {'-' if ret is None else f'{ret:.2f}'} |")
    return "\n".join(lines)


def cli_sweep(argv: list[str]) -> int:
    """Train method × seed runs as Ray tasks (local instance, or a cluster with --address), resuming what exists."""
    p = ArgumentParser(prog="python -m selfevo_lite sweep", description=cli_sweep.__doc__)
    p.add_argument("--methods", nargs="+", default=list(LEARNED), choices=LEARNED)
    p.add_argument("--seeds", type=non_negative_int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--steps", type=positive_int, default=None,
                   help=f"decisions per run (default {BOOK_STEPS}, quick mode {quick_overrides()['total_steps']}; the paper: 800000)")
    p.add_argument("--cpus", type=positive_int, default=None, help="CPUs of the local Ray instance (default: all); ignored with --address")
    p.add_argument("--address", default=None, help="join a running Ray cluster: 'auto' on its head node, or HOST:PORT")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="TrainConfig overrides for every run")
    p.add_argument("--preset", default="default", choices=list(PRESETS), help=PRESET_HELP)
    p.add_argument("--env", default=None, choices=sorted(ENV_VARIANTS), metavar="VARIANT",
                   help=ENV_HELP)
    p.add_argument("--runs-root", default=None, type=output_folder, help="shipped outputs (default data/runs)")
    p.add_argument("--ckpt-root", default=None, type=output_folder,
                   help="checkpoints (default $SELFEVO_CKPT or runs_local/)")
    p.add_argument("--poll", type=positive_float, default=60.0, help="seconds between progress lines (default %(default)s)")
    p.add_argument("--allow-dirty", action="store_true",
                   help="train although tracked code has uncommitted changes (run.json then records '<rev>-dirty')")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    if a.steps is None:
        a.steps = paths.scale(BOOK_STEPS, quick_overrides()["total_steps"])
    manifest.refuse_unforced(a.runs_root or paths.RUNS, a.force, "--runs-root" if a.runs_root else "output",
                             "e.g. --runs-root runs_local/runs")
    if manifest.git_revision().endswith("-dirty") and not a.allow_dirty:
        raise UserError("tracked code has uncommitted changes: commit them first (each run.json records the git "
                        "revision that trained it) or pass --allow-dirty")
    specs = plan(a.methods, a.seeds, a.steps, a.runs_root, a.ckpt_root, with_env_variant(parse_set(a.set), a.env),
                 a.preset)
    rows = sweep(specs, a.address, a.cpus, a.poll, out=lambda s: print(f"[sweep {time.strftime('%H:%M:%S')}] {s}",
                                                                       flush=True))
    print(summary_table(rows))
    return 1 if any(r["status"].startswith(("failed", "interrupted")) for r in rows) else 0

