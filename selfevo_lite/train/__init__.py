"""Training the learned methods with SAC (chapters 4 and 6): the resumable loop, its commands, the
sweeps on Ray and the state of each run.

=================  ===========================================================================
module             what it holds
=================  ===========================================================================
``config_options`` a config dataclass as command-line options (``train --FIELD``, ``--rho.FIELD``)
``training``       the resumable SAC training loop (:class:`Trainer`) and its checkpoints
``training_cli``   ``train`` and ``train-all``
``sweep``          method × seed runs as Ray tasks (``sweep``)
``train_status``   where each run stands and the hours left (``train-status``)
=================  ===========================================================================
"""
