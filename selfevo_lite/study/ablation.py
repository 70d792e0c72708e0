"""Chapter 6 — the shipped RHO policies driven with a changed RHO (the chapter-5 ablations).

A policy is trained with one RHO (its JSON's ``rho`` block). When the RHO changes, two questions come
back: what do the trained policies do with the changed RHO over the table's episodes, and which of the
table's collisions does the change remove. Two commands answer them, each writing one JSON under
``data/results/`` and its ``data/MANIFEST`` line:

* ``rho-ablation --methods proposed rl_rho --rho KEY=VALUE ... --tag NAME`` — for each method, the
  table's episodes (``--episodes`` per training seed, seeds ``--seed`` + i) of every shipped policy,
  once with the RHO it was trained with (the merge of its table parts ``data/results/parts/``, no
  driving) and once with the RHO given by ``--rho`` (RHOConfig overrides on the defaults, as
  ``evaluate --rho``): ``data/results/ablation/<method>_<k>k[_<run>]_{trained_rho,<NAME>}.json``,
  ``<k>`` the thousands of decisions of the lowest seed's policy.
* ``crash-rerun --method proposed --rho KEY=VALUE ...`` — only the episodes that ended in a collision
  in ``data/results/eval_<method>.json``, each with its own training seed's policy, driven again once
  with the RHO the policy was trained with (``"rho": null``), once with the RHOConfig defaults (``{}``)
  and once per ``--rho`` (repeat the option for more variants): ``data/results/crash_rerun_<method>.json``.
  A probe for the next change to the RHO, not a rate.

RHO overrides are ``key=value`` words, the value read as YAML (``recheck=true merge_guard_mps=4.0``);
an unknown key or a value the RHOConfig rejects ends the command with one ``error:`` line and exit 2.
"""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path

import torch

from selfevo_lite import config, manifest, paths, rho
from selfevo_lite.agents import LEARNED, WRAPPED
from selfevo_lite.config import ArgumentParser, UserError, non_negative_int, positive_int
from selfevo_lite.method_setup import SetupChanges
from selfevo_lite.study.evaluation import evaluate, merge_evaluations, shipped_policies
from selfevo_lite.train_config import parse_set

#: the methods with a trained policy driving through an RHO
RHO_POLICIES: tuple[str, ...] = tuple(m for m in LEARNED if m in WRAPPED)


def parse_rho_overrides(words: list[str], option: str = "--rho") -> dict:
    """``["key=value", ...]`` → RHOConfig overrides ``{key: value}`` (values read as YAML), checked by
    building the RHOConfig they give on the defaults; ``ValueError`` names the word or field at fault."""
    out = parse_set(words, option)
    try:
        config.from_dict(rho.RHOConfig, out)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{option} {' '.join(words)}: {' '.join(str(exc).split())}") from None
    return out


def data_relative(path: Path) -> str:
    """``path`` as ``data/...`` when it lies under :data:`paths.DATA` (how the shipped files name each
    other), else as given."""
    path = Path(path).resolve()
    if path.is_relative_to(paths.DATA):
        return (Path(paths.DATA.name) / path.relative_to(paths.DATA)).as_posix()
    return str(path)


def _write(result: dict, out: Path, command: str) -> None:
    """Write ``result`` to ``out`` and, for a file under data/, its data/MANIFEST line."""
    manifest.dump_json(result, out)
    manifest.record_if_shipped(out, command)


# --------------------------------------------------------------------------------------------------
# rho-ablation
# --------------------------------------------------------------------------------------------------
def trained_rho_evaluation(method: str, policies: list[tuple[int, Path]], episodes: int,
                           command: str) -> dict:
    """The table's evaluation of ``policies`` with the RHO each was trained with: the merge of the first
    ``episodes`` episodes of their parts ``data/results/parts/eval_<method>_s<seed>.json``.

    Raises ``ValueError`` when a part is missing, was made by another policy (sha256) or holds fewer
    episodes: run ``evaluate-all`` first."""
    parts = []
    for seed, pol in policies:
        part_path = paths.RESULTS / "parts" / f"eval_{method}_s{seed}.json"
        if not part_path.exists():
            raise ValueError(f"{data_relative(part_path)}: no table part for {data_relative(pol)} "
                             "(run evaluate-all first)")
        part = json.loads(part_path.read_text())
        if part["per_seed"][0].get("policy_sha256") != manifest.sha256_of(pol):
            raise ValueError(f"{data_relative(part_path)}: evaluates another policy than {data_relative(pol)} "
                             "(sha256 differs; run evaluate-all first)")
        if part["episodes"] < episodes:
            raise ValueError(f"{data_relative(part_path)}: {part['episodes']} episodes per seed, fewer than "
                             f"--episodes {episodes}")
        parts.append(part)
    return merge_evaluations(parts, command, first=episodes)


