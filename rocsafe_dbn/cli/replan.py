"""``rocsafe-dbn replan``: the waypoints not yet visited, re-planned among the drones left."""

from __future__ import annotations

import argparse
import sys

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn.cli._help import HelpFormatter, examples
from rocsafe_dbn.cli.plan import (
    _NEGATIVE_NUMBERS,
    add_drone_options,
    add_mission_options,
    add_solver_options,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replan",
        formatter_class=HelpFormatter,
        epilog=examples(
            "rocsafe-dbn replan plan.json --points points.geojson --drones 3 --done done.csv --lost 1 -o new.json",
            "rocsafe-dbn replan plan.json --points points.geojson --drone-config drones.toml --lost 2 "
            "--at 53.2790,-9.0650 --at depot --charge 0.6,1 --qgc missions/ -o new.json",
        ),
        help="re-plan the waypoints not yet visited among the drones not lost",
        description=(
            "Read a plan (`rocsafe-dbn plan --json` output, the app's plan.json or an earlier "
            "re-plan) with the points file, drones and depot it was made with, leave out the done "
            "waypoints (--done) and the lost drones (--lost), and plan the rest with the same "
            "solver and bound. Each drone left is over its last done waypoint (on the ground at its "
            "depot if none is done) with the charge the plan leaves it there, unless --at and "
            "--charge say otherwise; a drone in the air flies home first, and route times count "
            "from now. Writes the new plan as JSON (-o, or stdout with --json), in the first "
            "plan's waypoint and drone numbers, and the same exports as `plan`."
        ),
    )
    parser._negative_number_matcher = _NEGATIVE_NUMBERS
    parser.add_argument("plan", metavar="PLAN.json", help="the plan being flown")
    parser.add_argument("--points", required=True, metavar="POINTS.geojson",
                        help="the waypoints file the plan was made for")
    add_drone_options(parser, as_given=True)
    parser.add_argument("--done", metavar="DONE.csv",
                        help="waypoints already visited: a CSV with a waypoint column (indices), or "
                        "lat and lon columns (x and y for planar points) matched to the nearest "
                        "waypoint within half the spacing")
    parser.add_argument("--lost", default="", metavar="DRONE[,DRONE]",
                        help="drones lost (numbers, comma separated)")
    parser.add_argument("--at", action="append", default=None, metavar="LAT,LON",
                        help="where a drone left is now, in the air (or `depot`: on the ground); "
                        "once per drone left, in drone order (default: over its last done waypoint)")
    parser.add_argument("--charge", default=None, metavar="F[,F]",
                        help="each drone left's charge now, fractions of full, in drone order "
                        "(default: from the air time its route flew since its last recharge)")
    add_solver_options(parser, ("auto", "sorties", "pyvrp"),
                       "solver backend, as for `plan` (OR-Tools does not model drones still "
                       "flying home)")
    parser.add_argument("-o", "--output", metavar="NEW.json", help="write the new plan as JSON")
    parser.add_argument("--routes", metavar="ROUTES.geojson", help="write waypoints, depot and new routes as GeoJSON")
    add_mission_options(parser)
    parser.add_argument("--json", action="store_true", help="print the new plan as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def _numbers(text: str, what: str, kind: type) -> list:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        return [kind(p) for p in parts]
    except ValueError:
        raise ValueError(f"{what} must be {'numbers' if kind is float else 'drone numbers'} separated "
                         f"by commas, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from rocsafe_dbn.cli.plan import (
        _depot,
        _to_local,
        check_output_paths,
        check_solver_options,
        drones_from_args,
        local_depots,
    )
    from rocsafe_dbn.survey import route_export
    from rocsafe_dbn.survey.points_io import read_points_geojson
    from rocsafe_dbn.survey.replan import read_done_csv, read_plan_document, replan
    from rocsafe_dbn.survey.routing import Backend, Method, SurveyProblem

    check_solver_options(args)
    check_output_paths((("-o", args.output, "file"), ("--routes", args.routes, "file"),
                        ("--qgc", args.qgc, "folder"), ("--wpl", args.wpl, "folder")))
    drones, own_depots = drones_from_args(args, ", as given to `plan`")
    grid = read_points_geojson(args.points)
    if grid.n_points == 0:
        raise ValueError(f"{args.points} holds no waypoints")
    if (args.qgc or args.wpl) and grid.lonlat is None:
        raise ValueError("--qgc and --wpl need WGS84 (lat/lon) points, got planar ones")
    depots = local_depots(own_depots, grid, args.drone_config)
    problem = SurveyProblem(grid.xy, _depot(args.depot, grid), drones, depots=depots)  # type: ignore[arg-type]
    try:
        document = json.loads(Path(args.plan).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise ValueError(f"{args.plan}: not JSON ({error})") from None
    flown = read_plan_document(document, problem, args.plan)
    # A re-plan read again: its drones fly on from the charge they landed with.
    problem = flown.problem_for(problem)
    routes, done, lost = flown.routes, flown.done, flown.lost
    if args.done:
        if not Path(args.done).is_file():
            raise ValueError(f"--done {args.done}: not a file (give the CSV of the waypoints done)")
        done |= set(read_done_csv(args.done, grid))
    lost |= set(_numbers(args.lost, "--lost", int))
    at: list[tuple[float, float] | None] | None = None
    if args.at is not None:
        at = []
        for text in args.at:
            if text.strip().lower() == "depot":
                at.append(None)
                continue
            try:
                values = _numbers(text, "--at", float)
            except ValueError:
                values = []
            if len(values) != 2:
                raise ValueError(f"--at must be LAT,LON (X,Y for planar points) or depot, got {text!r}")
            a, b = values
            at.append(_to_local(a, b, grid, f"--at {text}"))
    charge = None if args.charge is None else _numbers(args.charge, "--charge", float)
    result = replan(
        problem, routes, sorted(done), sorted(lost), at, charge, Method(args.method),
        time_limit_s=args.time_limit, backend=Backend(args.backend),
        progress=not args.no_progress and not args.json, seed=args.seed,
    )
    plan = result.plan
    document = result.to_dict(grid)
    written: list[str] = []
    if args.output:
        Path(args.output).write_text(strict_json.dumps(document) + "\n", encoding="utf-8")
        written.append(f"{args.output} (new plan, JSON)")
    if args.routes:
        route_export.write_routes_geojson(args.routes, plan, result.problem, grid)
        written.append(f"{args.routes} (routes, GeoJSON)")
    if args.qgc:
        written += [f"{p} (QGroundControl mission)" for p in route_export.write_qgc_plans(
            args.qgc, plan, result.problem, grid, home_altitude_m=args.home_altitude)]
    if args.wpl:
        written += [f"{p} (MAVLink waypoints)" for p in route_export.write_wpl_files(
            args.wpl, plan, result.problem, grid, home_altitude_m=args.home_altitude)]
    if args.json:
        sys.stdout.write(strict_json.dumps(document) + "\n")
        for line in written:
            print(f"wrote {line}", file=sys.stderr)
        return 0
    todo = sum(len(r.waypoints) for r in plan.routes)
    print(f"{todo} waypoints left ({len(result.done)} done), {len(result.states)} drone(s) left "
          f"(lost: {', '.join(map(str, result.lost)) or 'none'}), method {plan.method.value} ({plan.backend})")
    print(f"{'drone':>5} {'charge':>7} {'from':>5} {'home s':>7} {'waypoints':>9} {'sorties':>7} {'time s':>9}")
    routes_by_drone = {r.drone: r for r in plan.routes}
    for state in result.states:
        r = routes_by_drone[state.drone]
        print(f"{state.drone:>5} {state.charge:>7.1%} {state.charge_from:>5} {state.home_s:>7.1f} "
              f"{len(r.waypoints):>9} {len(r.sorties):>7} {r.time_s:>9.1f}")
    print(f"longest route {plan.longest_time_s:.1f} s from now; lower bound {plan.lower_bound_time_s:.1f} s "
          f"({plan.ratio_to_bound:.3f}x)")
    for line in written:
        print(f"wrote {line}")
    return 0
