from .coverage import coverage_path
from .drones import (
    DroneFile,
    DroneSpec,
    identical_drones,
    load_drone_config,
    load_drone_file,
)
from .geodesy import LocalProjection, geodesic_distance
from .grid import Anchor, WaypointGrid, waypoint_grid
from .points_io import (
    points_to_geojson,
    read_points_geojson,
    write_points_csv,
    write_points_geojson,
)
from .polygon import (
    CRS,
    SurveyPolygon,
    polygon_from_geojson,
    polygon_to_geojson,
    read_polygon_geojson,
)

# Routes (see rocsafe_dbn.survey.routing, route_export and maps).
from .routing import Backend, Method, RoutePlan, SurveyProblem, plan_routes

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
