"""Every figure and table of the book, drawn from the shipped logs.

=================  ===========================================================================
module             what it holds
=================  ===========================================================================
``figstyle``       the book's one palette (the ego, road users, the road and the five methods)
``bev``            the bird's-eye view of a :class:`selfevo_lite.scene.Scene`
``diagram``        the method's architecture (the paper's Fig. 1) and ``architecture``
``plots``          the figures of chapters 3 and 6 (learning curves, the table's bars, λ and η)
``plots_ch6``      chapter 6's figures of the mechanism
``plots_ch7``      chapter 7's figures of the recorded episodes
``results_table``  the results table beside the paper's Table I, and the claims
``replay3d``       the meshcat 3D replay of a recorded episode (``replay3d``)
``regenerate``     ``figures``: every shipped figure and the table again, from the logs
=================  ===========================================================================
"""
