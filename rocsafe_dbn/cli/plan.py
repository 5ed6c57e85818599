"""``rocsafe-dbn plan``: routes for K drones over a points file, with exports and maps."""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn.cli._help import HelpFormatter, examples

# argparse takes an argument starting with "-" for an option unless it looks like a
# negative number, and "-33.86,151.21" does not; widen its test (this parser has no
# option that looks like a number) so that southern and western depots need no "=".
_NEGATIVE_NUMBERS = re.compile(r"^-\d+$|^-\d*\.\d+$|^-[\d.]+\s*,\s*-?[\d.]+$")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "plan",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn plan points.geojson --drones 3 --time-limit 10 -o routes.geojson',
            'rocsafe-dbn plan points.geojson --drone-config experiments/survey/drones.toml --time-limit 10 --qgc missions/',
        ),
        help="routes for several drones over a waypoints GeoJSON (from `rocsafe-dbn grid`)",
        description=(
            "Partition the waypoints among the drones, minimising the longest route time "
            "(flight + sampling + recharges). The shared depot is --depot, by default waypoint 0 "
            "(for a grid, the first point of its southernmost row, next to the bounding box's "
            "minimum corner); a [[drone]] table in --drone-config may give that drone its own "
            "depot = [lat, lon]. Prints a table, or the plan as JSON with --json."
        ),
    )
    parser._negative_number_matcher = _NEGATIVE_NUMBERS
    parser.add_argument("points", metavar="POINTS.geojson", help="waypoints file written by `rocsafe-dbn grid`")
    add_drone_options(parser)
    add_solver_options(parser, ("auto", "sorties", "pyvrp", "ortools"),
                       "solver backend (auto: PyVRP without battery limits, the battery-aware "
                       "sortie search with them; see docs/survey.md)")
    parser.add_argument("-o", "--output", metavar="ROUTES.geojson", help="write waypoints, depot and routes as GeoJSON")
    parser.add_argument("--csv", metavar="ROUTES.csv", help="write the routes stop by stop as CSV")
    add_mission_options(parser)
    parser.add_argument("--map", metavar="PLAN.html", help="write an interactive HTML map")
    parser.add_argument("--png", metavar="PLAN.png", help="write a static PNG map")
    parser.add_argument("--polygon", metavar="POLYGON.geojson", help="polygon to draw on the maps")
    parser.add_argument("--json", action="store_true", help="print the plan as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def add_drone_options(parser: argparse.ArgumentParser, *, as_given: bool = False) -> None:
    """The fleet's options: --drones, --drone-config, --depot and --altitude (``replan`` takes
    them as they were given to ``plan``, ``as_given``)."""
    again = ", as given to `plan`" if as_given else ""
    parser.add_argument("--drones", type=int, default=None, metavar="K",
                        help="number of identical default drones"
                        + (again or " (or check the count of --drone-config)"))
    parser.add_argument("--drone-config", metavar="FILE.toml",
                        help=f"[[drone]] tables (see rocsafe_dbn.survey.drones){again}")
    parser.add_argument("--depot", metavar="LAT,LON",
                        help=f"shared depot{again} (drones without their own depot in --drone-config; "
                        "default waypoint 0): LAT,LON for WGS84 points, X,Y metres for planar "
                        "points; negative values need no quoting (--depot -33.86,151.21)")
    parser.add_argument("--altitude", type=float, default=None, metavar="M",
                        help=f"every drone's flight altitude above home{again}, for the sorties' "
                        "take-off and landing times and the missions (default: each drone's "
                        "altitude_m, 30 m)")


def add_solver_options(parser: argparse.ArgumentParser, backends: tuple[str, ...],
                       backend_help: str) -> None:
    """The solver's options: --method, --backend (of ``backends``), --time-limit, --seed."""
    parser.add_argument("--method", choices=["nearest", "solver"], default="solver",
                        help="nearest-neighbour round robin, or a solver started from it (default)")
    parser.add_argument("--backend", choices=list(backends), default="auto", help=backend_help)
    parser.add_argument("--time-limit", type=float, default=30.0, metavar="S", help="solver time limit, seconds (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="solver random seed")


def check_solver_options(args: argparse.Namespace) -> None:
    """Refuse a --time-limit that is not a positive, finite number of seconds (the solver and
    its progress bar need an end)."""
    if not 0 < args.time_limit < float("inf"):
        raise ValueError(f"--time-limit must be a positive, finite number of seconds, got "
                         f"{args.time_limit}")


def add_mission_options(parser: argparse.ArgumentParser) -> None:
    """The missions' exports: --qgc, --wpl and --home-altitude."""
    parser.add_argument("--qgc", metavar="DIR", help="write QGroundControl .plan missions (one per drone sortie)")
    parser.add_argument("--wpl", metavar="DIR",
                        help="write MAVLink waypoint files (QGC WPL 110, one per drone sortie)")
    parser.add_argument("--home-altitude", type=float, default=0.0, metavar="M",
                        help="home (depot) altitude above mean sea level in the missions (default 0 m)")


def drones_from_args(args: argparse.Namespace, again: str = "") -> tuple[Any, tuple]:
    """The drones of --drones or --drone-config, at --altitude when given, and the drone file's
    own depots (``(lat, lon)`` or None per drone; none without a file). ``again`` ends the
    refusal of neither option."""
    from rocsafe_dbn.spec import DroneFile
    from rocsafe_dbn.survey.drones import at_altitude, identical_drones

    if args.drones is not None and args.drones < 1:
        raise ValueError(f"--drones must be a positive integer, got {args.drones}")
    own_depots: tuple = ()
    if args.drone_config:
        config = DroneFile.load(args.drone_config)
        drones, own_depots = config.drones, config.depots
        if args.drones is not None and args.drones != len(drones):
            raise ValueError(
                f"--drones {args.drones} disagrees with {args.drone_config}, which has {len(drones)} drones"
            )
    elif args.drones is not None:
        drones = identical_drones(args.drones)
    else:
        raise ValueError(f"give --drones K or --drone-config FILE.toml{again}")
    if args.altitude is not None:
        if not 0 < args.altitude < float("inf"):
            raise ValueError(f"--altitude must be positive and finite (metres above home), got {args.altitude}")
        drones = at_altitude(drones, args.altitude)
    return drones, own_depots


def local_depots(own_depots: tuple, grid, drone_config: str | None) -> list | None:
    """The drone file's own depots in the grid's local metres (None where a drone has none),
    or None when no drone has its own."""
    if not any(d is not None for d in own_depots):
        return None
    return [None if d is None else _to_local(d[0], d[1], grid, f"{drone_config}: drone {k}: depot")
            for k, d in enumerate(own_depots)]


def _depot(text: str | None, grid) -> tuple[float, float]:
    """The --depot in the grid's local metres."""
    if text is None:
        return float(grid.xy[0, 0]), float(grid.xy[0, 1])
    parts = text.split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--depot must be two numbers separated by a comma, got {text!r}") from None
    return _to_local(a, b, grid, f"--depot {text}")


def _to_local(a: float, b: float, grid, what: str) -> tuple[float, float]:
    """``(a, b)`` = LAT, LON (WGS84 grid) or X, Y metres (planar grid) in local metres."""
    import math

    import numpy as np  # here, not at the top: --help loads no numpy

    from rocsafe_dbn.survey.grid import DEPOT_MAX_M

    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{what} must be two finite numbers, got {a}, {b}")
    if grid.projection is None:
        x, y = a, b
        hint = "give X,Y in the points file's metres"
    else:
        if not (-90 <= a <= 90 and -180 <= b <= 180):
            raise ValueError(f"{what} must be LAT,LON in degrees (latitude first), got {a}, {b}")
        x, y = grid.projection.to_local(b, a)
        hint = "give LAT,LON, latitude first"
    # The same sanity check for planar points: a depot this far off is a typing mistake.
    far = float(np.hypot(grid.xy[:, 0] - x, grid.xy[:, 1] - y).min())
    if far > DEPOT_MAX_M:
        raise ValueError(
            f"{what} is {far / 1000:.0f} km from the nearest waypoint "
            f"(more than {DEPOT_MAX_M / 1000:.0f} km): {hint}"
        )
    return float(x), float(y)


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse unusable output paths before planning, so that a bad one found late never leaves
    the earlier outputs half of a result (:func:`check_output_paths`)."""
    check_output_paths((("-o", args.output, "file"), ("--csv", args.csv, "file"),
                        ("--map", args.map, "file"), ("--png", args.png, "file"),
                        ("--qgc", args.qgc, "folder"), ("--wpl", args.wpl, "folder")))


def check_output_paths(outputs) -> None:
    """Refuse unusable output paths: ``outputs`` is ``(option, path or None, "file" or
    "folder")`` triples; files must not be folders, folders not files, and every parent folder
    must exist."""
    from pathlib import Path

    for option, value, kind in outputs:
        if value is None:
            continue
        path = Path(value)
        if kind == "file" and path.is_dir():
            raise ValueError(f"{option} {value}: is a folder; give a file name")
        if kind == "folder" and path.exists() and not path.is_dir():
            raise ValueError(f"{option} {value}: is a file; give a folder")
        parent = path.parent
        if not parent.is_dir():
            raise ValueError(f"{option} {value}: the folder {str(parent)!r} does not exist")


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.survey.points_io import read_points_geojson
    from rocsafe_dbn.survey.routing import Backend, Method, SurveyProblem, plan_routes

    check_solver_options(args)
    check_outputs(args)
    drones, own_depots = drones_from_args(args)
    grid = read_points_geojson(args.points)
    if grid.n_points == 0:
        raise ValueError(f"{args.points} holds no waypoints")
    if (args.qgc or args.wpl or args.map) and grid.lonlat is None:
        raise ValueError("--qgc, --wpl and --map need WGS84 (lat/lon) points, got planar ones")
    polygon = None
    if args.polygon:
        from rocsafe_dbn.survey.polygon import CRS, read_polygon_geojson

        polygon = read_polygon_geojson(args.polygon, CRS.WGS84 if grid.lonlat is not None else CRS.PLANAR)
    depots = local_depots(own_depots, grid, args.drone_config)
    problem = SurveyProblem(grid.xy, _depot(args.depot, grid), drones, depots=depots)  # type: ignore[arg-type]
    plan = plan_routes(
        problem,
        Method(args.method),
        time_limit_s=args.time_limit,
        backend=Backend(args.backend),
        progress=not args.no_progress and not args.json,
        seed=args.seed,
    )

    from rocsafe_dbn.survey import route_export

    written: list[str] = []  # every file, named once it is whole
    if args.output:
        route_export.write_routes_geojson(args.output, plan, problem, grid)
        written.append(f"{args.output} (routes, GeoJSON)")
    if args.csv:
        route_export.write_routes_csv(args.csv, plan, problem, grid)
        written.append(f"{args.csv} (routes, CSV)")
    if args.qgc:
        written += [f"{path} (QGroundControl mission)" for path in route_export.write_qgc_plans(
            args.qgc, plan, problem, grid, home_altitude_m=args.home_altitude
        )]
    if args.wpl:
        written += [f"{path} (MAVLink waypoints)" for path in route_export.write_wpl_files(
            args.wpl, plan, problem, grid, home_altitude_m=args.home_altitude
        )]
    if args.map or args.png:
        from rocsafe_dbn.survey import maps

        if args.map:
            maps.write_plan_html(args.map, plan, problem, grid, polygon)
            written.append(f"{args.map} (map, HTML)")
        if args.png:
            maps.write_plan_png(args.png, plan, problem, grid, polygon)
            written.append(f"{args.png} (map, PNG)")

    if args.json:
        sys.stdout.write(strict_json.dumps(plan.to_dict()))
        sys.stdout.write("\n")
        for line in written:  # stdout holds the JSON alone
            print(f"wrote {line}", file=sys.stderr)
        return 0
    print(f"{problem.n} waypoints, {problem.k} drone(s), method {plan.method.value} ({plan.backend})")
    print(f"{'drone':>5} {'waypoints':>9} {'sorties':>7} {'length m':>10} {'time s':>9}")
    for r in plan.routes:
        print(f"{r.drone:>5} {len(r.waypoints):>9} {len(r.sorties):>7} {r.length_m:>10.1f} {r.time_s:>9.1f}")
    print(f"longest route {plan.longest_time_s:.1f} s; lower bound {plan.lower_bound_time_s:.1f} s "
          f"({plan.ratio_to_bound:.3f}x); even split of one drone's route {plan.even_split_time_s:.1f} s")
    for line in written:
        print(f"wrote {line}")
    return 0
