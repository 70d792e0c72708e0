"""The evaluation commands of chapter 6: ``evaluate`` (:func:`cli_evaluate`) and ``evaluate-all``
(:func:`cli_evaluate_all`), their options and the Ray tasks ``evaluate-all --jobs`` hands out; and
chapter 1's ``rule-eval`` (:func:`cli_rule_eval`), the rule driver alone in the book's env.

What they run is :mod:`selfevo_lite.study.evaluation` (:func:`~selfevo_lite.study.evaluation.evaluate`,
:func:`~selfevo_lite.study.evaluation.evaluate_scenario`, :func:`~selfevo_lite.study.evaluation.merge_evaluations`);
this module only parses the command lines, writes the JSON files and lists them in data/MANIFEST.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from selfevo_lite import agents, manifest, paths
from selfevo_lite.config import (ArgumentParser, UserError, non_negative_int, output_file, positive_float,
                                 positive_int)
from selfevo_lite.method_setup import SetupChanges
from selfevo_lite.sim.env_config import BOOK_VARIANT, ENV_VARIANTS, env_option_help
from selfevo_lite.sim.rule_driver import RuleDriver, RuleDriverConfig, drive_rule_episode
from selfevo_lite.sim.scenarios import SCENARIOS
from selfevo_lite.study.evaluation import EVALUATION_KEYS, Traces, evaluate, evaluate_scenario, merge_evaluations
from selfevo_lite.study.raytasks import map_tasks
from selfevo_lite.train_config import BOOK_SEEDS, book_basic_model, parse_set, variant_env_config


def _cli_path(p: str | Path) -> str:
    """``p`` as a recorded command line should show it: relative to the working directory when it lies
    under it (so ``data/MANIFEST`` does not name the machine's folders), else as given."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _policies_of(method: str, given: list[str]) -> list[tuple[int, Path]]:
    """(training seed, path) of each ``--policy`` path, the seed its JSON records (else its place); a policy
    of another method is a :class:`UserError`."""
    pols = []
    for i, path in enumerate(given):
        path = Path(path).resolve()
        meta = agents.ExportedPolicy.load(path).meta
        if meta.get("method") != method:
            raise UserError(f"--policy {_cli_path(path)}: a policy of {meta.get('method')!r}, not of --method "
                            f"{method} (its JSON's 'method')")
        pols.append((int(meta.get("seed", i)), path))
    return pols


def cli_evaluate(argv: list[str]) -> int:
    """Evaluate one method over N episodes per training seed; writes the table's JSON."""
    p = ArgumentParser(prog="python -m selfevo_lite evaluate", description=cli_evaluate.__doc__)
    p.add_argument("--method", choices=agents.METHODS, help="required unless --merge")
    p.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                   help="merge per-training-seed evaluation JSONs of one method into --out instead of evaluating")
    p.add_argument("--episodes", type=non_negative_int, default=paths.scale(100, 2),
                   help="episodes per training seed (with --merge: keep the first N of each part; 0 = all)")
    p.add_argument("--seed", type=non_negative_int, default=1000, help="episode i uses seed + i (< 10 000 000)")
    p.add_argument("--out", "--json", dest="out", required=True, type=output_file, metavar="JSON",
                   help="output path (--json is the same option: the spelling of the shipped files' recorded commands)")
    p.add_argument("--policy", nargs="*", default=None,
                   help="policy.pt path(s) (default: every shipped data/runs/<method>/<seed>/policy.pt)")
    p.add_argument("--trace", type=non_negative_int, default=0, help="record per-decision traces of the first K episodes")
    p.add_argument("--trace-each", action="store_true",
                   help="with --trace K: trace the first K episodes of every training seed's policy, not only the first policy's")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--scenario", default=None, choices=sorted(SCENARIOS),
                   help="evaluate on a chapter-7 scenario (real_vehicle_test, mixed_traffic) instead of the "
                        "default mixed traffic; same JSON plus 'scenario'")
    p.add_argument("--env", default=None, choices=sorted(ENV_VARIANTS), metavar="VARIANT",
                   help=env_option_help("evaluate in this env variant: its keys on top of each policy's own env config",
                                        f"the policy's own env: {BOOK_VARIANT} for every shipped policy, rule and bc_rho"))
    p.add_argument("--rho", nargs="*", default=None, metavar="KEY=VALUE",
                   help="run the RHO with these RHOConfig overrides on the RHOConfig defaults (no values: the defaults) "
                        "instead of the RHO each policy was trained with (its JSON's 'rho' block)")
    p.add_argument("--basic-model", default=None, type=Path, metavar="PT",
                   help="bc_rho / proposed: drive with this basic model checkpoint (default: a proposed policy's "
                        "own; for bc_rho the one configs/proposed.yaml names)")
    p.add_argument("--rho-on-trained", action="store_true",
                   help="apply the --rho overrides to each policy's own RHO instead of the RHOConfig defaults "
                        "(e.g. --rho static_detour=false --rho-on-trained: the trained RHO without the detour)")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    if a.rho_on_trained and not a.rho:
        p.error("--rho-on-trained needs --rho KEY=VALUE overrides")
    if a.env and a.scenario:
        p.error("--env and --scenario exclude each other (a chapter-7 scenario sets its own env)")
    manifest.refuse_unforced(a.out, a.force, "--out", f"e.g. --out runs_local/{Path(a.out).name}")
    cmd = "python -m selfevo_lite evaluate " + " ".join(argv)
    rho_cfg = None if a.rho is None else parse_set(a.rho, "--rho")
    if rho_cfg is not None and a.method:
        if a.method not in agents.WRAPPED:
            p.error(f"--rho: {a.method} drives without an RHO; --rho is for {', '.join(agents.WRAPPED)}")
        agents.rho_config(a.method, rho_cfg)  # an unknown key or a bad value: one line, before any work
    res = None
    if a.merge:
        first = a.episodes if "--episodes" in argv and a.episodes > 0 else None
        parts = [manifest.read_json(f, "evaluation JSON", EVALUATION_KEYS, "the --out file of an evaluate run")
                 for f in a.merge]
        res = merge_evaluations(parts, cmd, first=first)
    elif not a.method:
        p.error("--method is required (unless --merge)")
    pols = None
    if a.policy:
        if a.method not in agents.LEARNED:
            p.error(f"--policy: {a.method} has no trained policy; --policy is for {', '.join(agents.LEARNED)}")
        pols = _policies_of(a.method, a.policy)
    if res is None:
        if a.scenario:
            res = evaluate_scenario(a.method, a.scenario, a.episodes, a.seed, pols,
                                    SetupChanges(rho=rho_cfg, rho_on_trained=a.rho_on_trained), a.trace,
                                    progress=not a.no_progress)
        else:
            changes = SetupChanges(variant=a.env, rho=rho_cfg, rho_on_trained=a.rho_on_trained,
                                   basic_model=a.basic_model)
            res = evaluate(a.method, a.episodes, a.seed, pols, changes, Traces(a.trace, a.trace_each),
                           progress=not a.no_progress)
        res["provenance"] = manifest.provenance(cmd, a.seed)  # the command line that ran it
    out = Path(a.out)
    manifest.dump_json(res, out)
    manifest.record_if_shipped(out, cmd)  # a bad MANIFEST raises
    cr = res["cumulative_reward"]
    print(f"{res['method']}: {res['episodes_total']} episodes, return {cr['mean']:.2f} ± {cr['std']:.2f}, "
          f"collision rate {res['collision_rate']:.3f}, success {res['success_rate']:.3f}, "
          f"speed {res['avg_speed']['mean']:.2f} m/s -> {out}")
    return 0


