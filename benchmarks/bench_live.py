"""Cost of a live session's reading: in-order, late (re-filtered from a checkpoint), and with
the session saved after each reading (what ``rocsafe-dbn live --session`` and the app do).

    python benchmarks/bench_live.py [--readings 1000] [--agents 2] [--filter auto]

Prints milliseconds per reading (median of the batch) on a 10 x 10 grid with saccadic drones.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from rocsafe_dbn.live import LiveSearch
from rocsafe_dbn.simulation import build_scenario
from rocsafe_dbn.spec import ExperimentSpec


def session(agents: int, filter_choice: str) -> LiveSearch:
    config = {"search": {"strategy": ["saccadic"], "agents": agents},
              "model": {"filter": filter_choice, "particles": 1000}}
    return LiveSearch.from_scenario(build_scenario(ExperimentSpec.from_dict(config)))


def per_reading(live: LiveSearch, readings, save: Path | None = None) -> list[float]:
    times = []
    for drone, cell, value, time_s in readings:
        start = time.perf_counter()
        live.observe(drone, cell, value, time_s)
        if save is not None:
            live.save(save)
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readings", type=int, default=1000)
    parser.add_argument("--agents", type=int, default=2)
    parser.add_argument("--filter", default="auto", choices=["auto", "exact", "particle"])
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    n = args.readings
    readings = [(int(rng.integers(args.agents)), int(rng.integers(100)), int(rng.random() < 0.2), float(t))
                for t in range(n)]
    in_order = per_reading(session(args.agents, args.filter), readings)
    # Every tenth reading arrives 20 readings late.
    late_order = sorted(range(n), key=lambda i: i + (20 if i % 10 == 0 else 0))
    live = session(args.agents, args.filter)
    late = per_reading(live, [readings[i] for i in late_order])
    with tempfile.TemporaryDirectory() as folder:
        saved = per_reading(session(args.agents, args.filter), readings, Path(folder) / "s.json")
    ms = lambda xs: f"{1000 * statistics.median(xs):.3f}"  # noqa: E731
    print(f"{n} readings, {args.agents} drones, filter {args.filter}, 10 x 10 grid (median ms per reading)")
    print(f"  in order           {ms(in_order)}")
    print(f"  10 % late by 20    {ms(late)}   (late ones alone: {ms([late[k] for k, i in enumerate(late_order) if i % 10 == 0])})")
    print(f"  saved each reading {ms(saved)}   (last: {1000 * saved[-1]:.3f})")


if __name__ == "__main__":
    main()
