"""Plan exports: GeoJSON (waypoints, depot, one LineString per drone), CSV, QGroundControl
``.plan`` and MAVLink waypoint files (``QGC WPL 110``).

Coordinates: for a WGS84 grid, ``[lon, lat]`` (RFC 7946 order) in GeoJSON and
``lon,lat`` columns in CSV; for a planar grid, local ``[x, y]`` metres and ``x,y``
columns (GeoJSON consumers then need to be told the frame: the collection carries
``"crs": "planar"``). QGroundControl missions need latitude/longitude, so they are
refused for planar grids.

Each drone flies from its own depot (``SurveyProblem.depots``; the shared depot unless
given per drone): routes, CSV rows and missions start and end there, and the GeoJSON
has one depot Point per distinct depot (``drones``: who flies from it).

Missions (both formats): one per sortie, since batteries are swapped on the ground. Items:
``MAV_CMD_NAV_TAKEOFF`` (22) at the drone's depot, ``MAV_CMD_DO_CHANGE_SPEED`` (178: the
drone's planned ground speed, so that the flight times and battery margins of the plan
hold rather than the vehicle's default speed), ``MAV_CMD_NAV_WAYPOINT`` (16) at every
waypoint with the sample time as hold time (param 1), ``MAV_CMD_NAV_RETURN_TO_LAUNCH``
(20). Navigation items use ``frame`` 3 (``MAV_FRAME_GLOBAL_RELATIVE_ALT``, altitude above
home); the speed change and the return use ``frame`` 2 (``MAV_FRAME_MISSION``), as
QGroundControl writes them. The home position is the drone's depot at ``home_altitude_m``
(metres above mean sea level). The altitude is the drone's ``altitude_m``, the one its
sortie times were planned with (take-off climb and landing descent included).

* QGroundControl plan (``fileType: "Plan"``, ``version: 1``): ``SimpleItem`` items, the
  home as ``plannedHomePosition``; ``drone{k}.plan`` for a drone with one sortie,
  ``drone{k}_sortie{j}.plan`` with several.
* WPL 110 (the plain-text mission format of ArduPilot's and other ground stations'
  tools): a ``QGC WPL 110`` header, then one tab-separated line per item, ``seq current
  frame command p1 p2 p3 p4 lat lon alt autocontinue``; line 0 is the home position
  (``frame`` 0, ``MAV_FRAME_GLOBAL``, altitude above mean sea level, ``current`` 1), the
  items above follow from ``seq`` 1. Coordinates are written in full (shortest
  round-trip repr of the float). ``drone{k}.waypoints`` / ``drone{k}_sortie{j}.waypoints``.
"""

from __future__ import annotations

import csv
import json
import math
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from rocsafe_dbn.survey.grid import WaypointGrid
from rocsafe_dbn.survey.routing.plan import RoutePlan, SurveyProblem

__all__ = [
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "depot_output_coordinates",
    "qgc_mission",
    "routes_to_geojson",
    "wpl_mission",
    "write_qgc_plans",
    "write_routes_csv",
    "write_routes_geojson",
    "write_wpl_files",
]

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
_MAV_FRAME_GLOBAL = 0
_MAV_FRAME_MISSION = 2
_MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
_MAV_AUTOPILOT_PX4 = 12
_MAV_TYPE_QUADROTOR = 2
_SPEED_TYPE_GROUND = 1  # DO_CHANGE_SPEED param 1: the plan's speeds are over the ground
_NO_CHANGE = -1  # DO_CHANGE_SPEED param 3 (throttle): leave it alone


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


