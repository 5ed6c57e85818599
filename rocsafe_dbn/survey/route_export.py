"""Plan exports: GeoJSON (waypoints, depot, one LineString per drone), CSV, QGroundControl ``.plan``.

Coordinates: for a WGS84 grid, ``[lon, lat]`` (RFC 7946 order) in GeoJSON and
``lon,lat`` columns in CSV; for a planar grid, local ``[x, y]`` metres and ``x,y``
columns (GeoJSON consumers then need to be told the frame: the collection carries
``"crs": "planar"``). QGroundControl missions need latitude/longitude, so they are
refused for planar grids.

Each drone flies from its own depot (``SurveyProblem.depots``; the shared depot unless
given per drone): routes, CSV rows and missions start and end there, and the GeoJSON
has one depot Point per distinct depot (``drones``: who flies from it).

QGroundControl plan (``fileType: "Plan"``, ``version: 1``): one mission per sortie,
since batteries are swapped on the ground. Items, all ``SimpleItem``:
``MAV_CMD_NAV_TAKEOFF`` (22) at the drone's depot (also its ``plannedHomePosition``), ``MAV_CMD_NAV_WAYPOINT`` (16) at every
waypoint with the sample time as hold time (param 1), ``MAV_CMD_NAV_RETURN_TO_LAUNCH``
(20). Altitudes are relative to home (``frame`` 3, ``MAV_FRAME_GLOBAL_RELATIVE_ALT``).
A drone with one sortie gets ``drone{k}.plan``; with several, ``drone{k}_sortie{j}.plan``.
"""

from __future__ import annotations

import csv
import json
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from rocsafe_dbn.survey.grid import WaypointGrid
from rocsafe_dbn.survey.routing.plan import RoutePlan, SurveyProblem

__all__ = [
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "depot_output_coordinates",
    "qgc_mission",
    "routes_to_geojson",
    "write_qgc_plans",
    "write_routes_csv",
    "write_routes_geojson",
]

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
_MAV_FRAME_MISSION = 2
_MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
_MAV_AUTOPILOT_PX4 = 12
_MAV_TYPE_QUADROTOR = 2


def _check(grid: WaypointGrid, problem: SurveyProblem) -> None:
    if grid.n_points != problem.n:
        raise ValueError(f"the grid has {grid.n_points} waypoints but the plan {problem.n}")


def _waypoint_output(grid: WaypointGrid) -> np.ndarray:
    return grid.lonlat if grid.lonlat is not None else grid.xy


def depot_output_coordinates(
    grid: WaypointGrid, problem: SurveyProblem, drone: int | None = None
) -> tuple[float, float]:
    """Drone ``drone``'s depot (the shared depot for ``None``) as ``(lon, lat)`` for a
    WGS84 grid, ``(x, y)`` metres for a planar one."""
    x, y = problem.depot if drone is None else problem.depots[drone]
    if grid.projection is None:
        return float(x), float(y)
    lon, lat = grid.projection.to_lonlat(x, y)
    return float(lon), float(lat)


def _depot_groups(problem: SurveyProblem) -> list[tuple[int, list[int]]]:
    """Distinct depots as (first drone there, all drones there), in drone order."""
    groups: list[tuple[int, list[int]]] = []
    for k in range(problem.k):
        for first, members in groups:
            if (problem.depots[first] == problem.depots[k]).all():
                members.append(k)
                break
        else:
            groups.append((k, [k]))
    return groups


def _drone_path(route, out: np.ndarray, depot: tuple[float, float]) -> list[list[float]]:
    path: list[list[float]] = []
    for sortie in route.sorties:
        path.append(list(depot))
        path.extend(out[sortie].tolist())
    path.append(list(depot))
    return path


def routes_to_geojson(plan: RoutePlan, problem: SurveyProblem, grid: WaypointGrid) -> dict[str, Any]:
    """A ``FeatureCollection``: a Point per waypoint (``index``, ``row``, ``col``, ``drone``,
    ``order``), a Point per distinct depot (``role: "depot"``, ``drones``), a LineString per drone through
    all its sorties (``drone``, ``length_m``, ``time_s``, ``sorties``, ``recharges``), and
    the plan summary (``longest_time_s``, ``lower_bound_time_s``, ...) as foreign members."""
    _check(grid, problem)
    out = _waypoint_output(grid)
    owner = np.full(problem.n, -1)
    order = np.full(problem.n, -1)
    for route in plan.routes:
        owner[route.waypoints] = route.drone
        order[route.waypoints] = np.arange(len(route.waypoints))
    features: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": out[i].tolist()},
            "properties": {
                "role": "waypoint",
                "index": i,
                "row": int(grid.cells[i, 0]),
                "col": int(grid.cells[i, 1]),
                "drone": int(owner[i]),
                "order": int(order[i]),
            },
        }
        for i in range(problem.n)
    ]
    for first, members in _depot_groups(problem):
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": list(depot_output_coordinates(grid, problem, first))},
                "properties": {"role": "depot", "drones": members},
            }
        )
    for route in plan.routes:
        depot = depot_output_coordinates(grid, problem, route.drone)
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": _drone_path(route, out, depot)},
                "properties": {
                    "role": "route",
                    "drone": route.drone,
                    "length_m": round(route.length_m, 3),
                    "time_s": round(route.time_s, 3),
                    "sorties": len(route.sorties),
                    "recharges": route.recharges,
                },
            }
        )
    summary = plan.to_dict()
    return {
        "type": "FeatureCollection",
        "crs": grid.crs.value,
        "longest_time_s": summary["longest_time_s"],
        "lower_bound_time_s": summary["lower_bound_time_s"],
        "even_split_time_s": summary["even_split_time_s"],
        "method": summary["method"],
        "backend": summary["backend"],
        "features": features,
    }


