"""Routes for a team of drones over survey waypoints.

``nearest``: the nearest-neighbour round robin baseline (kd-tree); ``bounds``: lower
bounds on the longest route; ``solver`` (OR-Tools, batteries) and ``pyvrp_backend``
(PyVRP cap search): optimisers; ``plan``: problem and result types; ``planner``: the
entry point :func:`plan_routes`.
"""

import lazy_loader

# Each name loads its submodule when first used (the names are those of __init__.pyi): the
# search imports one submodule without the whole survey stack (shapely, pyproj, scipy.optimize).
__getattr__, __dir__, __all__ = lazy_loader.attach_stub(__name__, __file__)
