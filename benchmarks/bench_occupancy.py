"""The occupancy method (``[search] method = "occupancy"``) on the compiled kernel against the
vectorised occupancy loop, its reference, on the same blocks.

    python benchmarks/bench_occupancy.py [--rows 10 --cols 10] [--runs 2000] [--block-size 1000] [--targets 2]

Both sides simulate the same blocks (same seeds, so the same runs record for record) and
report readings per second (CPU time of this process) and the ratio; the kernel is compiled
(or loaded from numba's on-disk cache) once before timing, and that one-off cost is printed
first. Rows: one agent per strategy, then three saccadic agents and a mixed team (saccadic,
random, epsilon-greedy) sharing the map. In-process only; ``bench_first_run.py`` times whole
processes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, teams
from rocsafe_dbn.simulation.engine import block_sizes

TEAMS = {
    "random": {"search": {"strategy": "random"}},
    "sweep": {"search": {"strategy": "sweep"}},
    "epsilon_greedy": {"search": {"strategy": "epsilon_greedy"}},
    "saccadic": {"search": {"strategy": "saccadic"}},
    "3 saccadic": {"search": {"strategy": "saccadic", "agents": 3}},
    "mixed (saccadic, random, epsilon_greedy)": {"agent": [
        {"strategy": "saccadic"}, {"strategy": "random"}, {"strategy": "epsilon_greedy"}]},
}


def timed(scenario, runs: int, block_size: int, compiled: bool) -> tuple[float, int, float]:
    """CPU seconds, readings and mean TTD of ``runs`` runs of the scenario's one team."""
    team = scenario.teams[0]
    start = time.process_time()
    results = [run_block(scenario, team, b, size, compiled=compiled)
               for b, size in enumerate(block_sizes(runs, block_size))]
    seconds = time.process_time() - start
    readings = int(sum(r.readings.sum() for r in results))
    ttd = float(np.mean(np.concatenate([r.ttd for r in results])))
    return seconds, readings, ttd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=10)
    parser.add_argument("--cols", type=int, default=10)
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--block-size", type=int, default=1000)
    parser.add_argument("--targets", type=int, default=2)
    args = parser.parse_args()

    def scenario(extra: dict):
        raw = {"grid": {"rows": args.rows, "cols": args.cols},
               "search": {"method": "occupancy", "targets": args.targets},
               "run": {"runs": args.runs, "block_size": args.block_size, "seed": 1}}
        for section, values in extra.items():
            if isinstance(values, dict):
                raw.setdefault(section, {}).update(values)
            else:
                raw[section] = values
        return build_scenario(config_from_dict(raw))

    start = time.perf_counter()
    warm = scenario(TEAMS["mixed (saccadic, random, epsilon_greedy)"])
    run_block(warm, warm.teams[0], 0, 4)
    first = scenario(TEAMS["sweep"])
    run_block(first, first.teams[0], 0, 4)
    print(f"kernel compile or cache load: {time.perf_counter() - start:.1f} s (once per process)")
    print(f"{args.rows} x {args.cols} grid, {args.targets} targets, {args.runs} runs, "
          f"blocks of {args.block_size}; readings per CPU second")
    print(f"{'team':<42} {'kernel':>12} {'vectorised':>12} {'ratio':>7} {'mean TTD':>9}")
    for label, extra in TEAMS.items():
        built = scenario(extra)
        assert len(teams(config_from_dict(built.settings))) == 1
        k_s, k_n, k_ttd = timed(built, args.runs, args.block_size, compiled=True)
        v_s, v_n, v_ttd = timed(built, args.runs, args.block_size, compiled=False)
        assert k_n == v_n and k_ttd == v_ttd, "the two loops must simulate the same runs"
        k_rate, v_rate = k_n / max(k_s, 1e-9), v_n / max(v_s, 1e-9)
        print(f"{label:<42} {k_rate:>12,.0f} {v_rate:>12,.0f} {k_rate / v_rate:>6.1f}x "
              f"{k_ttd:>9.1f}")


if __name__ == "__main__":
    main()