def write_routes_geojson(
    path: str | PathLike[str], plan: RoutePlan, problem: SurveyProblem, grid: WaypointGrid
) -> None:
    """Write :func:`routes_to_geojson` to ``path``."""
    Path(path).write_text(json.dumps(routes_to_geojson(plan, problem, grid)) + "\n", encoding="utf-8")


def write_routes_csv(
    path: str | PathLike[str], plan: RoutePlan, problem: SurveyProblem, grid: WaypointGrid
) -> None:
    """One row per stop: ``drone, sortie, step, kind (depot|waypoint), waypoint, row, col``
    and the coordinates (``lon, lat`` or ``x, y``); ``waypoint``, ``row``, ``col`` are empty
    at the depot (the drone's own)."""
    _check(grid, problem)
    out = _waypoint_output(grid)
    names = ("lon", "lat") if grid.lonlat is not None else ("x", "y")
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["drone", "sortie", "step", "kind", "waypoint", "row", "col", *names])
        for route in plan.routes:
            depot = depot_output_coordinates(grid, problem, route.drone)
            for j, sortie in enumerate(route.sorties):
                rows = [("depot", None)] + [("waypoint", int(w)) for w in sortie] + [("depot", None)]
                for step, (kind, w) in enumerate(rows):
                    if w is None:
                        writer.writerow([route.drone, j, step, kind, "", "", "", *depot])
                    else:
                        r, c = grid.cells[w]
                        writer.writerow([route.drone, j, step, kind, w, int(r), int(c), *out[w].tolist()])


def _item(seq: int, command: int, frame: int, params: list, altitude: float | None) -> dict[str, Any]:
    item: dict[str, Any] = {
        "autoContinue": True,
        "command": command,
        "doJumpId": seq,
        "frame": frame,
        "params": params,
        "type": "SimpleItem",
    }
    if altitude is not None:
        item.update({"AMSLAltAboveTerrain": None, "Altitude": altitude, "AltitudeMode": 1})
    return item


def qgc_mission(
    lonlat: np.ndarray,
    home_lonlat: tuple[float, float],
    altitude_m: float,
    cruise_speed_m_s: float,
    hold_s: float,
) -> dict[str, Any]:
    """A QGroundControl plan document for one sortie.

    Parameters
    ----------
    lonlat:
        ``(m, 2)`` waypoints in visiting order, degrees.
    home_lonlat:
        Depot (take-off and return), degrees.
    altitude_m:
        Flight altitude above home, metres (> 0).
    cruise_speed_m_s:
        The drone's speed (QGC's ``cruiseSpeed`` and ``hoverSpeed``).
    hold_s:
        Hold time at every waypoint (the sample time).
    """
    if not altitude_m > 0:
        raise ValueError(f"altitude must be positive (metres above home), got {altitude_m!r}")
    lon0, lat0 = home_lonlat
    items = [
        _item(1, MAV_CMD_NAV_TAKEOFF, _MAV_FRAME_GLOBAL_RELATIVE_ALT,
              [0, 0, 0, None, lat0, lon0, altitude_m], altitude_m)
    ]
    for lon, lat in np.asarray(lonlat, dtype=float).tolist():
        items.append(
            _item(len(items) + 1, MAV_CMD_NAV_WAYPOINT, _MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  [hold_s, 0, 0, None, lat, lon, altitude_m], altitude_m)
        )
    items.append(_item(len(items) + 1, MAV_CMD_NAV_RETURN_TO_LAUNCH, _MAV_FRAME_MISSION,
                       [0, 0, 0, 0, 0, 0, 0], None))
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": _MAV_AUTOPILOT_PX4,
            "vehicleType": _MAV_TYPE_QUADROTOR,
            "globalPlanAltitudeMode": 1,
            "cruiseSpeed": cruise_speed_m_s,
            "hoverSpeed": cruise_speed_m_s,
            "plannedHomePosition": [lat0, lon0, 0],
            "items": items,
        },
    }


def write_qgc_plans(
    directory: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    altitude_m: float = 30.0,
) -> list[Path]:
    """Write one QGroundControl ``.plan`` per drone sortie into ``directory`` (created);
    each mission's home, take-off and return point is that drone's depot.

    Returns the paths written, in drone then sortie order.

    Raises
    ------
    ValueError
        For a planar grid (QGroundControl needs latitude and longitude).
    """
    _check(grid, problem)
    if grid.lonlat is None:
        raise ValueError("QGroundControl plans need a WGS84 (lat/lon) grid, got a planar one")
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for route in plan.routes:
        spec = problem.drones[route.drone]
        home = depot_output_coordinates(grid, problem, route.drone)
        for j, sortie in enumerate(route.sorties):
            name = f"drone{route.drone}.plan" if len(route.sorties) == 1 else f"drone{route.drone}_sortie{j}.plan"
            doc = qgc_mission(grid.lonlat[sortie], home, altitude_m, spec.speed_m_s, spec.sample_time_s)
            (folder / name).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
            written.append(folder / name)
    return written
