"""First run after installing against a warm run: `rocsafe-dbn simulate` from a fresh clone.

    python benchmarks/bench_first_run.py [--source .] [--runs 5000] [--warm-repeats 2]

The working tree's committed files (``git archive HEAD``) are unpacked into a temporary
folder, so that no numba cache from earlier runs is there; ``rocsafe-dbn simulate`` of the
default experiment (one agent, random and saccadic) is then run there as a whole process,
first cold, then warm. Cold, the static searches run on the vectorised loop (the same
records) while a background process compiles the kernel into the clone's numba cache; the
benchmark waits for that compile to end (and reports how long the cache took to fill) before
the warm runs. Prints each wall time, the load average, and the first-run / warm-run ratio.
``NUMBA_CACHE_DIR`` is unset for the children, so the cache is the clone's own.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path


def simulate(clone: Path, runs: int, out: Path) -> float:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(clone)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rocsafe_dbn.cli.main", "simulate", "--runs", str(runs),
                    "--out", str(out), "--no-plots", "--json"], cwd=clone, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", default=".", help="a git checkout of the project")
    parser.add_argument("--runs", type=int, default=5000)
    parser.add_argument("--warm-repeats", type=int, default=2)
    args = parser.parse_args()
    archive = subprocess.run(["git", "-C", args.source, "archive", "HEAD"], check=True,
                             capture_output=True).stdout
    with tempfile.TemporaryDirectory() as folder:
        clone = Path(folder) / "clone"
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(clone, filter="data")
        print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        # Each run gets a fresh store, so every run simulates (nothing is resumed).
        start = time.perf_counter()
        first = simulate(clone, args.runs, Path(folder) / "store0")
        cache = clone / "rocsafe_dbn" / "simulation" / "kernels" / "__pycache__"
        key = hashlib.sha1(str(cache.parent.resolve()).encode()).hexdigest()[:16]
        lock = Path(tempfile.gettempdir()) / f"rocsafe-dbn-kernel-compile-{key}.lock"
        while lock.exists() or not list(cache.glob("loop.advance-*.nbi")):
            time.sleep(0.5)
        filled = time.perf_counter() - start
        warm = [simulate(clone, args.runs, Path(folder) / f"store{i + 1}")
                for i in range(args.warm_repeats)]
        print(f"first run (kernel compiling in the background): {first:.1f} s")
        print(f"cache filled {filled:.1f} s after the first run started")
        print(f"warm runs: {', '.join(f'{w:.1f}' for w in warm)} s")
        print(f"first / warm (median): {first / statistics.median(warm):.2f}")
        print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
