"""Survey planning: waypoint grids over map polygons (and, later, multi-drone routes)."""

from rocsafe_dbn.survey.geodesy import LocalProjection, geodesic_distance
from rocsafe_dbn.survey.grid import WaypointGrid, waypoint_grid
from rocsafe_dbn.survey.points_io import (
    points_to_geojson,
    read_points_geojson,
    write_points_csv,
    write_points_geojson,
)
from rocsafe_dbn.survey.polygon import (
    CRS,
    SurveyPolygon,
    polygon_from_geojson,
    polygon_to_geojson,
    read_polygon_geojson,
)

__all__ = [
    "CRS",
    "LocalProjection",
    "SurveyPolygon",
    "WaypointGrid",
    "geodesic_distance",
    "points_to_geojson",
    "polygon_from_geojson",
    "polygon_to_geojson",
    "read_points_geojson",
    "read_polygon_geojson",
    "waypoint_grid",
    "write_points_csv",
    "write_points_geojson",
]
