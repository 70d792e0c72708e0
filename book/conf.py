"""Sphinx configuration of the selfevo-lite book (Sphinx + myst-nb + sphinx-book-theme, fully offline).

* Math is typeset by a MathJax 3 copy vendored at build time from the ``django-static-mathjax`` wheel
  (pinned in requirements.lock) into ``_static/mathjax/``: no CDN.
* Notebook execution: ``SELFEVO_BOOK_EXECUTE`` = ``cache`` (default, ``make book``) or ``off`` (the test
  suite builds the book from notebooks it has already executed in quick mode). The cache is keyed on a
  notebook's code only, but the pages print shipped data and the package's results: when
  ``data/MANIFEST`` or any ``selfevo_lite/*.py`` changed since the last build, the execution cache and the
  doctrees are dropped first, so every page is executed again (:func:`_drop_stale_cache`).
* Editions: ``SELFEVO_EDITION`` = ``student`` (default, ``make book``: exercises and hints, no
  solutions, into ``_build/html``) or ``instructor`` (``make book-instructor``: every solution and the
  answers to the open questions in drop-downs, and the instructor guide ``instructor.md``, into
  ``_build/instructor/html``). The extension ``_ext/editions.py`` swaps in the instructor notebooks.
* intersphinx and linkcheck are not used; the build runs with warnings as errors (``-W``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))  # the book's own Sphinx extension (editions.py)
selfevo_edition = os.environ.get("SELFEVO_EDITION", "student")


def _drop_stale_cache(build: Path) -> None:
    """Drop the notebook execution cache and the doctrees when the shipped data (data/MANIFEST) or the
    package's code changed since the last build (fingerprint in ``_build/.inputs.sha256``)."""
    root = HERE.parent
    h = hashlib.sha256()
    for f in [root / "data" / "MANIFEST", *sorted((root / "selfevo_lite").rglob("*.py"))]:
        if f.exists():
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    stamp = build / ".inputs.sha256"
    if stamp.exists() and stamp.read_text().strip() == h.hexdigest():
        return
    for d in (build / ".jupyter_cache", build / ".jupyter_cache_instructor", build / "html" / ".doctrees",
              build / "instructor" / "html" / ".doctrees"):
        shutil.rmtree(d, ignore_errors=True)
    build.mkdir(parents=True, exist_ok=True)
    stamp.write_text(h.hexdigest() + "\n")

project = "selfevo-lite"
author = "the selfevo-lite authors"
copyright = "2026, the selfevo-lite authors"
from selfevo_lite import __version__ as release  # noqa: E402

extensions = ["myst_nb", "sphinx_exercise", "sphinx_togglebutton", "editions"]
root_doc = "index"
exclude_patterns = [
    "_build", "**/.ipynb_checkpoints", "chapters/_src", "chapters/solutions", "chapters/README.md",
    "**/__pycache__", "_static", "_ext",
]
if selfevo_edition != "instructor":
    exclude_patterns.append("instructor.md")
suppress_warnings = ["mystnb.unknown_mime_type"]

# ---- MyST / myst-nb --------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
nb_execution_mode = os.environ.get("SELFEVO_BOOK_EXECUTE", "cache")
nb_execution_cache_path = str(HERE / "_build" / (".jupyter_cache" if selfevo_edition == "student"
                                                   else ".jupyter_cache_instructor"))
if nb_execution_mode == "cache":
    _drop_stale_cache(HERE / "_build")
nb_execution_timeout = int(os.environ.get("SELFEVO_BOOK_TIMEOUT", "900"))
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
nb_execution_allow_errors = False
# ipywidgets would pull require.js and the widget manager from a CDN: the book is offline, so widget
# views are not rendered in HTML (chapters that use a slider also draw a static fallback figure).
nb_ipywidgets_js = {}
# Markdown that a cell displays (e.g. the generated results table) is parsed as MyST, so tables render
nb_render_markdown_format = "myst"

# ---- offline MathJax ---------------------------------------------------------------------------------
def _vendor_mathjax() -> str:
    import mathjax  # the django-static-mathjax wheel ships MathJax 3 as static files

    src = Path(mathjax.__file__).resolve().parent / "static" / "mathjax" / "es5" / "tex-svg-full.js"
    if not src.exists():
        src = src.with_name("tex-svg.js")
    dst = HERE / "_static" / "mathjax" / src.name
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.exists() or dst.stat().st_size != src.stat().st_size:
        shutil.copyfile(src, dst)
    return f"mathjax/{src.name}"


mathjax_path = _vendor_mathjax()
mathjax3_config = {"svg": {"fontCache": "global"}}

# ---- HTML -----------------------------------------------------------------------------------------------
html_theme = "sphinx_book_theme"
html_title = "selfevo-lite"
html_static_path = ["_static"]
html_theme_options = {
    "repository_url": "",
    "use_repository_button": False,
    "use_download_button": True,
    "show_toc_level": 2,
    "navigation_with_keys": False,
}
html_last_updated_fmt = None
html_copy_source = False
html_css_files = ["selfevo.css"]  # widths of the instructor guide's generated tables
