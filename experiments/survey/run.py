"""Reproduce the source's survey experiments into a table, a CSV and PNG maps.

    python experiments/survey/run.py --out results/survey [--time-limit 20]

Cases: the rectangle with 1-4 drones, the triangle with 1-3, the hexagon with 1, 2 and
4 (default drones: 5 m/s, 2 s sampling, no battery limit), each planned by the
nearest-neighbour round robin and by the solver; and the three-drone battery case
(flight times 1200 s, 1200 s, 2400 s; initial charge 17.5 %, 33.3 %, 100 %; 600 s to
recharge) on the rectangle. As in the source, the rectangle's drones sit at distinct
corners: drone ``k`` starts and ends at the polygon's corner ``k`` (in the source's
order). The triangle, the hexagon and the battery case (described as "start and finish
at one depot") use one depot, the region's first polygon corner.

The source timed horizontal flight and sampling only, so by default the drones here take off
and land in no time (``altitude_m = 0``); ``--altitude 30`` adds the climb and descent of each
sortie as the toolkit's own plans count them.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

REGIONS = Path(__file__).resolve().parent / "regions"
SPACING = {"rectangle": (23.0, 25.0), "triangle": (23.0, 25.0), "hexagon": (32.0, 38.0)}
DRONE_COUNTS = {"rectangle": (1, 2, 3, 4), "triangle": (1, 2, 3), "hexagon": (1, 2, 4)}


def _battery_drones():
    from rocsafe_dbn.survey.drones import DroneSpec

    return (
        DroneSpec(flight_time_s=1200.0, initial_charge=0.175, recharge_time_s=600.0),
        DroneSpec(flight_time_s=1200.0, initial_charge=0.333, recharge_time_s=600.0),
        DroneSpec(flight_time_s=2400.0, initial_charge=1.0, recharge_time_s=600.0),
    )


def run(out: Path, time_limit_s: float, altitude_m: float = 0.0) -> list[dict]:
    from rocsafe_dbn.survey.drones import at_altitude, identical_drones
    from rocsafe_dbn.survey.grid import waypoint_grid
    from rocsafe_dbn.survey.maps import write_plan_png
    from rocsafe_dbn.survey.polygon import read_polygon_geojson
    from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

    out.mkdir(parents=True, exist_ok=True)
    rows = []
    cases = [(name, k, None) for name in SPACING for k in DRONE_COUNTS[name]]
    cases.append(("rectangle", 3, "battery"))
    for name, k, variant in cases:
        polygon = read_polygon_geojson(REGIONS / f"{name}.geojson")
        grid = waypoint_grid(polygon, *SPACING[name])
        corners = [polygon.projection.to_local(*c) for c in polygon.exterior]
        drones = at_altitude(_battery_drones() if variant else identical_drones(k), altitude_m)
        at_corners = name == "rectangle" and not variant
        depots = [corners[j] for j in range(k)] if at_corners else None
        problem = SurveyProblem(grid.xy, np.array(corners[0], dtype=float), drones, depots=depots)
        for method in (Method.NEAREST, Method.SOLVER):
            clock = time.perf_counter()
            plan = plan_routes(problem, method, time_limit_s=time_limit_s)
            seconds = time.perf_counter() - clock
            label = f"{name}{'-battery' if variant else ''}-{k}-{method.value}"
            write_plan_png(out / f"{label}.png", plan, problem, grid, polygon, title=label)
            rows.append(
                {
                    "region": name + (" (battery)" if variant else " (corners)" if at_corners else ""),
                    "waypoints": problem.n,
                    "drones": k,
                    "method": f"{method.value} ({plan.backend})",
                    "lengths_m": " / ".join(f"{r.length_m:.0f}" for r in plan.routes),
                    "times_s": " / ".join(f"{r.time_s:.0f}" for r in plan.routes),
                    "recharges": " / ".join(str(r.recharges) for r in plan.routes),
                    "longest_s": round(plan.longest_time_s, 1),
                    "even_split_s": round(plan.even_split_time_s, 1),
                    "lower_bound_s": round(plan.lower_bound_time_s, 1),
                    "ratio": round(plan.ratio_to_bound, 3),
                    "plan_s": round(seconds, 1),
                }
            )
            print(label, rows[-1]["longest_s"], rows[-1]["ratio"], file=sys.stderr)
    with open(out / "survey_routes.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    header = list(rows[0])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(r[h]) for h in header) + " |" for r in rows]
    (out / "survey_routes.md").write_text("\n".join(lines) + "\n")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/survey"))
    parser.add_argument("--time-limit", type=float, default=20.0, help="solver seconds per case")
    parser.add_argument("--altitude", type=float, default=0.0, metavar="M",
                        help="survey altitude, metres (default 0: the source's model, take-off "
                             "and landing not timed)")
    args = parser.parse_args(argv)
    run(args.out, args.time_limit, args.altitude)
    print((args.out / "survey_routes.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
