"""The basic model of chapter 2: demonstrations, the scripted expert that drives them, and the
transformer encoder learned from them by behaviour cloning (paper Sec. IV.B).

=================  ===========================================================================
module             what it holds
=================  ===========================================================================
``demos``          the demonstration log format and the label slicing ã = [v_f, d_f]
``expert``         the scripted careful expert behind ``data/demos/`` and its data card
``demo_recorder``  drive the env yourself (keyboard, joystick, G29) and record demonstrations
``basic_model``    the transformer encoder (and the MLP baseline), its checkpoint and its loader
``bc_training``    the behaviour-cloning loop and ``train-bc``
=================  ===========================================================================
"""
