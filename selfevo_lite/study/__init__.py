"""The experiments of chapters 6 and 7: driving a method over seeded episodes, the metrics, the
statistics and the paper's claims, the RHO ablations and the recorded episodes.

=================  ===========================================================================
module             what it holds
=================  ===========================================================================
``episode_loop``   the one decision loop (:func:`drive_episode`) and its observers' hooks
``metrics``        the per-episode metrics beyond return, speed and collisions (units there)
``stats``          t-intervals of means, Wilson intervals of rates (plain Python)
``significance``   Fisher, Boschloo and Welch tests, and the seeds a difference needs (scipy.stats)
``evaluation``     :func:`evaluate`: a method on seeded episodes, its summary and its JSON
``evaluation_cli`` ``evaluate``, ``evaluate-all`` and ``rule-eval``
``raytasks``       one Ray task per CPU, here or on a cluster, with nothing lost on a failure
``consistency``    which n the trained agents pick and how often the lateral target moves
``mechanism``      P(collision | the ego's speed when a pedestrian steps out)
``claims``         the paper's claims, one numbered row each, with their tests and verdicts
``ablation``       the shipped RHO policies under a changed RHO (``rho-ablation``, ``crash-rerun``)
``calibration``    the env variants measured with the rule driver (``calibrate-env``)
``episode_log``    chapter 7's recorded episodes (``record-episodes``)
``rho_bench``      the RHO timed on scenes recorded from the env (``rho-bench``)
=================  ===========================================================================
"""
