"""Peak memory of reading a large logged search and fitting a sensor to it.

    python benchmarks/bench_fit_memory.py [--readings 1000000 3000000] [--steps 50]
        [--stage read fit] [--interleaved] [--code PATH]

Writes a synthetic logged search (``run,step,cell,reading,agent``; runs of ``--steps``
readings on a 5 x 5 grid, random cells, readings of a sensor with fpr 0.2, fnr 0.15 and a
target uniformly in a cell) of each size to a temporary folder, then measures, each in a fresh
interpreter, the peak resident memory (``resource.getrusage``, ``ru_maxrss``) of

* ``read``: ``read_search_log`` alone, the parsed trajectories kept;
* ``fit``: reading, then one E step and one M step of ``fit_em`` (``max_iterations=1``).

Printed per stage: the file's size, peak RSS, the peak above the interpreter with the package
imported (its baseline, measured the same way), that excess per million readings, and the growth
per million readings from the previous size (what the log itself costs, without the reader's
fixed buffers). ``--interleaved`` writes each block of runs step by step (the ``run`` column
falls, so the reader sorts). ``--code`` puts another checkout first on the path (e.g. the main
branch, for a before/after).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent("""
    import resource, sys, time
    from rocsafe_dbn.learning import fit_em, read_search_log
    from rocsafe_dbn.models import search_model
    stage, path = sys.argv[1], sys.argv[2]
    model = search_model(5, 5, fpr=0.3, fnr=0.3, p_present=0.8)
    clock = time.perf_counter()
    if stage != "baseline":
        logs = read_search_log(path, model)
        if stage == "fit":
            fit_em(model, logs, ["SensorReading"], max_iterations=1)
    seconds = time.perf_counter() - clock
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, seconds)
""")


def write_log(path: Path, readings: int, steps: int, seed: int = 0,
              interleaved: bool = False) -> None:
    """A logged search of ``readings`` rows, run by run (or a block's runs step by step),
    written in blocks (never whole)."""
    rng = np.random.default_rng(seed)
    runs = -(-readings // steps)
    block_runs = max(1, 200_000 // steps)
    with path.open("w") as handle:
        handle.write("run,step,cell,reading,agent\n")
        for first in range(0, runs, block_runs):
            r = np.arange(first, min(runs, first + block_runs))
            target = rng.integers(25, size=len(r))
            cells = rng.integers(25, size=(len(r), steps))
            hit = cells == target[:, None]
            reading = np.where(hit, rng.random(hit.shape) >= 0.15, rng.random(hit.shape) < 0.2)
            rows = np.column_stack([np.repeat(r, steps), np.tile(np.arange(1, steps + 1), len(r)),
                                    cells.ravel(), reading.ravel().astype(int),
                                    np.zeros(len(r) * steps, dtype=int)])
            rows = rows[: max(0, readings - first * steps)]
            if interleaved:
                rows = rows[np.lexsort((rows[:, 0], rows[:, 1]))]
            np.savetxt(handle, rows, fmt="%d", delimiter=",")


def measure(stage: str, path: Path, code: Path) -> tuple[float, float]:
    env = {"PYTHONPATH": str(code), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", CHILD, stage, str(path)], capture_output=True,
                         text=True, check=True, env=env, cwd=code).stdout.split()
    return float(out[0]), float(out[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readings", type=int, nargs="+", default=[1_000_000, 3_000_000])
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--stage", nargs="+", default=["read", "fit"], choices=["read", "fit"])
    parser.add_argument("--interleaved", action="store_true")
    parser.add_argument("--code", type=Path, default=ROOT, help="checkout to measure")
    args = parser.parse_args()
    code = args.code.resolve()
    with tempfile.TemporaryDirectory() as folder:
        base, _ = measure("baseline", Path(folder) / "none.csv", code)
        print(f"code {code}; baseline (package imported) {base:.0f} MB")
        print(f"{'readings':>10} {'file MB':>8} {'stage':>6} {'peak MB':>8} {'excess MB':>9} "
              f"{'MB/1e6':>7} {'growth MB/1e6':>13} {'s':>6}")
        previous: dict[str, tuple[int, float]] = {}
        for readings in args.readings:
            path = Path(folder) / f"log_{readings}.csv"
            write_log(path, readings, args.steps, interleaved=args.interleaved)
            size = path.stat().st_size / 2**20
            for stage in args.stage:
                peak, seconds = measure(stage, path, code)
                growth = ""
                if stage in previous:
                    n, p = previous[stage]
                    growth = f"{(peak - p) / (readings - n) * 1e6:.1f}"
                previous[stage] = (readings, peak)
                print(f"{readings:>10} {size:>8.1f} {stage:>6} {peak:>8.0f} {peak - base:>9.0f} "
                      f"{(peak - base) / readings * 1e6:>7.1f} {growth:>13} {seconds:>6.1f}",
                      flush=True)
            path.unlink()


if __name__ == "__main__":
    main()
