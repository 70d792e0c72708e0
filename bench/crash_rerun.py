"""Re-run the evaluation episodes that ended in a collision, with RHO overrides; print JSON.

A probe for the next change to the RHO, not a rate: only the crashed episodes of a shipped evaluation
(``data/results/eval_<method>.json``) are re-driven, each with its own training seed's policy, once
with the RHO the policy was trained with (``"rho": null`` in the output), once with today's RHOConfig
defaults (``{}``) and once per override, to see which collisions a change removes.

    python bench/crash_rerun.py --method proposed --set obstacle_decel_mps2=6.0 --set "margin_lon_m=2.0;recheck=true"

The output names the evaluation file and the policies (sha256) it re-drove.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # this tree's package, as the other benches

from selfevo_lite import agents as A  # noqa: E402
from selfevo_lite.evaluation import evaluate  # noqa: E402
from selfevo_lite.train_config import parse_set  # noqa: E402
from selfevo_lite import manifest, paths  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", default="proposed", choices=A.LEARNED)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="one variant per --set: RHOConfig overrides, several joined by ';'")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    res = json.loads((paths.RESULTS / f"eval_{a.method}.json").read_text())
    crashed = [r for r in res["episode_records"] if r["crashed"]]
    # None: the RHO each policy was trained with (its JSON); {}: today's defaults; then one per --set
    variants = [None, {}] + [parse_set(item.split(";")) for item in a.set]
    pols = {r["train_seed"]: paths.RUNS / a.method / str(r["train_seed"]) / "policy.pt" for r in crashed}
    out = {"method": a.method, "episodes": [(r["train_seed"], r["seed"]) for r in crashed],
           "evaluation": {"file": f"data/results/eval_{a.method}.json",
                          "sha256": manifest.sha256_of(paths.RESULTS / f"eval_{a.method}.json")},
           "policies": {str(s): {"file": str(pp.relative_to(paths.ROOT)), "sha256": manifest.sha256_of(pp),
                                 "steps": json.loads(pp.with_suffix(".json").read_text()).get("num_timesteps")}
                        for s, pp in sorted(pols.items())},
           "variants": []}
    for rho in variants:
        rows = []
        for r in crashed:
            ev = evaluate(a.method, 1, seed=r["seed"], policies=[(r["train_seed"], pols[r["train_seed"]])], rho=rho,
                            progress=False)
            e = ev["episode_records"][0]
            rows.append({"train_seed": r["train_seed"], "seed": r["seed"], "crashed": e["crashed"],
                         "arrived": e["arrived"], "cause": (e.get("crash") or {}).get("cause")})
        out["variants"].append({"rho": rho, "crashed": sum(x["crashed"] for x in rows),
                                "arrived": sum(x["arrived"] for x in rows), "runs": rows})
    out["provenance"] = manifest.provenance("python bench/crash_rerun.py " + " ".join(argv or sys.argv[1:]))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
