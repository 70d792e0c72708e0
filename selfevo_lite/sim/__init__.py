"""The driving MDP of chapter 1: the env, its road users and scenarios, the paper's state and reward,
and the rule driver (the IDM + MOBIL baseline).

The wing reads the foundations only (``config``, ``kinematics``, ``scene``); nothing here knows of the
basic model, the RHO or the learner, and ``rho/`` plans on :class:`selfevo_lite.scene.Scene` views without
importing the env.

=================  ===========================================================================
module             what it holds
=================  ===========================================================================
``env_config``     :class:`EnvConfig` (every field with its unit) and the named variants ``--env`` takes
``reward``         the paper's reward r = 1.5·Δx + 0.5·v/v_max − 5·crash + 10·success, term by term
``traffic``        neighbour queries computed once per simulation step
``road_users``     IDM/MOBIL traffic, the ego, the crossing pedestrians and the parked obstacles
``state``          the 259-d state s = [S_ego, S_navi, S_lidar] built from the scene view
``env``            :class:`MixedTrafficEnv` (gymnasium; ``selfevo_lite/MixedTraffic-v0``)
``rule_driver``    the rule-based ego driver (IDM + MOBIL) reading only the scene view
``scenarios``      chapter 7's test course and dense mixed-traffic scene, in the same env
=================  ===========================================================================
"""
