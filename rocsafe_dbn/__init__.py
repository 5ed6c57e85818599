"""rocsafe-dbn: Dynamic Bayesian Network search planning for drone teams in hazardous scenes.

Subpackages follow the mathematics (see README, "Architecture"):

- ``models``      declared 2-time-slice DBNs (variables, CPDs, builders of the search model)
- ``inference``   exact filtering, evidence likelihood, prediction, smoothing, grid fast paths
- ``sprt``        Wald's sequential probability ratio test, the stopping rule
- ``strategies``  move selection (one protocol for all)
- ``simulation``  the true world, evidence simulator, agents and the Monte Carlo engine
- ``survey``      waypoint grids over polygons and multi-drone routes
- ``plotting``    matplotlib figures
- ``cli``         the ``rocsafe-dbn`` command line
"""

__version__ = "0.1.0"
