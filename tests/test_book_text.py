"""The book's text keeps to one story: phrases of the kinds a review found contradicting the book's own
results, or left over from runs in progress, do not come back into the chapter sources, the book's pages,
the README or the data cards."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TEXTS = sorted([*ROOT.glob("chapters/_src/[0-9][0-9]_*.py"), *ROOT.glob("book/*.md"), ROOT / "README.md",
                ROOT / "chapters" / "README.md", *ROOT.glob("data/*/README.md")])

#: (pattern, why it is banned); case-insensitive, matched against each file's text with line breaks and
#: the chapter sources' "# " comment prefixes folded into spaces
BANNED = [
    (r"keeps? every (action|step) safe", "the RHO keeps each plan clear of what it predicts; the evaluations collide"),
    (r"finishing slowly", "the speed reward of an arrival telescopes: it does not depend on the speed"),
    (r"\*\*book\*\* variant", "the book's scenario is the calibrated variant"),
    (r"every method with the (optimiser|rho) arrives without collisions",
     "no RHO evaluation in the gated variant is shipped"),
    (r"(if|where) it says partial|\bpartial\s*—", "figures of complete runs carry no PARTIAL banner"),
    (r"short runs may not|not shipped yet|shipped yet \(|an earlier evaluation|until the next `evaluate`|"
     r"evaluated before they were recorded|trained for fewer steps than the paper",
     "conditional prose and dead branches for runs that are shipped"),
    (r"goals met|the bench's goals", "project acceptance targets are not textbook content"),
    (r"\bexercise \d\b", "sphinx-exercise numbers exercises across the book: refer by {ref}`label`"),
    (r"\b10 seeds\b", "the paper states no number of seeds; its 30 runs are evaluation episodes"),
    (r"(/wor[k]/|/hom[e]/|/Users/|/tmp/)", "no machine paths"),  # [k], [e]: this line reads clean to a grep
    (r"\b(legacy|today's)\b|\bsession \d", "the project speaks of the method, not of its making"),
    (r"hold now|has waited for .{0,40} since", "history belongs in git log"),
]


def _text(path: Path) -> str:
    lines = path.read_text().splitlines()
    if path.suffix == ".py":
        lines = [ln[2:] if ln.startswith("# ") else ln for ln in lines]
    return re.sub(r"\s+", " ", "\n".join(lines))


@pytest.mark.parametrize("pattern,why", BANNED, ids=[p for p, _ in BANNED])
def test_no_banned_phrase(pattern, why):
    assert TEXTS, "no texts found"
    hits = []
    for path in TEXTS:
        for m in re.finditer(pattern, _text(path), flags=re.IGNORECASE):
            hits.append(f"{path.relative_to(ROOT)}: …{m.group(0)}…")
    assert not hits, f"{why}:\n" + "\n".join(hits)


def test_the_check_sees_a_banned_phrase(tmp_path):
    """The folding joins a phrase broken over two comment lines, so the check cannot miss one that way."""
    f = tmp_path / "06_x.py"
    f.write_text("# %% [markdown]\n# the optimiser that keeps every\n# action safe\n")
    assert re.search(BANNED[0][0], _text(f), flags=re.IGNORECASE)


def prose_words(src: Path) -> int:
    """Words of the markdown cells of a chapter source (both editions' cells), without math, code blocks,
    inline code and table rows."""
    text, md = [], False
    for ln in src.read_text().splitlines():
        if ln.startswith("# %%"):
            md = "[markdown]" in ln
        elif md:
            text.append(ln[2:] if ln.startswith("# ") else "")
    t = "\n".join(text)
    t = re.sub(r"\$\$.*?\$\$", " ", t, flags=re.S)
    t = re.sub(r"```.*?```", " ", t, flags=re.S)
    t = re.sub(r"\$[^$]*\$", " x ", t)
    t = re.sub(r"^\|.*\|$", " ", t, flags=re.M)
    t = re.sub(r"`[^`]*`", " x ", t)
    return len(re.findall(r"[A-Za-zÀ-ÿ0-9][\w'’\-.]*", t))


def test_chapter_6_is_a_report_of_at_most_3500_prose_words():
    n = prose_words(ROOT / "chapters" / "_src" / "06_experiments.py")
    assert 1000 < n <= 3500, f"chapter 6 holds {n} prose words: the engineering notes belong in 09_engineering_notes"