def _mission_items(
    lonlat: np.ndarray, home_lonlat: tuple[float, float], altitude_m: float, speed_m_s: float, hold_s: float,
    waypoints_only: bool = False,
) -> list[tuple[int, int, list[float]]]:
    """``(command, frame, params)`` of one sortie's mission items (home excluded); params
    are the 7 MAVLink parameters, ``lat, lon, alt`` in 5-7. ``waypoints_only``: the
    waypoint items alone (for a drone already in the air: no take-off, speed or return)."""
    if not altitude_m > 0:
        raise ValueError(f"altitude must be positive (metres above home), got {altitude_m!r}")
    if not speed_m_s > 0:
        raise ValueError(f"speed must be positive (metres per second), got {speed_m_s!r}")
    lon0, lat0 = home_lonlat
    waypoints = [(MAV_CMD_NAV_WAYPOINT, _MAV_FRAME_GLOBAL_RELATIVE_ALT, [hold_s, 0.0, 0.0, 0.0, lat, lon, altitude_m])
                 for lon, lat in np.asarray(lonlat, dtype=float).reshape(-1, 2).tolist()]
    if waypoints_only:
        return waypoints
    items = [
        (MAV_CMD_NAV_TAKEOFF, _MAV_FRAME_GLOBAL_RELATIVE_ALT, [0.0, 0.0, 0.0, 0.0, lat0, lon0, altitude_m]),
        (MAV_CMD_DO_CHANGE_SPEED, _MAV_FRAME_MISSION,
         [_SPEED_TYPE_GROUND, speed_m_s, _NO_CHANGE, 0.0, 0.0, 0.0, 0.0]),
    ]
    items += waypoints
    items.append((MAV_CMD_NAV_RETURN_TO_LAUNCH, _MAV_FRAME_MISSION, [0.0] * 7))
    return items


