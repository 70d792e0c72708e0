"""selfevo-lite: a teaching and reproduction book for Yang et al., "A Safety-Oriented Self-Learning
Algorithm for Autonomous Driving: Evolution Starting from a Basic Model".

The package is the source of truth; the notebooks in ``chapters/`` import it and explain it.

``import selfevo_lite`` registers the gymnasium environment :data:`ENV_ID` (``selfevo_lite/MixedTraffic-v0``),
so ``gymnasium.make("selfevo_lite/MixedTraffic-v0")`` works after it; ``gymnasium.make("selfevo_lite:selfevo_lite/
MixedTraffic-v0")`` imports the package itself. The registration names the env class by its import path, so
the package import stays cheap: gymnasium's registry (and numpy) only, no highway-env, no torch; those load at
the first ``gymnasium.make``. The same :func:`register_envs` is the package's ``gymnasium.envs`` entry point
(``pyproject.toml``), for gymnasium releases that load plugins at their own import.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: the id of :class:`selfevo_lite.env.MixedTrafficEnv` in gymnasium's registry
ENV_ID = "selfevo_lite/MixedTraffic-v0"


def register_envs() -> None:
    """Register :data:`ENV_ID` with gymnasium (once; a second call changes nothing)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="selfevo_lite.env:MixedTrafficEnv")


register_envs()
