"""Cost per reading of the particle filter, against the exact filter and pgmpy, in one run.

    python benchmarks/bench_inference.py            # 10 x 10 moving target, 50 readings
    python benchmarks/bench_inference.py --quick    # a smoke run

Rows, all on the moving-target search model (a lazy random walk, stay 0.8) with the same
readings (the model's own truth at uniformly random cells):

- ``ParticleFilter`` with N particles: time per reading, and the total variation of its
  ``TargetLoc`` marginal and ``|p_present|`` error against the exact filter after the last reading;
- ``BatchParticleFilter`` with R runs of N particles: time per reading per run;
- ``ExactFilter``: time per reading (exact: the reference of the errors);
- ``pgmpy``: the nearest equivalent of a particle filter in pgmpy, likelihood-weighted sampling
  (``BayesianModelSampling.likelihood_weighted_sample``) of the model unrolled over the readings,
  N samples (not sequential: its cost per reading grows with the sequence), and its errors.

Each time is the best of ``k`` repeats (``time.perf_counter``). Not a test: nothing here asserts.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from rocsafe_dbn.inference import BatchParticleFilter, ExactFilter, ForwardSampler, ParticleFilter
from rocsafe_dbn.models import RandomWalk, search_model


def best_of(k: int, function) -> float:
    times = []
    for _ in range(k):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def readings_of(model, steps: int, rng: np.random.Generator) -> tuple[list[int], list[int]]:
    sampler = ForwardSampler(model)
    n = model.layout.grid.n_cells
    state = sampler.initial(1, rng, fixed={"TargetLoc": int(rng.integers(n))})
    cells, readings = [], []
    for _ in range(steps):
        cell = int(rng.integers(n))
        state = sampler.step(state, {"Action": [cell]}, rng)
        cells.append(cell)
        readings.append(int(state["SensorReading"][0]))
    return cells, readings


def pgmpy_likelihood_weighting(model, cells, readings, n: int, seed: int) -> np.ndarray:
    """``P(TargetLoc_T | e)`` by pgmpy's likelihood weighting on the unrolled network."""
    from pgmpy.factors.discrete import State
    from pgmpy.sampling import BayesianModelSampling

    from rocsafe_dbn.models.pgmpy_export import unroll_to_bayesian_network, unrolled_name

    steps = len(cells)
    network = unroll_to_bayesian_network(model, steps)
    action, reading = model.variable("Action"), model.variable("SensorReading")
    evidence = []
    for t, (cell, value) in enumerate(zip(cells, readings, strict=True), start=1):
        evidence.append(State(unrolled_name("Action", t), action.states[cell]))
        evidence.append(State(unrolled_name("SensorReading", t), reading.states[value]))
    samples = BayesianModelSampling(network).likelihood_weighted_sample(
        evidence=evidence, size=n, seed=seed, show_progress=False, n_jobs=1)
    target = model.variable("TargetLoc")
    column = samples[unrolled_name("TargetLoc", steps)]
    index = np.array([target.states.index(s) if isinstance(s, str) else int(s) for s in column])
    weights = samples["_weight"].to_numpy(dtype=float)
    belief = np.bincount(index, weights=weights, minlength=target.cardinality)
    return belief / belief.sum()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--side", type=int, default=10)
    parser.add_argument("--readings", type=int, default=50)
    args = parser.parse_args()
    side, steps = (5, 10) if args.quick else (args.side, args.readings)
    particles = (100, 1000) if args.quick else (1000, 10000)
    repeats = 1 if args.quick else 3
    runs = 20 if args.quick else 100
    model = search_model(side, side, fpr=0.2, fnr=0.15, motion=RandomWalk(0.8))
    cells, readings = readings_of(model, steps, np.random.default_rng(0))

    def exact_run() -> ExactFilter:
        filt = ExactFilter(model)
        for cell, reading in zip(cells, readings, strict=True):
            filt.update(cell, reading)
        return filt

    exact = exact_run()
    rows = [("ExactFilter", "-", best_of(repeats, exact_run) / steps, 0.0, 0.0)]
    for n in particles:
        holder = {}

        def particle_run(n=n, holder=holder) -> None:
            filt = ParticleFilter(model, n, np.random.default_rng(1))
            for cell, reading in zip(cells, readings, strict=True):
                filt.update(cell, reading)
            holder["filt"] = filt

        seconds = best_of(repeats, particle_run)
        filt = holder["filt"]
        rows.append(("ParticleFilter", str(n), seconds / steps,
                     0.5 * np.abs(filt.belief - exact.belief).sum(), abs(filt.p_present - exact.p_present)))

    def batch_run(n=particles[0]) -> None:
        filt = BatchParticleFilter(model, runs, n, np.random.default_rng(2))
        every = np.arange(runs)
        for cell, reading in zip(cells, readings, strict=True):
            filt.step(every, {"Action": cell}, {"SensorReading": reading})

    rows.append((f"BatchParticleFilter ({runs} runs)", str(particles[0]),
                 best_of(repeats, batch_run) / steps / runs, float("nan"), float("nan")))
    for n in particles[:1]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            start = time.perf_counter()
            belief = pgmpy_likelihood_weighting(model, cells, readings, n, seed=3)
            seconds = time.perf_counter() - start
        absent = model.hypothesis.absent
        rows.append(("pgmpy likelihood weighting", str(n), seconds / steps,
                     0.5 * np.abs(belief - exact.belief).sum(), abs((1 - belief[absent]) - exact.p_present)))
    print(f"moving target on {side} x {side}, {steps} readings (errors after the last one)")
    print(f"{'filter':34} {'N':>6} {'ms / reading':>13} {'x exact':>9} {'TV':>7} {'|dp|':>7}")
    base = rows[0][2]
    for name, n, seconds, tv, dp in rows:
        print(f"{name:34} {n:>6} {1e3 * seconds:13.4f} {seconds / base:9.1f} {tv:7.4f} {dp:7.4f}")


if __name__ == "__main__":
    main()
