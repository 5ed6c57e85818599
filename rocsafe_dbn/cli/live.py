"""``rocsafe-dbn live``: the agent beside a real flight, one reading per line on standard input,
one JSON line of the state per reading on standard output (docs/how-to/live-search.md)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rocsafe_dbn.cli._help import HelpFormatter, examples

if TYPE_CHECKING:
    from rocsafe_dbn.live import CellPlaces, LiveSearch


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "live",
        formatter_class=HelpFormatter,
        epilog=examples(
            "rocsafe-dbn live experiments/search/multi_agent/agents_2.toml --strategy saccadic  # lines on stdin",
            "rocsafe-dbn live search.toml --points points.geojson --session flight.json --missions next/",
        ),
        help="follow a real search: read readings on stdin, print the belief, decision and next cells",
        description=(
            "Build the search CONFIG describes (its first team, or --strategy) and read one reading "
            "per line on standard input: 'DRONE CELL READING [TIME_S]' (whitespace-separated), or a "
            'JSON object {"drone": 0, "cell": 12, "reading": 1, "time_s": 30.5} ("lat" and "lon" '
            "instead of \"cell\" with --points; \"evidence\": {variable: state} for a model's other "
            "evidence, a GPS reading say). After each, print one JSON line: p_present, "
            "most_probable_cell, decision (continue, present, absent), next (drone -> its next "
            "cell, for the drone that read and every drone whose next cell changed), and more. A "
            "bad line gets one error line on standard error and the session goes on."
        ),
    )
    parser.add_argument("config", metavar="CONFIG.toml", help="search configuration (simulate's file)")
    parser.add_argument("--points", metavar="POINTS.geojson",
                        help="the surveyed waypoints (rocsafe-dbn grid -o): search their cells, "
                             "read lat/lon, write missions")
    parser.add_argument("--session", metavar="FILE.json",
                        help="save the session after every reading; resume from it if it exists "
                             "(the file holds the model, strategies and log: CONFIG is then not read)")
    parser.add_argument("--strategy", metavar="NAME", help="the team to follow (default: the first)")
    parser.add_argument("--start", metavar="CELL[,CELL...]",
                        help="each drone's start cell (default: [[agent]] start, else cell 0)")
    parser.add_argument("--seed", type=int, help="tie-break seed (default: [run] seed)")
    parser.add_argument("--missions", metavar="DIR",
                        help="write each drone's next cell as a one-item mission DIR/droneK.waypoints "
                             "(or .plan) whenever it changes (needs --points)")
    parser.add_argument("--mission-format", choices=["wpl", "qgc"], default="wpl",
                        help="mission files: QGC WPL 110 text or QGroundControl .plan (default wpl)")
    parser.add_argument("--altitude", type=float, default=30.0, metavar="M",
                        help="mission altitude above home, metres (default 30)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn import _json as strict_json
    from rocsafe_dbn.live import LiveSearch

    if args.missions is not None and args.points is None:
        raise ValueError("--missions needs --points (the waypoints' latitudes and longitudes)")
    if not args.altitude > 0:
        raise ValueError(f"--altitude must be a positive number of metres, got {args.altitude}")
    places = None
    session_path = Path(args.session) if args.session else None
    if session_path is not None:  # refused now, not at the first reading's save
        from rocsafe_dbn.cli.plan import check_output_paths

        check_output_paths((("--session", args.session, "file"),))
    if session_path is not None and session_path.exists():
        live = LiveSearch.load(session_path)
        if args.points is not None:
            places = _places(args.points, live)
        print(f"rocsafe-dbn live: resumed {session_path} ({len(live.log)} readings)", file=sys.stderr)
    else:
        live, places = _build(args)
    if args.missions is not None:
        Path(args.missions).mkdir(parents=True, exist_ok=True)
    out = sys.stdout
    for number, line in enumerate(iter(sys.stdin.readline, ""), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        try:
            drone, cell, reading, time_s, evidence = parse_line(text, places)
            update = live.observe(drone, cell, reading, time_s, evidence)
        except ValueError as error:
            print(f"rocsafe-dbn live: line {number}: {error}", file=sys.stderr, flush=True)
            continue
        if session_path is not None and not update.duplicate:
            live.save(session_path)
        if args.missions is not None and places is not None:
            for d in update.next:
                live.next_mission(d, Path(args.missions) / f"drone{d}{_suffix(args.mission_format)}",
                                  places, args.mission_format, altitude_m=args.altitude)
        out.write(strict_json.dumps(update.to_json()) + "\n")
        out.flush()
    return 0


def _suffix(format: str) -> str:
    from rocsafe_dbn.live import MissionFormat

    return MissionFormat(format).suffix


def _build(args: argparse.Namespace) -> tuple[LiveSearch, CellPlaces | None]:
    import tomllib

    from rocsafe_dbn.live import LiveSearch
    from rocsafe_dbn.simulation import build_scenario
    from rocsafe_dbn.spec import ExperimentSpec

    config = ExperimentSpec.load(args.config)
    points = None
    if args.points is not None:
        from rocsafe_dbn.survey.points_io import read_points_geojson

        points = read_points_geojson(args.points)
        with open(args.config, "rb") as handle:
            declared = tomllib.load(handle)
        cells = points.cells.tolist()
        if "grid" in declared and config.to_dict()["grid"].get("cells") != cells:
            raise ValueError(f"{args.config} declares a [grid] other than the points of {args.points}; "
                             "remove its [grid] table to search the surveyed cells")
        data = config.to_dict()
        data["grid"] = {"cells": cells}
        config = ExperimentSpec.from_dict(data, base=Path(args.config).parent)
    if args.strategy:
        config = config.with_strategies([args.strategy])
    scenario = build_scenario(config)
    starts = None
    if args.start is not None:
        try:
            starts = [int(c) for c in args.start.split(",")]
        except ValueError:
            raise ValueError(f"--start must be cell indices separated by commas, got {args.start!r}") from None
        size, n_cells = scenario.teams[0].size, scenario.grid.n_cells
        if len(starts) != size:
            raise ValueError(f"--start {args.start}: {len(starts)} cell(s) for a team of {size} "
                             "drones; give one cell a drone")
        for cell in starts:
            if not 0 <= cell < n_cells:
                raise ValueError(f"--start {args.start}: cell {cell} is outside the grid's "
                                 f"{n_cells} cells (0..{n_cells - 1})")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
    live = LiveSearch.from_scenario(scenario, starts=starts, seed=args.seed)
    return live, (None if points is None else _places_of(points, live))


def _places(path: str, live: LiveSearch) -> CellPlaces:
    from rocsafe_dbn.survey.points_io import read_points_geojson

    return _places_of(read_points_geojson(path), live)


def _places_of(points: Any, live: LiveSearch) -> CellPlaces:
    from rocsafe_dbn.live import CellPlaces

    return CellPlaces(points, live.grid)


def parse_line(text: str, places: CellPlaces | None) -> tuple[Any, Any, Any, Any, Any]:
    """``(drone, cell, reading, time_s, evidence)`` of one input line (see ``rocsafe-dbn live
    --help``); the session checks the values."""
    if text.startswith("{"):
        try:
            item = json.loads(text)
        except ValueError as error:
            raise ValueError(f"not a JSON object ({error})") from None
        if not isinstance(item, dict):
            raise ValueError("not a JSON object")
        unknown = sorted(set(item) - {"drone", "cell", "lat", "lon", "reading", "time_s", "evidence"})
        if unknown:
            raise ValueError(f"unknown key {unknown[0]!r}; allowed: drone, cell (or lat and lon), "
                             "reading, time_s, evidence")
        if not isinstance(item.get("evidence", {}), dict):
            raise ValueError("evidence must be an object {variable: state}")
        for key in ("drone", "reading"):
            if key not in item:
                raise ValueError(f"{key} is missing")
        if "cell" in item:
            if "lat" in item or "lon" in item:
                raise ValueError("give cell or lat and lon, not both")
            cell = item["cell"]
            if isinstance(cell, list):
                cell = tuple(cell)
        elif "lat" in item and "lon" in item:
            if places is None:
                raise ValueError("lat and lon need --points (the waypoints' positions)")
            cell = places.cell(item["lat"], item["lon"])
        else:
            raise ValueError("cell is missing (or lat and lon)")
        return item["drone"], cell, item["reading"], item.get("time_s"), item.get("evidence")
    fields = text.split()
    if len(fields) not in (3, 4):
        raise ValueError(f"expected 'DRONE CELL READING [TIME_S]' or a JSON object, got {text!r}")
    try:
        drone, cell, reading = (int(f) for f in fields[:3])
    except ValueError:
        raise ValueError(f"DRONE, CELL and READING must be integers, got {' '.join(fields[:3])!r}") from None
    try:
        time_s = float(fields[3]) if len(fields) == 4 else None
    except ValueError:
        raise ValueError(f"TIME_S must be a number of seconds, got {fields[3]!r}") from None
    return drone, cell, reading, time_s, None
