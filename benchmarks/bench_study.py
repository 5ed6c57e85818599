"""Speed-up of a study on 2 local worker processes over 1.

    .venv/bin/python benchmarks/bench_study.py [--runs 2000] [--points 3] [--block-size 250] [--agents 2]

The study: the default 10 x 10 experiment (docs/concepts/simulation.md) with a team of ``--agents``
epsilon-greedy agents, ``model.p_present`` swept over ``--points`` values, ``--runs`` runs per
point. (Two agents by default: one-agent blocks run on the compiled kernel and are so quick
that a study of this size would measure process start-up, not parallel work.) It is run

* serially in this process (``workers=1``, the default of ``rocsafe-dbn study``);
* on ``workers=2``: 2 local worker processes started and stopped by ``run_study`` (what
  ``rocsafe-dbn study --workers 2`` does, start-up included);
* on an already running LocalCluster of 1 and of 2 workers (``--scheduler``; no start-up),

and the table gives each wall time and its ratio to the serial run. All four results are checked
to be identical. The load average is printed too: on a shared machine the numbers are noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from distributed import LocalCluster

from rocsafe_dbn.study import run_study, study_from_dict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--points", type=int, default=3)
    parser.add_argument("--block-size", type=int, default=250)
    parser.add_argument("--agents", type=int, default=2)
    args = parser.parse_args()
    values = [round(0.2 + 0.6 * i / max(args.points - 1, 1), 4) for i in range(args.points)]
    study = study_from_dict({
        "search": {"strategy": ["epsilon_greedy"], "agents": args.agents},
        "run": {"runs": args.runs, "block_size": args.block_size, "seed": 1},
        "sweep": {"model.p_present": values},
    })
    blocks = args.points * -(-args.runs // args.block_size)
    print(f"study: 10 x 10 grid, {args.agents} epsilon_greedy agents, model.p_present = {values}, {args.runs} runs "
          f"per point, blocks of {args.block_size}: {blocks} tasks; {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}")

    timings: list[tuple[str, float]] = []
    reference = None

    def measure(name: str, **kwargs: object) -> None:
        nonlocal reference
        start = time.perf_counter()
        result = run_study(study, progress=False, **kwargs)  # type: ignore[arg-type]
        timings.append((name, time.perf_counter() - start))
        text = json.dumps(result.to_json())
        if reference is None:
            reference = text
        elif text != reference:
            raise SystemExit(f"{name}: results differ from the serial run")

    measure("serial (workers=1)")
    measure("workers=2 (local processes, start-up included)", workers=2)
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            run_study(study_from_dict({**study.to_dict(), "run": {"runs": 1, "block_size": 1}}),
                      scheduler=cluster.scheduler_address, progress=False)  # warm the workers
            measure(f"running LocalCluster, {n} worker{'s' if n > 1 else ''}",
                    scheduler=cluster.scheduler_address)

    serial = timings[0][1]
    width = max(len(name) for name, _ in timings)
    print(f"\n{'execution':<{width}}  {'wall (s)':>9}  {'speed-up':>8}")
    print("-" * (width + 21))
    for name, seconds in timings:
        print(f"{name:<{width}}  {seconds:>9.2f}  {serial / seconds:>7.2f}x")
    one, two = timings[2][1], timings[3][1]
    print(f"\n2 workers over 1 worker (same running cluster): {one / two:.2f}x; "
          f"load average now {os.getloadavg()[0]:.2f}; all results identical")


if __name__ == "__main__":
    main()