def _evaluate_task(job: tuple[str, list[str]]) -> bytes:
    """One Ray task of ``evaluate-all --jobs``: ``evaluate ARGV`` run from the repository root ``job[0]``;
    returns the JSON file it wrote, for the command that started the tasks to land."""
    root, argv = job
    os.chdir(root)
    cli_evaluate(argv)
    return Path(argv[argv.index("--out") + 1]).read_bytes()


def _land_part(job: tuple[str, list[str]], data: bytes) -> None:
    """Write a finished task's JSON where ``evaluate`` would have (unchanged bytes stay) and list it."""
    argv = job[1]
    out = Path(argv[argv.index("--out") + 1])
    manifest.land(out, data, "python -m selfevo_lite evaluate " + " ".join(argv))
    res = json.loads(data)
    print(f"[evaluate-all {time.strftime('%H:%M:%S')}] {_cli_path(out)}: {res['episodes_total']} episodes, "
          f"{res['eval_wall_s'] / 60:.1f} min", flush=True)


def cli_evaluate_all(argv: list[str]) -> int:
    """Evaluate every shipped policy per training seed (skipping up-to-date parts), then merge per method.

    Parts go to data/results/parts/eval_<method>_s<seed>.json (recomputed when the policy's sha256 or the
    episode count changed); data/results/eval_<method>.json is the merge of the parts present. rule and
    bc_rho are evaluated once (no training seeds); bc_rho again when its file records another basic model
    than the book's (the one configs/proposed.yaml names) or none. With ``--jobs N`` (or ``--address``)
    the evaluations run as Ray tasks of one CPU each, N at a time on this machine or spread over a Ray
    cluster; the files are the same as one at a time.
    """
    p = ArgumentParser(prog="python -m selfevo_lite evaluate-all", description=cli_evaluate_all.__doc__)
    p.add_argument("--methods", nargs="+", default=list(agents.METHODS), choices=agents.METHODS)
    p.add_argument("--seeds", type=non_negative_int, nargs="+", default=list(BOOK_SEEDS))
    p.add_argument("--episodes", type=non_negative_int, default=paths.scale(100, 2))
    p.add_argument("--seed", type=non_negative_int, default=1000)
    p.add_argument("--trace", type=non_negative_int, default=2)
    p.add_argument("--jobs", type=positive_int, default=1,
                   help="evaluations at once, as Ray tasks on a local Ray instance (default 1: in this process)")
    p.add_argument("--address", default=None, help="run the evaluations on a running Ray cluster ('auto' or HOST:PORT)")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(paths.RESULTS, a.force, "output", "copy data/ and point SELFEVO_DATA at the copy")
    parts_dir = paths.RESULTS / "parts"
    jobs: list[list[str]] = []  # evaluate argv of every evaluation to (re)compute
    merges: list[tuple[str, list[Path]]] = []
    for m in a.methods:
        common = ["--episodes", str(a.episodes), "--seed", str(a.seed), "--trace", str(a.trace), "--no-progress"]
        common += ["--force"] if a.force else []
        if m not in agents.LEARNED:
            out = paths.RESULTS / f"eval_{m}.json"
            old = json.loads(out.read_text()) if out.exists() else {}
            stale = m == "bc_rho" and old.get("basic_model_sha256") != manifest.sha256_of(book_basic_model())
            if not old or old.get("episodes", 0) < a.episodes or stale:  # stale: another basic model drove it
                jobs.append(["--method", m, "--out", _cli_path(out)] + common)
            continue
        parts = []
        for sd in a.seeds:
            pol = paths.RUNS / m / str(sd) / "policy.pt"
            if not pol.exists():
                continue
            out = parts_dir / f"eval_{m}_s{sd}.json"
            fresh = True
            if out.exists():
                old = json.loads(out.read_text())
                fresh = not (old.get("episodes", 0) >= a.episodes and old.get("seed") == a.seed
                             and old["per_seed"][0].get("policy_sha256") == manifest.sha256_of(pol))
            if fresh:
                jobs.append(["--method", m, "--policy", _cli_path(pol), "--out", _cli_path(out)] + common)
            parts.append(out)
        if parts:
            merges.append((m, parts))
    if a.jobs > 1 or a.address is not None:
        print(f"[evaluate-all] {len(jobs)} evaluations as Ray tasks ({a.address or f'{a.jobs} CPUs here'}); "
              "a line as each one lands", flush=True)
        root = str(Path.cwd())
        map_tasks(_evaluate_task, [(root, j) for j in jobs], address=a.address, cpus=a.jobs, on_done=_land_part)
    else:
        for j in jobs:
            cli_evaluate(j)
    for m, parts in merges:  # a part may hold more episodes than asked (an earlier, longer evaluation): keep the first N
        cli_evaluate(["--merge"] + [_cli_path(x) for x in parts] + ["--episodes", str(a.episodes),
                                                                     "--out", _cli_path(paths.RESULTS / f"eval_{m}.json")]
                     + (["--force"] if a.force else []))
    return 0


