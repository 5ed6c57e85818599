"""``rocsafe-dbn grid``: the waypoint grid of a polygon, as a summary or written to files."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from rocsafe_dbn.cli._help import HelpFormatter, examples

if TYPE_CHECKING:
    from rocsafe_dbn.survey.grid import WaypointGrid


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "grid",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn grid experiments/survey/regions/rectangle.geojson --spacing 23 25 -o points.geojson',
        ),
        help="uniform waypoint grid over a GeoJSON polygon",
        description=(
            "Lay waypoints DY metres apart north-south and DX metres apart east-west over "
            "the polygon, from its bounding box's minimum corner (the source's method), or "
            "centred in the bounding box with --anchor centre; points on the boundary are "
            "included. GeoJSON is read as WGS84 lon/lat (spacing measured on the ellipsoid) "
            "unless --planar is given. Without -o/--csv a summary is printed and nothing is "
            "written."
        ),
    )
    parser.add_argument(
        "polygon",
        metavar="POLYGON.geojson",
        help="Polygon, one-part MultiPolygon, Feature or FeatureCollection holding one polygon",
    )
    parser.add_argument(
        "--spacing",
        nargs=2,
        type=float,
        required=True,
        metavar=("DY", "DX"),
        help="north-south and east-west spacing in metres",
    )
    parser.add_argument(
        "-o",
        "--output",
        metavar="POINTS.geojson",
        help="write the points as a GeoJSON FeatureCollection",
    )
    parser.add_argument("--csv", metavar="POINTS.csv", help="write the points as CSV")
    parser.add_argument(
        "--planar",
        action="store_true",
        help="the file's coordinates are planar x/y metres, not lon/lat",
    )
    parser.add_argument(
        "--max-points",
        type=int,
        default=None,
        metavar="N",
        help="refuse grids with more points than this (default 20000000)",
    )
    parser.add_argument(
        "--max-memory",
        type=float,
        default=8.0,
        metavar="GIB",
        help="refuse grids estimated to need more memory, in GiB (default 8)",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=None,
        metavar="M",
        help="points this close outside the polygon (metres) count as on its boundary "
        "(default 0.5%% of the smaller spacing)",
    )
    parser.add_argument(
        "--anchor",
        choices=["corner", "centre"],
        default="corner",
        help="where the lattice sits in the polygon's bounding box: at its minimum corner "
        "(default, the source's method) or centred, the leftover strip split between both "
        "edges (less of the boundary left uncovered)",
    )
    parser.set_defaults(func=run)


def _summary(grid: WaypointGrid) -> list[str]:
    dy, dx = grid.spacing
    n_rows, n_cols = grid.shape
    lines = [
        (
            f"{grid.n_points} points on a {n_rows} x {n_cols} lattice "
            f"(rows x cols; spacing {dy:g} m north-south, {dx:g} m east-west; {grid.crs.value})"
        )
    ]
    x_min, y_min = grid.xy.min(axis=0)
    x_max, y_max = grid.xy.max(axis=0)
    size = f"{x_max - x_min:.1f} m east-west x {y_max - y_min:.1f} m north-south"
    if grid.lonlat is not None:
        lon_min, lat_min = grid.lonlat.min(axis=0)
        lon_max, lat_max = grid.lonlat.max(axis=0)
        lines.append(
            f"bbox of the points: lat {lat_min:.7f}..{lat_max:.7f}, "
            f"lon {lon_min:.7f}..{lon_max:.7f} ({size})"
        )
    else:
        lines.append(f"bbox of the points: x {x_min:g}..{x_max:g}, y {y_min:g}..{y_max:g} ({size})")
    return lines


def run(args: argparse.Namespace) -> int:
    from rocsafe_dbn.survey.grid import DEFAULT_MAX_POINTS, waypoint_grid
    from rocsafe_dbn.survey.points_io import write_points_csv, write_points_geojson
    from rocsafe_dbn.survey.polygon import CRS, read_polygon_geojson

    dy, dx = args.spacing
    for name, value in (("DY", dy), ("DX", dx)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"--spacing {name} must be a positive number of metres, got {value!r}")
    polygon = read_polygon_geojson(args.polygon, crs=CRS.PLANAR if args.planar else None)
    max_points = DEFAULT_MAX_POINTS if args.max_points is None else args.max_points
    if args.tolerance is not None and not (math.isfinite(args.tolerance) and args.tolerance > 0):
        raise ValueError(f"--tolerance must be a positive number of metres, got {args.tolerance!r}")
    if not 0 < args.max_memory < float("inf"):
        raise ValueError(f"--max-memory must be a positive number of GiB, got {args.max_memory}")
    grid = waypoint_grid(polygon, dy, dx, max_points=max_points, max_memory_gib=args.max_memory,
                         tolerance_m=args.tolerance, anchor=args.anchor)
    for line in _summary(grid):
        print(line)
    if args.output:
        write_points_geojson(grid, args.output)
        print(f"wrote {args.output}")
    if args.csv:
        write_points_csv(grid, args.csv)
        print(f"wrote {args.csv}")
    return 0