def ablation_name(method: str, policies: list[tuple[int, Path]], run: str | None) -> str:
    """``<method>_<k>k[_<run>]``: ``<k>`` the thousands of decisions of the lowest seed's policy."""
    meta = json.loads(min(policies)[1].with_suffix(".json").read_text())
    return f"{method}_{meta['num_timesteps'] // 1000}k" + (f"_{run}" if run else "")


def cli_rho_ablation(argv: list[str]) -> int:
    """Evaluate the shipped RHO policies with the RHO they were trained with and with --rho overrides.

    Writes data/results/ablation/<method>_<k>k[_<run>]_trained_rho.json (the merge of the table parts
    data/results/parts/eval_<method>_s<seed>.json, nothing driven) and <method>_<k>k[_<run>]_<tag>.json
    (every shipped policy over the same episodes with the changed RHO), each with its data/MANIFEST line.
    """
    p = ArgumentParser(prog="python -m selfevo_lite rho-ablation",
                       description=inspect.cleandoc(cli_rho_ablation.__doc__),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", nargs="+", default=list(RHO_POLICIES), choices=RHO_POLICIES)
    p.add_argument("--rho", nargs="+", required=True, metavar="KEY=VALUE",
                   help="RHOConfig overrides on the defaults, e.g. pedestrian_lookahead=yield")
    p.add_argument("--tag", required=True, help="names the changed RHO in the file name, e.g. ped_yield")
    p.add_argument("--run", default=None,
                   help="a further file-name part, so runs of the same length do not overwrite each other's files")
    p.add_argument("--episodes", type=positive_int, default=paths.scale(100, 2), help="episodes per training seed")
    p.add_argument("--seed", type=non_negative_int, default=1000, help="episode i uses seed + i (the table's: 1000)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(paths.RESULTS / "ablation", a.force, "output", "copy data/ and point SELFEVO_DATA at the copy")
    try:
        overrides = parse_rho_overrides(a.rho)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    for word, value in (("--tag", a.tag), ("--run", a.run)):
        if value is not None and (not value or not value.replace("_", "").isalnum()):
            raise UserError(f"{word} {value!r}: expected letters, digits and '_' (it becomes part of a file name)")
    if a.episodes < 1:
        raise UserError(f"--episodes {a.episodes}: expected >= 1")
    torch.set_num_threads(1)
    command = "python -m selfevo_lite rho-ablation " + " ".join(argv)
    out_dir = paths.RESULTS / "ablation"
    for method in a.methods:
        policies = shipped_policies(method)
        if not policies:
            raise UserError(f"{data_relative(paths.RUNS / method)}: no shipped {method} policy (policy.pt)")
        name = ablation_name(method, policies, a.run)
        try:
            trained = trained_rho_evaluation(method, policies, a.episodes, command)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        _write(trained, out_dir / f"{name}_trained_rho.json", command)
        changed = evaluate(method, a.episodes, a.seed, policies, SetupChanges(rho=overrides), progress=not a.no_progress)
        changed["provenance"] = manifest.provenance(command, a.seed)
        _write(changed, out_dir / f"{name}_{a.tag}.json", command)
        print(f"{method}: collision rate {trained['collision_rate']:.3f} with the trained RHO, "
              f"{changed['collision_rate']:.3f} with {' '.join(a.rho)} -> "
              f"{data_relative(out_dir / name)}_{{trained_rho,{a.tag}}}.json")
    return 0


# --------------------------------------------------------------------------------------------------
# crash-rerun
# --------------------------------------------------------------------------------------------------
def crash_rerun(method: str, variants: list[dict], command: str) -> dict:
    """Drive every crashed episode of ``data/results/eval_<method>.json`` again, with its own training
    seed's policy, under the RHO it was trained with, the RHOConfig defaults and each of ``variants``.

    Returns ``{"method", "episodes": [[train_seed, seed], ...], "evaluation": {"file", "sha256"},
    "policies": {seed: {"file", "sha256", "steps"}}, "variants": [{"rho", "crashed", "arrived", "runs"}],
    "provenance"}``; ``"rho"`` is null for the trained RHO."""
    eval_path = paths.RESULTS / f"eval_{method}.json"
    if not eval_path.exists():
        raise ValueError(f"{data_relative(eval_path)}: no evaluation of {method} (run evaluate-all first)")
    crashed = [r for r in json.loads(eval_path.read_text())["episode_records"] if r["crashed"]]
    policies = {r["train_seed"]: paths.RUNS / method / str(r["train_seed"]) / "policy.pt" for r in crashed}
    for pol in policies.values():
        if not pol.exists():
            raise ValueError(f"{data_relative(pol)}: no such policy, but {data_relative(eval_path)} has "
                             "crashed episodes of it")
    out = {"method": method, "episodes": [[r["train_seed"], r["seed"]] for r in crashed],
           "evaluation": {"file": data_relative(eval_path), "sha256": manifest.sha256_of(eval_path)},
           "policies": {str(s): {"file": data_relative(pol), "sha256": manifest.sha256_of(pol),
                                 "steps": json.loads(pol.with_suffix(".json").read_text()).get("num_timesteps")}
                        for s, pol in sorted(policies.items())},
           "variants": []}
    for rho_cfg in [None, {}] + variants:
        runs = []
        for r in crashed:
            ev = evaluate(method, 1, seed=r["seed"], policies=[(r["train_seed"], policies[r["train_seed"]])],
                          changes=SetupChanges(rho=rho_cfg), progress=False)
            ep = ev["episode_records"][0]
            runs.append({"train_seed": r["train_seed"], "seed": r["seed"], "crashed": ep["crashed"],
                         "arrived": ep["arrived"], "cause": (ep.get("crash") or {}).get("cause")})
        out["variants"].append({"rho": rho_cfg, "crashed": sum(x["crashed"] for x in runs),
                                "arrived": sum(x["arrived"] for x in runs), "runs": runs})
    out["provenance"] = manifest.provenance(command)
    return out


def cli_crash_rerun(argv: list[str]) -> int:
    """Drive the crashed episodes of the table's evaluation again under RHO overrides.

    Every episode of data/results/eval_<method>.json that ended in a collision is driven again with its
    training seed's policy: with the RHO the policy was trained with, with the RHOConfig defaults, and with
    each --rho variant. Writes data/results/crash_rerun_<method>.json and its data/MANIFEST line.
    """
    p = ArgumentParser(prog="python -m selfevo_lite crash-rerun",
                       description=inspect.cleandoc(cli_crash_rerun.__doc__),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", default="proposed", choices=RHO_POLICIES)
    p.add_argument("--rho", nargs="+", action="append", default=[], metavar="KEY=VALUE",
                   help="one variant: RHOConfig overrides on the defaults; repeat --rho for more variants")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(paths.RESULTS / f"crash_rerun_{a.method}.json", a.force, "output",
                             "copy data/ and point SELFEVO_DATA at the copy")
    try:
        variants = [parse_rho_overrides(words) for words in a.rho]
    except ValueError as exc:
        raise UserError(str(exc)) from None
    torch.set_num_threads(1)
    command = "python -m selfevo_lite crash-rerun " + " ".join(argv)
    try:
        res = crash_rerun(a.method, variants, command)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    out = paths.RESULTS / f"crash_rerun_{a.method}.json"
    _write(res, out, command)
    for v in res["variants"]:
        label = "trained RHO" if v["rho"] is None else (" ".join(f"{k}={x}" for k, x in v["rho"].items()) or "defaults")
        print(f"{a.method} {label}: {v['crashed']} of {len(res['episodes'])} crash again, {v['arrived']} arrive")
    print(f"-> {data_relative(out)}")
    return 0
