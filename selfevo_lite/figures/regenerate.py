"""``python -m selfevo_lite figures``: regenerate every shipped figure and the results table from the
shipped logs, in seconds (nothing here trains or evaluates).

:func:`write_all` draws the chapter-3/6 figures (:data:`selfevo_lite.figures.plots.FIGURES`) and the chapter-7
figures (:func:`selfevo_lite.figures.plots_ch7.chapter7_figures`) into ``<out>/figures/`` and writes the table as
``<out>/results.md`` + ``results.json`` (:func:`selfevo_lite.figures.results_table.results_table`), with chapter 6's
mechanism figures (:data:`selfevo_lite.figures.plots_ch6.FIGURES`); files written under
``data/`` get their ``data/MANIFEST`` line.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt

from selfevo_lite import manifest, paths
from selfevo_lite.config import ArgumentParser, output_folder
from selfevo_lite.figures.plots import FIGURES, load_results, load_runs
from selfevo_lite.figures.plots_ch6 import FIGURES as CH6_FIGURES
from selfevo_lite.figures.plots_ch7 import chapter7_figures
from selfevo_lite.figures.results_table import results_table

#: Sub-folder of the output folder that holds the PNGs.
FIG_DIR_NAME = "figures"


def write_all(out_dir: Path | None = None, record: bool = True) -> list[Path]:
    """Draw every figure into ``out_dir/figures/`` and write the table into ``out_dir`` (default
    data/results); record the files in data/MANIFEST when ``record`` and they lie under data/.
    Returns the files written."""
    matplotlib.use("Agg")  # files only: no window, whatever backend the environment names
    out_dir = Path(out_dir or paths.RESULTS)
    figdir = out_dir / FIG_DIR_NAME
    figdir.mkdir(parents=True, exist_ok=True)
    runs, res = load_runs(), load_results()
    written = []
    for name, fn in {**FIGURES, **CH6_FIGURES}.items():
        fig = fn(runs, res)
        with manifest.atomic_path(figdir / name) as tmp:
            fig.savefig(tmp, dpi=110, metadata={"Software": None})
        plt.close(fig)
        written.append(figdir / name)
    written += chapter7_figures(figdir)
    md, data = results_table(res, runs, results_dir=paths.RESULTS, safety_layer=True)
    manifest.write_atomic(out_dir / "results.md", md.encode())
    manifest.dump_json(data, out_dir / "results.json")
    written += [out_dir / "results.md", out_dir / "results.json"]
    if record:
        if out_dir.resolve().is_relative_to(paths.DATA):  # only shipped files are listed
            for p in written:
                manifest.record(p, "python -m selfevo_lite figures")
    return written


def cli_figures(argv: list[str]) -> int:
    """Regenerate every figure (data/results/figures/) and the results table (results.md/json)."""
    p = ArgumentParser(prog="python -m selfevo_lite figures", description=cli_figures.__doc__)
    p.add_argument("--out", default=None, type=output_folder, help="output folder (default data/results)")
    p.add_argument("--force", action="store_true", help=manifest.FORCE_HELP)
    a = p.parse_args(argv)
    manifest.refuse_unforced(a.out or paths.RESULTS, a.force, "--out" if a.out else "output",
                             "e.g. --out runs_local/results")
    t0 = time.perf_counter()
    files = write_all(Path(a.out) if a.out else None)
    for f in files:
        print(f)
    print(f"{len(files)} files in {time.perf_counter() - t0:.1f} s")
    return 0