def cli_rule_eval(argv: list[str]) -> int:
    """Run the rule-based driver for N seeded episodes of the book's env and print collision/arrival rates as JSON."""
    ap = ArgumentParser(prog="python -m selfevo_lite rule-eval", description=cli_rule_eval.__doc__)
    ap.add_argument("--episodes", type=positive_int, default=30)
    ap.add_argument("--seed", type=non_negative_int, default=0, help="episode i uses seed + i")
    ap.add_argument("--controls", action="store_true", help="drive through step_controls([v, delta]) instead of step([a, steer])")
    ap.add_argument("--sudden", action="store_true", help="sudden_pedestrians=True (stress test)")
    ap.add_argument("--env", default=BOOK_VARIANT, choices=sorted(ENV_VARIANTS), metavar="VARIANT",
                    help=env_option_help("drive in this env variant"))
    ap.add_argument("--target-speed", type=positive_float, default=RuleDriverConfig.target_speed_mps, metavar="MPS",
                    help="the driver's IDM target speed (m/s; a lower one drives cautiously)")
    ns = ap.parse_args(argv)
    # the book's env (decisions of 0.5 s, as every command drives) in the variant
    env = agents.base_env({**variant_env_config(ns.env), "sudden_pedestrians": ns.sudden})
    driver = RuleDriver(target_speed_mps=ns.target_speed)
    rows = []
    for i in range(ns.episodes):
        r = drive_rule_episode(env, driver, seed=ns.seed + i, use_controls=ns.controls)
        rows.append({"seed": ns.seed + i, "return": round(r["return"], 2), "crashed": r["crashed"],
                     "arrived": r["arrived"], "collided_with": r["collided_with"], "mean_speed": round(r["mean_speed"], 2),
                     "steps": r["steps"]})
    n = len(rows)
    summary = {
        "episodes": n,
        "collision_rate": sum(r["crashed"] for r in rows) / n,
        "arrival_rate": sum(r["arrived"] for r in rows) / n,
        "mean_return": float(np.mean([r["return"] for r in rows])),
        "mean_speed_mps": float(np.mean([r["mean_speed"] for r in rows])),
        "crashes": [r for r in rows if r["crashed"]],
    }
    print(json.dumps(summary, indent=1))
    return 0