def qgc_mission(
    lonlat: np.ndarray,
    home_lonlat: tuple[float, float],
    altitude_m: float,
    cruise_speed_m_s: float,
    hold_s: float,
    home_altitude_m: float = 0.0,
    waypoints_only: bool = False,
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
        The drone's planned speed: the ``MAV_CMD_DO_CHANGE_SPEED`` item, and QGC's
        ``cruiseSpeed`` and ``hoverSpeed`` (its defaults for time estimates).
    hold_s:
        Hold time at every waypoint (the sample time).
    home_altitude_m:
        Altitude of the home position above mean sea level, metres.
    waypoints_only:
        The waypoint items alone, without take-off, speed change and return (the next
        waypoint of a drone in the air, :meth:`rocsafe_dbn.live.LiveSearch.next_mission`).
    """
    lon0, lat0 = home_lonlat
    items: list[dict[str, Any]] = []
    for command, frame, params in _mission_items(lonlat, home_lonlat, altitude_m, cruise_speed_m_s, hold_s,
                                                 waypoints_only):
        item: dict[str, Any] = {
            "autoContinue": True,
            "command": command,
            "doJumpId": len(items) + 1,
            "frame": frame,
            "params": params,
            "type": "SimpleItem",
        }
        if frame == _MAV_FRAME_GLOBAL_RELATIVE_ALT:
            # QGC's own fields for a navigation item: altitude relative to home (mode 1).
            item.update({"AMSLAltAboveTerrain": None, "Altitude": altitude_m, "AltitudeMode": 1})
        items.append(item)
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
            "plannedHomePosition": [lat0, lon0, float(home_altitude_m)],
            "items": items,
        },
    }


def _number(value: float) -> str:
    # Integers as integers (command-like params read better), others in full precision.
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(float(value))


def wpl_mission(
    lonlat: np.ndarray,
    home_lonlat: tuple[float, float],
    altitude_m: float,
    speed_m_s: float,
    hold_s: float,
    home_altitude_m: float = 0.0,
    waypoints_only: bool = False,
) -> str:
    """The ``QGC WPL 110`` text of one sortie (see the module docstring).

    Parameters are those of :func:`qgc_mission`.
    """
    lon0, lat0 = home_lonlat
    lines = ["QGC WPL 110"]
    home = [0.0, 0.0, 0.0, 0.0, lat0, lon0, float(home_altitude_m)]
    rows = [(MAV_CMD_NAV_WAYPOINT, _MAV_FRAME_GLOBAL, home)]
    rows += _mission_items(lonlat, home_lonlat, altitude_m, speed_m_s, hold_s, waypoints_only)
    for seq, (command, frame, params) in enumerate(rows):
        fields = [seq, 1 if seq == 0 else 0, frame, command]
        lines.append("\t".join([*map(str, fields), *map(_number, params), "1"]))
    return "\n".join(lines) + "\n"


def _mission_altitudes(problem: SurveyProblem, altitude_m: float | None) -> list[float]:
    """Each drone's mission altitude: its ``altitude_m``, which ``altitude_m`` (when given)
    must equal, since the plan's sortie times and charges hold only at that altitude."""
    out = []
    for k, spec in enumerate(problem.drones):
        if altitude_m is not None and not math.isclose(float(altitude_m), spec.altitude_m, rel_tol=1e-9):
            raise ValueError(
                f"altitude {altitude_m!r} m differs from drone {k}'s altitude_m "
                f"{spec.altitude_m!r} m, at which its sortie times were planned; plan with "
                f"altitude_m={altitude_m!r} (drone key, or --altitude) or leave the altitude out"
            )
        if not spec.altitude_m > 0:
            raise ValueError(
                f"drone {k}'s altitude_m is {spec.altitude_m!r}: a mission needs a positive "
                "altitude above home"
            )
        out.append(spec.altitude_m)
    return out


def _write_missions(
    directory: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    altitude_m: float | None,
    home_altitude_m: float,
    suffix: str,
    render,
) -> list[Path]:
    _check(grid, problem)
    if grid.lonlat is None:
        raise ValueError("mission files need a WGS84 (lat/lon) grid, got a planar one")
    altitudes = _mission_altitudes(problem, altitude_m)
    if not (isinstance(home_altitude_m, (int, float)) and np.isfinite(home_altitude_m)):
        raise ValueError(f"home altitude must be a finite number of metres, got {home_altitude_m!r}")
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for route in plan.routes:
        spec = problem.drones[route.drone]
        home = depot_output_coordinates(grid, problem, route.drone)
        for j, sortie in enumerate(route.sorties):
            stem = f"drone{route.drone}" if len(route.sorties) == 1 else f"drone{route.drone}_sortie{j}"
            text = render(
                grid.lonlat[sortie], home, altitudes[route.drone], spec.speed_m_s, spec.sample_time_s, home_altitude_m
            )
            (folder / f"{stem}{suffix}").write_text(text, encoding="utf-8")
            written.append(folder / f"{stem}{suffix}")
    return written


def write_qgc_plans(
    directory: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    altitude_m: float | None = None,
    home_altitude_m: float = 0.0,
) -> list[Path]:
    """Write one QGroundControl ``.plan`` per drone sortie into ``directory`` (created);
    each mission's home, take-off and return point is that drone's depot, at
    ``home_altitude_m`` above mean sea level. Missions fly at each drone's ``altitude_m``;
    ``altitude_m``, when given, must equal it (the plan was timed at that altitude).

    Returns the paths written, in drone then sortie order.

    Raises
    ------
    ValueError
        For a planar grid (QGroundControl needs latitude and longitude), or an altitude
        other than the drones' ``altitude_m``.
    """

    def render(*args) -> str:
        return json.dumps(qgc_mission(*args), indent=2) + "\n"

    return _write_missions(directory, plan, problem, grid, altitude_m, home_altitude_m, ".plan", render)


def write_wpl_files(
    directory: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    altitude_m: float | None = None,
    home_altitude_m: float = 0.0,
) -> list[Path]:
    """Write one ``QGC WPL 110`` waypoint file per drone sortie into ``directory``
    (created), named as the ``.plan`` files with the suffix ``.waypoints``; altitudes as in
    :func:`write_qgc_plans`.

    Returns the paths written, in drone then sortie order.

    Raises
    ------
    ValueError
        For a planar grid (the format needs latitude and longitude).
    """
    return _write_missions(directory, plan, problem, grid, altitude_m, home_altitude_m, ".waypoints", wpl_mission)
