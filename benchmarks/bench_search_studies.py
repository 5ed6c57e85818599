"""The source's search studies end to end: `rocsafe-dbn experiments experiments/search`.

    python benchmarks/bench_search_studies.py [--runs 5000]

Runs ``rocsafe-dbn experiments experiments/search --runs N --out TMP`` as a process of its
own (a fresh result store, numba's cache warm: one untimed tiny `simulate` first), between two
timings of a fixed yardstick (``reference_search.py vectorised``, 2000 saccadic runs, nothing
of the toolkit imported), and prints the wall and CPU seconds of each, the load average
around them, and the studies' time over the yardstick's (a ratio that carries across loads
better than seconds do on a shared machine). The CPU seconds of the studies include the
worker process that draws their figures (the command waits for it, so the kernel counts it).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def timed(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, env=env, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5000)
    parser.add_argument("--folder", default="experiments/search")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    python = sys.executable
    yardstick = [python, str(HERE / "reference_search.py"), "vectorised", "--runs", "2000"]
    cli = [python, "-m", "rocsafe_dbn.cli.main"]
    subprocess.run(cli + ["simulate", "--runs", "20", "--no-store", "--json"], env=env,
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL)  # the kernel cached
    with tempfile.TemporaryDirectory() as out:
        print(f"load average at the start: {load()}", flush=True)
        before = timed(yardstick, env)
        studies = timed(cli + ["experiments", args.folder, "--runs", str(args.runs), "--out", out],
                        env)
        print(f"load average after the studies: {load()}", flush=True)
        after = timed(yardstick, env)
    for label, (wall, cpu) in (("yardstick before", before), (f"{args.folder} --runs {args.runs}", studies),
                               ("yardstick after", after)):
        print(f"{label:<44} wall {wall:8.1f} s   CPU {cpu:8.1f} s")
    mean = (before[0] + after[0]) / 2
    print(f"studies / yardstick (wall, mean of the two yardsticks): {studies[0] / mean:.1f}")
    print(f"load average at the end: {load()}")


if __name__ == "__main__":
    main()
