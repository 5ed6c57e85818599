"""Time per reading of the DBN core's filters, against a plain numpy baseline measured in the same run.

    python benchmarks/bench_core.py            # the full table (about 3-5 minutes; 10^6 cells included)
    python benchmarks/bench_core.py --quick    # a smoke run (small sizes, few repeats)

Rows:

- ``StaticTargetFilter`` (the O(1) fast path) at 10^2, 10^4 and 10^6 cells, built from the declared
  ``search_model`` (the 10^6-cell declaration itself takes tens of seconds; its time is printed).
  The time is amortised over many random readings, so it includes the exact O(n) recomputations
  of the running total that the precision rule triggers (their number is shown).
- ``BatchStaticTargetFilter``: runs x cells, one reading per run per call; time per reading per run.
- ``ExactFilter`` (the generic filter) on the search model at 10 x 10 and 30 x 30.
- ``numpy``: the plain O(n) renormalising update of the source, ``b[a] *= hit; b[others] *= miss;
  b /= b.sum()`` (written as ``b *= miss; b[a] *= hit / miss; b /= b.sum()``, the same arithmetic
  without a mask), at every size above; the batched baseline does it on an ``(R, n+1)`` array.
- ``pgmpy``: the same search model unrolled to a ``DiscreteBayesianNetwork`` and filtered online
  with ``VariableElimination`` (one query of ``TargetLoc_t`` per reading), on small grids; a size
  whose query does not finish within the time limit is skipped with a note.

Each time is the best of ``k`` repeats (``time.perf_counter``); ratios are to the numpy baseline
of the same size measured in the same run. Not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rocsafe_dbn.inference import BatchStaticTargetFilter, ExactFilter, StaticTargetFilter
from rocsafe_dbn.models import search_model

FPR, FNR = 0.2, 0.15


@dataclass
class Row:
    path: str
    size: str
    cells: int
    seconds: float  # per reading (per run for the batched paths)
    note: str = ""
    baseline_key: tuple[str, int] | None = None


def best_of(k: int, run) -> float:
    """Smallest of ``k`` timings of ``run()``, which returns (seconds, readings)."""
    best = float("inf")
    for _ in range(k):
        seconds, readings = run()
        best = min(best, seconds / readings)
    return best


def random_readings(n: int, count: int, seed: int) -> tuple[list[int], list[int]]:
    rng = np.random.default_rng(seed)
    return rng.integers(0, n, count).tolist(), (rng.random(count) < 0.3).astype(int).tolist()


# ---- the paths ------------------------------------------------------------------------------


def time_grid_filter(side: int, readings: int, k: int) -> Row:
    start = time.perf_counter()
    model = search_model(side, side, FPR, FNR)
    built = time.perf_counter() - start
    filt = StaticTargetFilter(model)
    n = side * side
    cells, values = random_readings(n, readings, 1)
    recomputations = []

    def run():
        before = filt.recomputations
        t0 = time.perf_counter()
        for cell, value in zip(cells, values):
            filt.update(cell, value)
        elapsed = time.perf_counter() - t0
        recomputations.append(filt.recomputations - before)
        return elapsed, readings

    seconds = best_of(k, run)
    per_1000 = 1000.0 * min(recomputations) / readings
    note = f"{per_1000:.1f} O(n) recomputations per 1000 readings"
    if built > 1.0:
        note += f"; model declared in {built:.1f} s"
    return Row("StaticTargetFilter (fast path)", f"{side}x{side}", n, seconds, note, ("numpy", n))


def time_grid_between_recomputations(side: int, k: int) -> Row:
    """The fast path's O(1) step alone: readings taken right after a recomputation."""
    filt = StaticTargetFilter(search_model(side, side, FPR, FNR))
    n = side * side
    cells, values = random_readings(n, 200, 2)

    def run():
        filt._recompute(rebase=False)  # a fresh exact total, so that none falls inside the loop
        before = filt.recomputations
        t0 = time.perf_counter()
        for cell, value in zip(cells, values):
            filt.apply(cell, value, FPR, FNR)
        elapsed = time.perf_counter() - t0
        assert filt.recomputations == before
        return elapsed, len(cells)

    return Row("StaticTargetFilter.apply, no recomputation", f"{side}x{side}", n, best_of(k, run),
               "the O(1) step without the amortised recomputations", ("numpy", n))


