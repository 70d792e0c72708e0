"""selfevo-lite: a teaching and reproduction book for Yang et al., "A Safety-Oriented Self-Learning
Algorithm for Autonomous Driving: Evolution Starting from a Basic Model".

The package is the source of truth; the notebooks in ``chapters/`` import it and explain it.
Importing the package itself is cheap (no highway-env, no torch): the gymnasium environment
``selfevo_lite/MixedTraffic-v0`` is registered by :mod:`selfevo_lite.env` when it is imported, which
every module that builds the env does (``import selfevo_lite.env`` before ``gymnasium.make``).
"""

__version__ = "0.1.0"
