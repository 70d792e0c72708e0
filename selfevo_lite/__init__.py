"""selfevo-lite: a teaching and reproduction book for Yang et al., "A Safety-Oriented Self-Learning
Algorithm for Autonomous Driving: Evolution Starting from a Basic Model".

The package is the source of truth; the notebooks in ``chapters/`` import it and explain it.

``import selfevo_lite`` registers the gymnasium environment :data:`ENV_ID` (``selfevo_lite/MixedTraffic-v0``),
so ``gymnasium.make("selfevo_lite/MixedTraffic-v0")`` works after it; ``gymnasium.make("selfevo_lite:selfevo_lite/
MixedTraffic-v0")`` imports the package itself. The registration names the env class by its import path, so
the package import stays cheap: gymnasium's registry (and numpy) only, no highway-env, no torch; those load at
the first ``gymnasium.make``. The same :func:`register_envs` is the package's ``gymnasium.envs`` entry point
(``pyproject.toml``), for gymnasium releases that load plugins at their own import.

The floor plan: the modules by floor, in the book's order of ideas. A module imports only from its own
floor and the floors above it (``tests/test_floor_plan.py`` checks both this and that every module is
listed once), so ``rho/`` reads scenes and never the env, and the foundations know nothing of the book.

======  ==============================  ====================================================================
floor   what it holds                   modules
======  ==============================  ====================================================================
0       foundations (every chapter)     paths config config_options kinematics scene manifest figstyle stats
                                        significance discretise raytasks
1       the driving MDP (chapter 1)     reward state traffic env_config road_users env rule_driver scenarios
2       the basic model (chapter 2)     demos expert demo_recorder basic_model bc_training
3       the RHO (chapter 5)             rho rho_bench
4       the method (chapters 3–4)       mixing agents
5       the experiments (chapters 6–7)  train_config method_setup episode_loop training training_cli sweep
                                        train_status evaluation evaluation_cli metrics consistency mechanism
                                        episode_log claims ablation calibration
6       figures and tables              bev diagram plots plots_ch6 plots_ch7 replay3d results_table figures
7       the course and the commands     exercises cli __main__
======  ==============================  ====================================================================

``rho`` and ``exercises`` are subpackages, each with its own table of modules in its ``__init__``.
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
