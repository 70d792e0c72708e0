"""Time the receding horizon optimiser (chapter 5) and print the result as JSON; writes nothing.

The timing itself lives in the package (:mod:`selfevo_lite.study.rho_bench`: record env scenes, replay them
with the default and the fast configuration, built once, rebuilt and through Opti, back-end variants,
closed loop, random-target stress). ``python -m selfevo_lite rho-bench`` runs the same and writes the
shipped ``data/results/rho_bench.json``; this script is for a quick look at another machine or setting.

Usage: ``python bench/rho_bench.py [--scenes 1000] [--seed 0] [--variants] [--full]``
(``--scenes 200`` finishes in under a minute on two cores). Needs the package installed
(``pip install -e .``).
"""

from __future__ import annotations

import argparse
import json

from selfevo_lite.study import rho_bench


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python bench/rho_bench.py", description=__doc__.split("\n\n")[0])
    rho_bench.add_arguments(ap)
    ap.add_argument("--full", action="store_true", help="print every field (samples, variants), not only the headline")
    ns = ap.parse_args(argv)
    res = rho_bench.run_from_args(ap, ns)
    print(json.dumps(res if ns.full else rho_bench.short(res), indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
