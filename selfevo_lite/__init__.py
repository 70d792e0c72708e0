"""selfevo-lite: a teaching and reproduction book for Yang et al., "A Safety-Oriented Self-Learning
Algorithm for Autonomous Driving: Evolution Starting from a Basic Model".

The package is the source of truth; the notebooks in ``chapters/`` import it and explain it.

``import selfevo_lite`` registers the gymnasium environment :data:`ENV_ID` (``selfevo_lite/MixedTraffic-v0``),
so ``gymnasium.make("selfevo_lite/MixedTraffic-v0")`` works after it; ``gymnasium.make("selfevo_lite:selfevo_lite/
MixedTraffic-v0")`` imports the package itself. The registration names the env class by its import path, so
the package import stays cheap: gymnasium's registry (and numpy) only, no highway-env, no torch; those load at
the first ``gymnasium.make``. The same :func:`register_envs` is the package's ``gymnasium.envs`` entry point
(``pyproject.toml``), for gymnasium releases that load plugins at their own import.

The floor plan: the top-level modules and the wings (subpackages) by floor, in the book's order of ideas.
A module imports only from its own floor and the floors above it (``tests/test_floor_plan.py`` checks this,
that every top-level module and wing is listed once, and that every wing's ``__init__`` lists its own
modules), so ``sim/`` and ``rho/`` sit side by side without knowing each other, ``rho/`` reads scenes and
never the env, and the foundations know nothing of the book.

======  ==============================  ====================================================================
floor   what it holds                   modules and wings
======  ==============================  ====================================================================
0       foundations (every chapter)     paths config scene kinematics discretise manifest
1       the driving MDP (chapter 1)     sim
2       the basic model (chapter 2)     bc
3       the RHO (chapter 5)             rho
4       the method (chapters 3–4)       mixing agents train_config method_setup
5       the experiments (chapters 6–7)  study
6       training (chapters 4 and 6)     train
7       figures and tables              figures
8       the course and the commands     exercises cli __main__
======  ==============================  ====================================================================

Each wing (``sim``, ``bc``, ``rho``, ``study``, ``train``, ``figures``, ``exercises``) has its own table of
modules in its ``__init__``.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

#: the id of :class:`selfevo_lite.sim.env.MixedTrafficEnv` in gymnasium's registry
ENV_ID = "selfevo_lite/MixedTraffic-v0"


def register_envs() -> None:
    """Register :data:`ENV_ID` with gymnasium (once; a second call changes nothing)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="selfevo_lite.sim.env:MixedTrafficEnv")


register_envs()