def time_batch(runs: int, n: int, steps: int, k: int) -> Row:
    prior = np.full((runs, n + 1), 0.5 / n)
    prior[:, n] = 0.5
    rng = np.random.default_rng(3)
    cells = rng.integers(0, n, (steps, runs))
    values = (rng.random((steps, runs)) < 0.3).astype(np.int64)
    rows = np.arange(runs)

    def run():
        filt = BatchStaticTargetFilter(prior)
        t0 = time.perf_counter()
        for t in range(steps):
            filt.update(rows, cells[t], values[t], FPR, FNR)
        return time.perf_counter() - t0, steps * runs

    return Row("BatchStaticTargetFilter", f"{runs} runs x {n}", n, best_of(k, run), "per reading per run",
               ("numpy batch", runs * 100000 + n))


def time_exact(side: int, readings: int, k: int) -> Row:
    model = search_model(side, side, FPR, FNR)
    n = side * side
    cells, values = random_readings(n, readings, 4)

    def run():
        filt = ExactFilter(model)
        t0 = time.perf_counter()
        for cell, value in zip(cells, values):
            filt.update(cell, value)
        return time.perf_counter() - t0, readings

    return Row("ExactFilter (generic)", f"{side}x{side}", n, best_of(k, run), "", ("numpy", n))


def time_numpy(n: int, readings: int, k: int) -> Row:
    cells, values = random_readings(n, readings, 5)
    hits = [1.0 - FNR if v else FNR for v in values]
    misses = [FPR if v else 1.0 - FPR for v in values]

    def run():
        b = np.full(n + 1, 0.5 / n)
        b[n] = 0.5
        t0 = time.perf_counter()
        for a, hit, miss in zip(cells, hits, misses):
            b *= miss
            b[a] *= hit / miss
            b /= b.sum()
        return time.perf_counter() - t0, readings

    return Row("numpy O(n) baseline", f"{n} cells", n, best_of(k, run))


def time_numpy_batch(runs: int, n: int, steps: int, k: int) -> Row:
    rng = np.random.default_rng(6)
    cells = rng.integers(0, n, (steps, runs))
    values = rng.random((steps, runs)) < 0.3
    hit = np.where(values, 1.0 - FNR, FNR)
    miss = np.where(values, FPR, 1.0 - FPR)
    rows = np.arange(runs)

    def run():
        b = np.full((runs, n + 1), 0.5 / n)
        b[:, n] = 0.5
        t0 = time.perf_counter()
        for t in range(steps):
            b *= miss[t][:, None]
            b[rows, cells[t]] *= hit[t] / miss[t]
            b /= b.sum(axis=1, keepdims=True)
        return time.perf_counter() - t0, steps * runs

    return Row("numpy batch baseline", f"{runs} runs x {n}", n, best_of(k, run), "per reading per run")


def _pgmpy_worker(side: int, readings: int, queue) -> None:
    from pgmpy.inference import VariableElimination

    from rocsafe_dbn.models.pgmpy_export import unroll_to_bayesian_network, unrolled_name

    model = search_model(side, side, FPR, FNR)
    n = side * side
    cells, values = random_readings(n, readings, 7)
    actions, sensor = model.variable("Action"), model.variable("SensorReading")
    network = unroll_to_bayesian_network(model, readings)
    engine = VariableElimination(network)
    evidence: dict[str, str] = {}
    t0 = time.perf_counter()
    for t, (cell, value) in enumerate(zip(cells, values), start=1):
        evidence[unrolled_name("Action", t)] = actions.states[cell]
        evidence[unrolled_name("SensorReading", t)] = sensor.states[value]
        # Online filtering: the belief after reading t is one query given slices 1..t.
        engine.query([unrolled_name("TargetLoc", t)], evidence=dict(evidence), show_progress=False)
        queue.put(("step", (time.perf_counter() - t0) / t))
    queue.put(("done", (time.perf_counter() - t0) / readings))


def time_pgmpy(side: int, readings: int, limit: float) -> Row:
    n = side * side
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    worker = context.Process(target=_pgmpy_worker, args=(side, readings, queue), daemon=True)
    start = time.perf_counter()
    worker.start()
    result, steps, kind = None, 0, None
    while time.perf_counter() - start < limit:
        try:
            kind, value = queue.get(timeout=0.5)
        except Exception:
            if not worker.is_alive():
                break
            continue
        if kind == "done":
            result = value
            break
        steps += 1
        result = value
    finished = kind == "done"
    if worker.is_alive():
        worker.terminate()
        worker.join()
    if result is None:
        return Row("pgmpy VariableElimination", f"{side}x{side}", n, float("nan"),
                   f"skipped: no query finished within {limit:.0f} s", ("numpy", n))
    note = f"online, {readings} readings" if finished else \
        f"stopped after {steps} of {readings} readings ({limit:.0f} s limit); mean so far"
    return Row("pgmpy VariableElimination", f"{side}x{side}", n, result, note, ("numpy", n))


