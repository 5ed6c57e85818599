"""Battery-limited survey routes: the sortie search against the exact optimum and baselines.

    python benchmarks/bench_survey_battery.py [--small 40] [--small-limit 10] [--time-limit 60]
        [--cases small large source]

* ``small``: seeded instances of 8-10 waypoints and 2-3 mixed drones that cannot be flown
  without a recharge (the generator of ``tests/survey/reference_routes.py``), solver
  (``--small-limit`` s, it stops earlier when it stalls) against the exact optimum
  (Held-Karp per sortie and every partition among sorties and drones).
* ``large``: a 985 m x 560 m lon/lat rectangle near Galway at 23 m x 25 m (1000 waypoints;
  976 with a 1 micrometre boundary tolerance, the grid before the boundary fix), 3 drones
  with ``flight_time_s = 600``, ``recharge_time_s = 300``, depot on waypoint 0: longest
  route against the nearest-neighbour plan's and against the lower bound, ``--time-limit`` s.
* ``source``: the source's three-drone battery case on its rectangle (flight 1200 / 1200 /
  2400 s, charge 17.5 / 33.3 / 100 %, 600 s recharge, one depot), ``--time-limit`` s.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def small(count: int, limit: float, seed: int) -> None:
    sys.path.insert(0, str(ROOT / "tests" / "survey"))
    from reference_routes import drone_tuples, optimum, recharge_instance

    from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

    print(f"{'inst':>4} {'n':>3} {'K':>2} {'optimum s':>10} {'solver s':>9} {'ratio':>7} "
          f"{'NN ratio':>8} {'bound/opt':>9} {'t s':>5} backend")
    ratios, times = [], []
    for i in range(count):
        xy, depot, specs = recharge_instance(i)
        best = optimum(xy, [depot] * len(specs), drone_tuples(specs))
        problem = SurveyProblem(xy, depot, specs)
        clock = time.perf_counter()
        plan = plan_routes(problem, Method.SOLVER, time_limit_s=limit, seed=seed)
        seconds = time.perf_counter() - clock
        nn = plan_routes(problem, Method.NEAREST)
        ratios.append(plan.longest_time_s / best)
        times.append(seconds)
        print(f"{i:>4} {problem.n:>3} {problem.k:>2} {best:>10.2f} {plan.longest_time_s:>9.2f} "
              f"{ratios[-1]:>7.4f} {nn.longest_time_s / best:>8.3f} "
              f"{plan.lower_bound_time_s / best:>9.3f} {seconds:>5.1f} {plan.backend}", flush=True)
    r = np.array(ratios)
    print(f"within 1 %: {(r <= 1.01).sum()} of {len(r)}; exact (1e-6): {(r <= 1 + 1e-6).sum()}; "
          f"worst {r.max():.4f}; mean time {np.mean(times):.1f} s, max {np.max(times):.1f} s")


def _galway_rectangle():
    import pyproj

    from rocsafe_dbn.survey.polygon import SurveyPolygon

    geod = pyproj.Geod(ellps="WGS84")
    lat0, lon0 = 53.2781933786, -9.0671226391
    _, lat1, _ = geod.fwd(lon0, lat0, 0.0, 560.0)
    radius = geod.a / np.sqrt(1 - geod.es * np.sin(np.radians(lat0)) ** 2)
    lon1 = lon0 + np.degrees(985.0 / (radius * np.cos(np.radians(lat0))))
    return SurveyPolygon.from_latlon([(lat0, lon0), (lat1, lon0), (lat1, lon1), (lat0, lon1)])


def large(limit: float, seed: int) -> None:
    from rocsafe_dbn.survey.drones import DroneSpec
    from rocsafe_dbn.survey.grid import waypoint_grid
    from rocsafe_dbn.survey.routing import Method, SurveyProblem, lower_bound, plan_routes

    polygon = _galway_rectangle()
    spec = DroneSpec(flight_time_s=600.0, recharge_time_s=300.0)
    print(f"{'n':>5} {'NN s':>7} {'solver s':>9} {'/NN':>6} {'bound s':>8} {'/bound':>7} "
          f"{'sorties':>9} {'Q*':>3} {'t s':>5} backend")
    for tolerance in (None, 1e-6):
        grid = waypoint_grid(polygon, 23, 25, tolerance_m=tolerance)
        problem = SurveyProblem(grid.xy, grid.xy[0], (spec,) * 3)
        nn = plan_routes(problem, Method.NEAREST)
        clock = time.perf_counter()
        plan = plan_routes(problem, Method.SOLVER, time_limit_s=limit, seed=seed)
        seconds = time.perf_counter() - clock
        bound = lower_bound(problem)
        sorties = "/".join(str(len(r.sorties)) for r in plan.routes)
        print(f"{problem.n:>5} {nn.longest_time_s:>7.0f} {plan.longest_time_s:>9.0f} "
              f"{plan.longest_time_s / nn.longest_time_s:>6.3f} {plan.lower_bound_time_s:>8.0f} "
              f"{plan.ratio_to_bound:>7.3f} {sorties:>9} {bound.min_sorties:>3} {seconds:>5.1f} "
              f"{plan.backend}", flush=True)


def source(limit: float, seed: int) -> None:
    sys.path.insert(0, str(ROOT / "experiments" / "survey"))
    from run import REGIONS, _battery_drones

    from rocsafe_dbn.survey.grid import waypoint_grid
    from rocsafe_dbn.survey.polygon import read_polygon_geojson
    from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

    polygon = read_polygon_geojson(REGIONS / "rectangle.geojson")
    grid = waypoint_grid(polygon, 23, 25)
    depot = np.array(polygon.projection.to_local(*polygon.exterior[0]), dtype=float)
    problem = SurveyProblem(grid.xy, depot, _battery_drones())
    clock = time.perf_counter()
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=limit, seed=seed)
    seconds = time.perf_counter() - clock
    times = " / ".join(f"{r.time_s:.0f}" for r in plan.routes)
    print(f"source battery case: {problem.n} waypoints, longest {plan.longest_time_s:.1f} s "
          f"(routes {times} s, recharges {[r.recharges for r in plan.routes]}), bound "
          f"{plan.lower_bound_time_s:.1f} s ({plan.ratio_to_bound:.3f}x), {seconds:.1f} s, {plan.backend}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", type=int, default=40, help="number of small instances")
    parser.add_argument("--small-limit", type=float, default=10.0, help="solver seconds per small instance")
    parser.add_argument("--time-limit", type=float, default=60.0, help="solver seconds, large and source")
    parser.add_argument("--cases", nargs="+", default=["small", "large", "source"],
                        choices=["small", "large", "source"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if "small" in args.cases:
        small(args.small, args.small_limit, args.seed)
    if "large" in args.cases:
        large(args.time_limit, args.seed)
    if "source" in args.cases:
        source(args.time_limit, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
