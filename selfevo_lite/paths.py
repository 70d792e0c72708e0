"""Where the shipped data lives and whether quick mode is on.

Quick mode (``SELFEVO_QUICK=1``, set by ``make test``) is a *size*, not a fake: the same code runs with
fewer episodes, steps and epochs. Use :func:`scale` to shrink a count.

| name | meaning |
|---|---|
| ``ROOT`` | repository root (the folder holding ``selfevo_lite/``) |
| ``DATA`` | ``ROOT/data``: shipped demos, models, runs, results, ``MANIFEST`` |
| ``DEMOS`` ``MODELS`` ``RUNS`` ``RESULTS`` | sub-folders of ``DATA`` |
| ``SHIPPED`` | ``ROOT/data``, the book's shipped files: commands write there only with ``--force`` |

``SELFEVO_DATA`` points ``DATA`` at another folder (a copy of ``data/``, say): commands then read and write
there, and ``SHIPPED`` stays untouched.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT: Path = Path(__file__).resolve().parent.parent
DATA: Path = Path(os.environ.get("SELFEVO_DATA", ROOT / "data")).resolve()
DEMOS: Path = DATA / "demos"
MODELS: Path = DATA / "models"
RUNS: Path = DATA / "runs"
RESULTS: Path = DATA / "results"
MANIFEST: Path = DATA / "MANIFEST"
SHIPPED: Path = (ROOT / "data").resolve()
CHAPTERS: Path = ROOT / "chapters"


def quick() -> bool:
    """True when ``SELFEVO_QUICK`` is set to a true value (``1``, ``true``, ``yes``)."""
    return os.environ.get("SELFEVO_QUICK", "").strip().lower() in {"1", "true", "yes", "on"}


def scale(full: int, quick_value: int) -> int:
    """Return ``quick_value`` in quick mode and ``full`` otherwise (episode counts, steps, epochs)."""
    if full < 0 or quick_value < 0:
        raise ValueError(f"scale() takes non-negative counts, got full={full}, quick_value={quick_value}")
    return quick_value if quick() else full