# ---- the table ------------------------------------------------------------------------------


def fmt_time(seconds: float) -> str:
    if not np.isfinite(seconds):
        return "-"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run: small sizes, few repeats")
    parser.add_argument("--repeat", type=int, default=None, help="best of this many repeats")
    parser.add_argument("--pgmpy-limit", type=float, default=60.0, help="seconds per pgmpy size")
    args = parser.parse_args(argv)
    k = args.repeat or (1 if args.quick else 5)
    sides = [10, 100] if args.quick else [10, 100, 1000]
    readings = 2_000 if args.quick else 20_000
    batches = [(100, 100)] if args.quick else [(1000, 100), (5000, 100)]
    batch_steps = 50 if args.quick else 500
    pgmpy_sides = [2] if args.quick else [2, 3, 10]
    pgmpy_readings = 3 if args.quick else 10

    rows: list[Row] = []
    baselines: dict[tuple[str, int], float] = {}

    def add(row: Row) -> None:
        rows.append(row)
        print(f"  {row.path:36s} {row.size:18s} {fmt_time(row.seconds):>10s}  {row.note}", flush=True)

    print(f"measuring (best of {k}) ...", flush=True)
    for n in sorted({s * s for s in sides} | {900}):
        row = time_numpy(n, readings if n <= 10**4 else readings // 10, k)
        baselines[("numpy", n)] = row.seconds
        add(row)
    for runs, n in batches:
        row = time_numpy_batch(runs, n, batch_steps, k)
        baselines[("numpy batch", runs * 100000 + n)] = row.seconds
        add(row)
    for side in sides:
        # At 10^6 cells a recomputation costs ~0.5 s: fewer readings, fewer repeats.
        big = side * side >= 10**6
        add(time_grid_filter(side, readings // 4 if big else readings, min(k, 2) if big else k))
    for side in sides:
        add(time_grid_between_recomputations(side, k))
    for runs, n in batches:
        add(time_batch(runs, n, batch_steps, k))
    for side in (10, 30):
        add(time_exact(side, readings // 10 if side == 30 else readings // 4, k))
    for side in pgmpy_sides:
        if ("numpy", side * side) not in baselines:
            row = time_numpy(side * side, readings, k)
            baselines[("numpy", side * side)] = row.seconds
            add(row)
        add(time_pgmpy(side, pgmpy_readings, args.pgmpy_limit))

    print()
    print("| path | size | time per reading | ratio to numpy baseline (same size, same run) | note |")
    print("| --- | --- | --- | --- | --- |")
    for row in rows:
        base = baselines.get(row.baseline_key) if row.baseline_key else None
        ratio = f"{row.seconds / base:.3g}x" if base and np.isfinite(row.seconds) else "1x (baseline)" \
            if row.baseline_key is None else "-"
        print(f"| {row.path} | {row.size} | {fmt_time(row.seconds)} | {ratio} | {row.note} |")

    print()
    fast = {r.cells: r.seconds for r in rows if r.path.startswith("StaticTargetFilter (fast")}
    step = {r.cells: r.seconds for r in rows if r.path.startswith("StaticTargetFilter.apply")}
    largest = max(fast)
    flat = fast[largest] / fast[100]
    print(f"fast path, amortised: {largest} cells / 100 cells = {flat:.2f}x "
          f"(target <= 3x: {'met' if flat <= 3 else 'NOT met'})")
    print(f"fast path, O(1) step alone: {largest} cells / 100 cells = {step[largest] / step[100]:.2f}x")
    for r in rows:
        if r.path.startswith("ExactFilter"):
            ratio = r.seconds / baselines[r.baseline_key]
            print(f"generic filter at {r.size}: {ratio:.1f}x the numpy baseline "
                  f"(target <= 50x: {'met' if ratio <= 50 else 'NOT met'})")
    exact = {r.cells: r.seconds for r in rows if r.path.startswith("ExactFilter")}
    for r in rows:
        if r.path.startswith("pgmpy") and np.isfinite(r.seconds):
            print(f"pgmpy at {r.size}: {r.seconds / fast[100]:.3g}x the fast path at 10x10, "
                  f"{r.seconds / exact[100]:.3g}x the generic filter at 10x10 "
                  f"(target >= 100x: {'met' if min(r.seconds / fast[100], r.seconds / exact[100]) >= 100 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
