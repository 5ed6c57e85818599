"""Route quality and planning time: nearest neighbour vs solver on lattices.

    python benchmarks/bench_survey_routes.py [--time-limit 20] [--sizes 100 400 1000] [--drones 1 2 3 4]

Lattices of 10 x 10, 20 x 20 and 40 x 25 waypoints (23 m north-south, 25 m east-west),
depot on the south-west corner, default drones (5 m/s, 2 s sampling, no battery limit).
Quality is the longest route over the proven lower bound. With the defaults (12 cases,
20 s each) a full run takes about 5 minutes; ``--time-limit 60`` is the issue's target.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

SHAPES = {100: (10, 10), 400: (20, 20), 1000: (25, 40)}


def main(argv: list[str] | None = None) -> int:
    from rocsafe_dbn.survey.drones import identical_drones
    from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-limit", type=float, default=20.0, help="solver seconds per case")
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 400, 1000], choices=sorted(SHAPES))
    parser.add_argument("--drones", type=int, nargs="+", default=[1, 2, 3, 4])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(f"{'n':>5} {'K':>2} {'bound s':>9} {'NN s':>9} {'NN x':>6} {'NN t':>6} "
          f"{'solver s':>9} {'solver x':>8} {'t':>6} backend")
    for n in args.sizes:
        rows, cols = SHAPES[n]
        r, c = np.divmod(np.arange(rows * cols), cols)
        xy = np.column_stack([c * 25.0, r * 23.0])
        for k in args.drones:
            problem = SurveyProblem(xy, (0.0, 0.0), identical_drones(k))
            t0 = time.perf_counter()
            nn = plan_routes(problem, Method.NEAREST)
            t1 = time.perf_counter()
            solved = plan_routes(problem, Method.SOLVER, time_limit_s=args.time_limit, seed=args.seed)
            t2 = time.perf_counter()
            print(f"{n:>5} {k:>2} {nn.lower_bound_time_s:>9.1f} {nn.longest_time_s:>9.1f} "
                  f"{nn.ratio_to_bound:>6.3f} {t1 - t0:>6.2f} {solved.longest_time_s:>9.1f} "
                  f"{solved.ratio_to_bound:>8.3f} {t2 - t1:>6.1f} {solved.backend}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
