"""The training commands of chapter 6: ``train`` (:func:`cli_train`, and :func:`train`, its Python entry point)
and ``train-all`` (:func:`cli_train_all`, the book's runs in stages).

What they run is :class:`selfevo_lite.train.training.Trainer`; this module reads the command lines, lays the
preset and the overrides over the method's config and hands it on.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from selfevo_lite import agents, manifest, paths
from selfevo_lite.config import ArgumentParser, UserError, non_negative_int, output_folder, positive_int
from selfevo_lite.rho import RHOConfig
from selfevo_lite.sim.env_config import ENV_VARIANTS
from selfevo_lite.train.config_options import add_field_options, field_values
from selfevo_lite.train.training import LOCAL_RUNS, Trainer, check_run_config, read_checkpoint_state, run_dirs
from selfevo_lite.train_config import (BOOK_SEEDS, BOOK_STEPS, ENV_HELP, PAPER_STEPS, PRESET_HELP, PRESETS, STAGES,
                                       TrainConfig, load_train_config, parse_set, quick_overrides, with_env_variant)

#: TrainConfig fields that ``train`` takes by other options: --method, --steps, --env VARIANT and --set for
#: the env and wrapper blocks, --rho.FIELD for the rho block
TRAIN_FIELDS_ELSEWHERE = ("method", "total_steps", "env", "wrapper", "rho")


def train(method: str, steps: int | None = None, seed: int = 0, config: str | Path | None = None,
          resume: bool = False, fresh: bool = False, overrides: dict | None = None, preset: str = "default",
          **kw: Any) -> dict:
    """Python entry point of ``train``: load the config, lay the preset (:data:`~selfevo_lite.train_config.PRESETS`)
    and the overrides over it (quick mode shrinks), run."""
    ov = dict(quick_overrides() if paths.quick() else {})
    ov.update(overrides or {})
    if steps is not None:
        ov["total_steps"] = int(steps)
    cfg = load_train_config(method, config, preset, **ov)
    if paths.quick():  # quick-mode runs never land in data/runs (they are not the book's runs)
        if kw.get("run_dir") is None:
            kw["run_dir"] = LOCAL_RUNS / "quick" / method / str(int(seed)) / "run"
        if kw.get("ckpt_dir") is None:
            kw["ckpt_dir"] = LOCAL_RUNS / "quick" / method / str(int(seed)) / "ckpt"
    return Trainer(cfg, seed, **kw).run(resume=resume, fresh=fresh)


def cli_train(argv: list[str]) -> int:
    """Train one method with SB3 SAC (resumable); writes data/runs/<method>/<seed>/."""
    p = ArgumentParser(prog="python -m selfevo_lite train", description=cli_train.__doc__)
    p.add_argument("--method", required=True, choices=agents.LEARNED)
    p.add_argument("--steps", type=positive_int, default=None, help=f"SAC decisions (default: the config's, {BOOK_STEPS}; "
                   f"the paper's run: {PAPER_STEPS}, with --set buffer_size=1000000)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--config", default=None, help="YAML TrainConfig (default selfevo_lite/configs/<method>.yaml)")
    p.add_argument("--resume", action="store_true", help="continue the checkpoint in --ckpt-dir if any")
    p.add_argument("--fresh", action="store_true", help="delete an existing checkpoint and start over")
    p.add_argument("--run-dir", default=None, type=output_folder,
                   help="shipped outputs (default data/runs/<method>/<seed>; quick mode runs_local/quick/...)")
    p.add_argument("--ckpt-dir", default=None, type=output_folder,
                   help="checkpoints (default runs_local/<method>/<seed>/ckpt)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="TrainConfig overrides, e.g. eval_every=2000")
    p.add_argument("--preset", default="default", choices=list(PRESETS), help=PRESET_HELP)
    p.add_argument("--env", default=None, choices=sorted(ENV_VARIANTS), metavar="VARIANT",
                   help=ENV_HELP)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    # the config is the CLI: every TrainConfig field (but those above) and every RHOConfig field, with its docs
    train_fields = add_field_options(p, TrainConfig, dest_prefix="train.", skip=TRAIN_FIELDS_ELSEWHERE,
                                     title="TrainConfig fields (as --set KEY=VALUE; these win over --set)")
    rho_fields = add_field_options(p, RHOConfig, prefix="--rho.", dest_prefix="rho.",
                                   title="RHOConfig fields of rl_rho and proposed (as --set rho={KEY: VALUE})")
    a = p.parse_args(argv)
    cmd = "python -m selfevo_lite train " + " ".join(argv)
    fields, rho_changes = field_values(a, train_fields), field_values(a, rho_fields)
    if rho_changes and a.method not in agents.WRAPPED:
        raise UserError(f"--rho.{sorted(rho_changes)[0]}: method {a.method!r} has no RHO")
    if a.run_dir is None and not paths.quick():
        manifest.refuse_unforced(run_dirs(a.method, a.seed)[0], a.force, "output",
                                 f"e.g. --run-dir runs_local/{a.method}/{a.seed}")
    elif a.run_dir is not None:
        manifest.refuse_unforced(a.run_dir, a.force, "--run-dir", f"e.g. --run-dir runs_local/{a.method}/{a.seed}")
    overrides = with_env_variant(parse_set(a.set), a.env)
    overrides.update(fields)
    if rho_changes:
        overrides["rho"] = {**(overrides.get("rho") or {}), **rho_changes}
    ov = dict(quick_overrides() if paths.quick() else {}, **overrides)
    check_run_config(load_train_config(a.method, a.config, a.preset, **ov))  # before the first decision
    info = train(a.method, a.steps, a.seed, a.config, resume=a.resume, fresh=a.fresh, overrides=overrides,
                 preset=a.preset, run_dir=a.run_dir, ckpt_dir=a.ckpt_dir, command=cmd, progress=not a.no_progress)
    t = info["timing"]
    print(f"{a.method} seed {a.seed}: {info['num_timesteps']} decisions, {info['episodes']} episodes; "
          f"this run's segments: {t['decisions']} decisions in {t['wall_s']:.0f} s "
          f"({(t['decisions_per_s'] or 0):.1f} decisions/s)")
    return 0


def cli_train_all(argv: list[str]) -> int:
    """Run the book's 9 trainings (rl, rl_rho, proposed × seeds 0, 1, 2) in stages, resuming what exists.

    Stage targets (default 5k, 10k, 25k, 50k, 100k, 200k decisions): every run reaches a stage before any
    run starts the next, so an interruption leaves balanced, partial curves for all runs.
    """
    p = ArgumentParser(prog="python -m selfevo_lite train-all", description=cli_train_all.__doc__)
    p.add_argument("--stages", type=positive_int, nargs="+", default=list(STAGES))
    p.add_argument("--methods", nargs="+", default=list(agents.LEARNED), choices=agents.LEARNED)
    p.add_argument("--seeds", type=non_negative_int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--preset", default="default", choices=list(PRESETS), help=PRESET_HELP)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(paths.RUNS, a.force, "output", "copy data/ and point SELFEVO_DATA at the copy")
    failures = 0
    preset_arg = "" if a.preset == "default" else f" --preset {a.preset}"

    def one(method: str, seed: int, target: int) -> bool:
        cmd = f"python -m selfevo_lite train --method {method} --steps {BOOK_STEPS} --seed {seed} --resume{preset_arg}"
        cfg = load_train_config(method, preset=a.preset, total_steps=target)
        tr = Trainer(cfg, seed, command=cmd, progress=not a.no_progress)
        if tr.has_checkpoint and read_checkpoint_state(tr.ckpt_dir)["num_timesteps"] >= target:
            return True
        print(f"[train-all] {time.strftime('%H:%M:%S')} {method} seed {seed} -> {target} decisions", flush=True)
        try:
            info = tr.run(resume=True)
        except (ValueError, OSError) as exc:  # a missing or damaged file, a bad config: go on with the others
            print(f"[train-all] {method} seed {seed}: FAILED: {type(exc).__name__}: {exc}", flush=True)
            return False
        t = info["timing"]
        print(f"[train-all] {time.strftime('%H:%M:%S')} {method} seed {seed}: {info['num_timesteps']} decisions, "
              f"{t['decisions_per_s'] or 0:.1f} decisions/s overall", flush=True)
        return True

    for target in a.stages:
        failed = [(m, s) for s in a.seeds for m in a.methods if not one(m, s, target)]
        failed = [(m, s) for m, s in failed if not one(m, s, target)]  # one retry (a missing file may have landed)
        failures += len(failed)
    return 1 if failures else 0
