"""Whole-process timings: `rocsafe-dbn simulate` against independent numpy references.

    python benchmarks/bench_whole_process.py [--runs 20000] [--engine-runs 1000] [--vectorised-runs 2000] [--loop-runs 100]

Each row is timed as separate processes, wall clock, start-up included, warm (numba's cache and
Python's bytecode are filled by one untimed `simulate` first; ``PYTHONDONTWRITEBYTECODE`` is
unset for the children, as on a machine that writes bytecode):

- ``simulate``: ``rocsafe-dbn simulate CONFIG --runs N --no-store --json`` (the compiled kernel);
- ``engine``: the project's own reference loop for the same search in a process of its own
  (``run_block(..., compiled=False)`` block by block: the vectorised loop for a static target,
  the batched exact filter for a moving one);
- ``vectorised`` and ``loop``: ``benchmarks/reference_search.py``, which imports nothing of the
  toolkit (one vectorised numpy loop over runs; one run at a time).

Every row is compared at the same number of runs (``--runs``), start-up included. The
references are slow, so by default they search fewer runs (``--engine-runs``, ``--loop-runs``,
``--vectorised-runs``) and their CPU seconds at ``--runs`` are extrapolated: each reference
process reports the CPU seconds of its searches, the rest of its CPU is its start-up, and the
searches scale with the runs (``start-up + searches x runs / runs timed``). Dividing a short
process's whole CPU by its few runs instead would charge it its start-up many times over and
flatter ``simulate``. ``--full`` runs every side at ``--runs``, to check the extrapolation. The
ratio column is of CPU seconds (user + system, start-up included), the steadier measure on a
shared machine. The start-up column is each process's CPU outside its searches: for
``simulate``, the CPU of the same command with one run. Mean times to decision are printed so
that one can see the sides searched alike. ``bench_engine.py`` gives the in-process ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CASES = {  # label: (TOML body, reference_search.py options)
    "1 random, static": ('[search]\nstrategy = "random"\n', ["--strategy", "random"]),
    "1 saccadic, static": ('[search]\nstrategy = "saccadic"\n', ["--strategy", "saccadic"]),
    "3 saccadic, static": ('[search]\nstrategy = "saccadic"\nagents = 3\n', ["--agents", "3"]),
    "1 saccadic, moving (stay 0.9)": (
        '[world]\nmotion = "random_walk"\nstay = 0.9\n[model]\nmotion = "random_walk"\n'
        'stay = 0.9\n[search]\nstrategy = "saccadic"\n', ["--stay", "0.9"]),
    "2 saccadic, moving, lossy links": (
        '[world]\nmotion = "random_walk"\nstay = 0.9\n[model]\nmotion = "random_walk"\n'
        'stay = 0.9\n[search]\nstrategy = "saccadic"\nagents = 2\n'
        '[comms]\nmodel = "inverse_distance"\nrange = 4.0\n', None),
}

ENGINE = """
import sys
from rocsafe_dbn.simulation import build_scenario, run_block
from rocsafe_dbn.simulation.engine import block_sizes
from rocsafe_dbn.spec import ExperimentSpec
config = ExperimentSpec.load(sys.argv[1]).replace_run(runs=int(sys.argv[2]))
scenario = build_scenario(config)
team = scenario.teams[0]
import json, time
start = time.process_time()
blocks = [run_block(scenario, team, b, size, compiled=False)
          for b, size in enumerate(block_sizes(config.run.runs, config.run.block_size))]
cpu_s = time.process_time() - start
import numpy as np
print(json.dumps({"mean_ttd": float(np.concatenate([b.ttd for b in blocks]).mean()),
                  "cpu_s": cpu_s}))
"""


def timed(command: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall seconds, CPU seconds (user + system) and standard output of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = subprocess.run(command, env=env, check=True, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return wall, cpu, out.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20000, help="runs of `simulate`")
    parser.add_argument("--engine-runs", type=int, default=1000,
                        help="runs of the project's reference loop")
    parser.add_argument("--vectorised-runs", type=int, default=2000,
                        help="runs of the independent vectorised reference")
    parser.add_argument("--loop-runs", type=int, default=100,
                        help="runs of the independent per-run loop")
    parser.add_argument("--cases", nargs="*", default=list(CASES), help="row labels to time")
    parser.add_argument("--full", action="store_true",
                        help="run every side at --runs (slow: the per-run loop takes minutes)")
    args = parser.parse_args()
    if args.full:
        args.engine_runs = args.vectorised_runs = args.loop_runs = args.runs
    # Warm means every cache filled, Python's bytecode too: a machine that sets
    # PYTHONDONTWRITEBYTECODE would otherwise compile the toolkit's modules in every process.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    python = sys.executable
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    header = (f"{'search':<34}{'side':<12}{'runs':>6}{'wall s':>8}{'CPU s':>8}{'start-up':>9}"
              f"{f'CPU s at {args.runs}':>16}{'mean TTD':>10}{'x simulate':>12}")
    with tempfile.TemporaryDirectory() as folder:
        print(header)
        print("-" * len(header))
        for label in args.cases:
            body, reference = CASES[label]
            config = Path(folder) / "search.toml"
            config.write_text(body + "[run]\nblock_size = 1000\n")
            simulate = [python, "-m", "rocsafe_dbn.cli.main", "simulate", str(config),
                        "--no-store", "--json"]
            timed(simulate + ["--runs", "20"], env)  # fills numba's cache if it is cold
            rows = []  # side, runs timed, wall s, CPU s, start-up CPU s, CPU s at args.runs, TTD
            refused = []
            start_up = timed(simulate + ["--runs", "1"], env)[1]  # one search: start-up
            wall, cpu, out = timed(simulate + ["--runs", str(args.runs)], env)
            rows.append(("simulate", args.runs, wall, cpu, start_up, cpu,
                         json.loads(out)["results"][0]["mean_ttd"]))
            sides = [("engine", args.engine_runs, [python, "-c", ENGINE, str(config)])]
            if reference is not None:
                sides += [(side, runs, [python, str(HERE / "reference_search.py"), side,
                                        *reference, "--runs"])
                          for side, runs in (("vectorised", args.vectorised_runs),
                                             ("loop", args.loop_runs))]
            for side, runs, command in sides:
                try:
                    wall, cpu, out = timed(command + [str(runs)], env)
                except subprocess.CalledProcessError:  # only the kernel runs it
                    refused.append(label)
                    continue
                report = json.loads(out.splitlines()[-1])
                start_up = cpu - report["cpu_s"]
                rows.append((side, runs, wall, cpu, start_up,
                             start_up + report["cpu_s"] * args.runs / runs, report["mean_ttd"]))
            for i, (side, runs, wall, cpu, start_up, at_runs, ttd) in enumerate(rows):
                print(f"{label if i == 0 else '':<34}{side:<12}{runs:>6}{wall:>8.2f}{cpu:>8.2f}"
                      f"{start_up:>9.2f}{at_runs:>16.2f}{ttd:>10.1f}{at_runs / rows[0][5]:>11.1f}x",
                      flush=True)
            if refused:
                print(f"{'':<34}engine      refused: only the kernel runs this search")
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
