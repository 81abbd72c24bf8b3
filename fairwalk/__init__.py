"""FairWalk's command line: the top of the tree, which nothing below imports.

Layers, bottom up: ``rdw_core`` (the paper's method), ``rdw_sim`` (simulator and
comparison methods), ``server.room`` (the pure room), ``server.shell`` (the service),
``clients`` and ``experiments`` (bots, sweeps), and this package.
"""

__version__ = "0.1.0"
