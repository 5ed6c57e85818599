"""Survey planning: waypoint grids over map polygons and routes for several drones."""

from rocsafe_dbn.survey.coverage import coverage_path
from rocsafe_dbn.survey.drones import (
    DroneFile,
    DroneSpec,
    identical_drones,
    load_drone_config,
    load_drone_file,
)
from rocsafe_dbn.survey.geodesy import LocalProjection, geodesic_distance
from rocsafe_dbn.survey.grid import Anchor, WaypointGrid, waypoint_grid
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

# Routes (see rocsafe_dbn.survey.routing, route_export and maps).
from rocsafe_dbn.survey.routing import Backend, Method, RoutePlan, SurveyProblem, plan_routes

__all__ = [
    "CRS",
    "Anchor",
    "Backend",
    "DroneFile",
    "DroneSpec",
    "LocalProjection",
    "Method",
    "RoutePlan",
    "SurveyPolygon",
    "SurveyProblem",
    "WaypointGrid",
    "coverage_path",
    "geodesic_distance",
    "identical_drones",
    "load_drone_config",
    "load_drone_file",
    "plan_routes",
    "points_to_geojson",
    "polygon_from_geojson",
    "polygon_to_geojson",
    "read_points_geojson",
    "read_polygon_geojson",
    "waypoint_grid",
    "write_points_csv",
    "write_points_geojson",
]
