"""selfevo-lite: a teaching and reproduction book for Yang et al., "A Safety-Oriented Self-Learning
Algorithm for Autonomous Driving: Evolution Starting from a Basic Model".

The package is the source of truth; the notebooks in ``chapters/`` import it and explain it.
Importing the package registers the gymnasium environment ``selfevo_lite/MixedTraffic-v0`` (once
``selfevo_lite.env`` exists).
"""

__version__ = "0.1.0"

from selfevo_lite import paths  # noqa: F401  (cheap: no heavy imports)


def _register_envs() -> None:
    import importlib
    import importlib.util

    if importlib.util.find_spec("selfevo_lite.env") is not None:
        importlib.import_module("selfevo_lite.env")  # registers selfevo_lite/MixedTraffic-v0


_register_envs()
