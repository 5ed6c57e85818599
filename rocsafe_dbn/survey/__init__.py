"""Survey planning: waypoint grids over map polygons and routes for several drones."""

import lazy_loader

# Each name loads its submodule when first used (the names are those of __init__.pyi): the
# search imports one submodule without the whole survey stack (shapely, pyproj, scipy.optimize).
__getattr__, __dir__, __all__ = lazy_loader.attach_stub(__name__, __file__)
