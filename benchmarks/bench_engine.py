"""The Monte Carlo engine against a straightforward per-run loop, on the same configuration.

    python benchmarks/bench_engine.py [--rows 10 --cols 10] [--engine-runs 5000] [--loop-runs 200] [--block-size 1000]
    python benchmarks/bench_engine.py --only teams   # only the team rows (--only one, --only moving)

The baseline is what the source did: one run at a time, the belief a numpy vector over the
``n`` cells and ``absent``, every reading an O(n) multiply-and-renormalise, the strategy and
the SPRT evaluated in plain Python per step. It is written here, not imported, so that it
stays the naive thing being measured. Both sides use the default experiment's settings (true and
modelled sensor fpr 0.2, fnr 0.15, uniform prior, p_present 0.5, posterior SPRT with
alpha 0.1, beta 0.15) and report readings per second (CPU time of this process), since the
strategies differ in readings per run. The mean TTD of both is printed as a sanity check.

The engine is timed twice: on its compiled one-agent kernel (the default, numba) and on the
vectorised numpy loop that is its reference (``compiled=False``). The kernel is compiled (or
loaded from numba's on-disk cache) once per process before timing; that one-off cost is
printed first. Each engine timing builds the scenario once and then runs its blocks, as
``run_experiment`` does. A further row times the package's own per-run reference loop,
:func:`rocsafe_dbn.simulation.agent.search_once` (validated strategy and SPRT calls, the O(1)
grid filter), for users choosing between it and the engine.

The team rows time two and three saccadic agents and a mixed team (saccadic, random,
epsilon-greedy), perfect communication: the engine on its compiled team kernel and on the
vectorised loop, against a per-run loop of the same kind as the baseline (one numpy belief per
agent, every reading applied O(n) by its reader at once and by the others after the step's
exchange). Readings count every agent's.

The last rows search a moving target (a lazy random walk, stay 0.9, 4-neighbours, known to
the agents): the engine on the compiled kernel (the transition lowered to a sparse stencil),
on the batched generic exact filter (``compiled=False``), and two agents with lossy
(inverse-distance) links, against the same per-run loop with a sparse transition product
before every reading. All ratios are in-process (CPU time of this process);
``bench_whole_process.py`` and ``bench_first_run.py`` time whole processes. Each row is timed
``--repeat`` times and the best rate kept (the machines are shared: the best of a few is the
steadiest estimate of what the code costs).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rocsafe_dbn.models import Grid, RandomWalk
from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, teams
from rocsafe_dbn.simulation.agent import Agent, World, search_once
from rocsafe_dbn.simulation.engine import block_sizes
from rocsafe_dbn.sprt import SPRT

REPEAT = [3]


def timed(run, readings):
    """The best of ``REPEAT`` timings of ``run()``: (CPU seconds, its result), the repeat with
    the most ``readings(result)`` per CPU second."""
    best = None
    for _ in range(REPEAT[0]):
        start = time.process_time()
        result = run()
        seconds = max(time.process_time() - start, 1e-9)
        if best is None or readings(result) / seconds > readings(best[1]) / best[0]:
            best = (seconds, result)
    return best


def engine_blocks(config, team, runs: int, block_size: int, compiled: bool) -> list:
    """The engine's blocks of one search as ``run_experiment`` runs them: the scenario built
    once, then block after block."""
    scenario = build_scenario(config)
    return [run_block(scenario, team, b, size, compiled=compiled)
            for b, size in enumerate(block_sizes(runs, block_size))]


def baseline_run(grid: Grid, strategy: str, fpr: float, fnr: float, upper: float, lower: float,
                 rng: np.random.Generator, max_steps: int = 20000, motion=None, stay: float = 1.0) -> int:
    """One search, the source's way; returns its number of readings.

    With ``motion`` (a sparse transition matrix) the target takes a lazy random-walk step
    (stays with probability ``stay``) and the belief is pushed through ``motion`` before every
    reading.
    """
    n = grid.n_cells
    target = int(rng.integers(n))
    position = int(rng.integers(n))
    belief = np.append(np.full(n, 0.5 / n), 0.5)
    for step in range(1, max_steps + 1):
        if motion is not None:
            if rng.random() >= stay:  # the target steps to a uniform neighbour
                neighbours = grid.neighbours(target, 4)
                target = int(neighbours[rng.integers(len(neighbours))])
            belief = motion @ belief  # predict
        if strategy == "random":
            cell = int(rng.integers(n))
        else:  # saccadic: most probable cell; ties to the nearest, then uniformly at random
            cells = belief[:n]
            tied = np.flatnonzero(cells >= cells.max() * (1 - 1e-12))
            d = grid.distance(np.full(len(tied), position), tied)
            nearest = tied[d <= d.min() + 1e-12]
            cell = int(nearest[rng.integers(len(nearest))])
        position = cell
        reading = rng.random() < (1 - fnr if cell == target else fpr)
        likelihood = np.full(n + 1, fpr if reading else 1 - fpr)
        likelihood[cell] = 1 - fnr if reading else fnr
        belief = belief * likelihood
        belief /= belief.sum()
        present = 1.0 - belief[n]
        if present >= upper or present <= lower:
            return step
    return max_steps


def baseline_team_run(grid: Grid, strategies: list[str], fpr: float, fnr: float, upper: float,
                      lower: float, rng: np.random.Generator, epsilon: float = 0.2,
                      radius: float = 4.0, max_steps: int = 20000) -> tuple[int, int]:
    """One search by a team, the source's way; returns the readings of all its agents and
    the steps until the last one stopped (its TTD).

    Every agent keeps its own numpy belief; each step every agent still searching chooses,
    reads and tests on its own reading, then applies the others' readings of the step
    (perfect communication). A run ends when every agent has stopped.
    """
    n, A = grid.n_cells, len(strategies)
    target = int(rng.integers(n))
    positions = [int(rng.integers(n)) for _ in range(A)]
    beliefs = [np.append(np.full(n, 0.5 / n), 0.5) for _ in range(A)]
    active = [True] * A
    readings = 0

    def best(cells: np.ndarray, candidates: np.ndarray, position: int) -> int:
        tied = candidates[cells[candidates] >= cells[candidates].max() * (1 - 1e-12)]
        d = grid.distance(np.full(len(tied), position), tied)
        nearest = tied[d <= d.min() + 1e-12]
        return int(nearest[rng.integers(len(nearest))])

    def apply(belief: np.ndarray, cell: int, reading: bool) -> np.ndarray:
        likelihood = np.full(n + 1, fpr if reading else 1 - fpr)
        likelihood[cell] = 1 - fnr if reading else fnr
        belief = belief * likelihood
        return belief / belief.sum()

    everything = np.arange(n)
    step = 0
    for step in range(1, max_steps + 1):
        step_readings = []
        for a in range(A):
            if not active[a]:
                continue
            if strategies[a] == "random":
                cell = int(rng.integers(n))
            elif strategies[a] == "epsilon_greedy":
                d = grid.distance(np.full(n, positions[a]), everything)
                near = np.flatnonzero((d <= radius) & (d > 0))
                cell = (int(near[rng.integers(len(near))]) if rng.random() < epsilon
                        else best(beliefs[a][:n], near, positions[a]))
            else:
                cell = best(beliefs[a][:n], everything, positions[a])
            positions[a] = cell
            reading = bool(rng.random() < (1 - fnr if cell == target else fpr))
            readings += 1
            beliefs[a] = apply(beliefs[a], cell, reading)
            step_readings.append((a, cell, reading))
            present = 1.0 - beliefs[a][n]
            active[a] = lower < present < upper
        for a in range(A):
            if active[a]:
                for reader, cell, reading in step_readings:
                    if reader != a:
                        beliefs[a] = apply(beliefs[a], cell, reading)
        if not any(active):
            break
    return readings, step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=10)
    parser.add_argument("--cols", type=int, default=10)
    parser.add_argument("--engine-runs", type=int, default=5000)
    parser.add_argument("--loop-runs", type=int, default=200)
    parser.add_argument("--agent-runs", type=int, default=10)
    parser.add_argument("--block-size", type=int, default=1000, help="runs per block (the default of [run])")
    parser.add_argument("--moving-runs", type=int, default=1000, help="engine runs, moving target")
    parser.add_argument("--moving-exact-runs", type=int, default=500,
                        help="engine runs, moving target, on the batched exact filter")
    parser.add_argument("--moving-loop-runs", type=int, default=100)
    parser.add_argument("--team-runs", type=int, default=2000, help="engine runs per team")
    parser.add_argument("--team-loop-runs", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3, help="timings per row, best kept")
    parser.add_argument("--only", choices=("one", "teams", "moving"), action="append",
                        help="time only these parts (repeatable; default: all)")
    args = parser.parse_args()
    parts = set(args.only or ("one", "teams", "moving"))
    REPEAT[0] = args.repeat

    config = config_from_dict({
        "grid": {"rows": args.rows, "cols": args.cols},
        "search": {"strategy": ["random", "saccadic"]},
        "run": {"runs": args.engine_runs, "block_size": args.block_size, "seed": args.seed},
    })
    grid = Grid.lattice(args.rows, args.cols)
    sprt = SPRT(config.sprt.alpha, config.sprt.beta, config.sprt.statistic)
    upper, lower = sprt.presence_thresholds()
    rng = np.random.default_rng(args.seed)

    warm = config_from_dict({"grid": {"rows": 2, "cols": 2}, "run": {"runs": 2, "block_size": 2}})
    start = time.perf_counter()
    run_block(build_scenario(warm), teams(warm)[0], 0, 2)
    print(f"compiled kernel: {time.perf_counter() - start:.1f} s to compile or load (once per process)")
    warm_team = config_from_dict({"grid": {"rows": 2, "cols": 2}, "search": {"agents": 2},
                                  "run": {"runs": 2, "block_size": 2}})
    start = time.perf_counter()
    run_block(build_scenario(warm_team), teams(warm_team)[0], 0, 2)
    print(f"compiled team kernel: {time.perf_counter() - start:.1f} s to compile or load")
    import os
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{args.rows} x {args.cols} grid, fpr {config.sensor.fpr}, fnr {config.sensor.fnr}, "
          f"posterior SPRT (stop at P(present) >= {upper:.3f} or <= {lower:.3f})")
    header = (f"{'strategy':<10}{'impl':<12}{'runs':>6}{'readings':>10}{'mean TTD':>10}"
              f"{'CPU s':>8}{'readings/s':>12}{'ratio':>8}")
    print(header)
    print("-" * len(header))
    for team in teams(config) if "one" in parts else ():
        loop_time, ttd = timed(lambda: [
            baseline_run(grid, team.label, config.model.fpr, config.model.fnr, upper, lower, rng)
            for _ in range(args.loop_runs)], sum)
        loop_rate = sum(ttd) / loop_time

        for impl, compiled in (("compiled", True), ("vectorised", False)):
            engine_time, blocks = timed(lambda: engine_blocks(
                config, team, args.engine_runs, args.block_size, compiled), _readings)
            engine_readings = sum(int(block.readings.sum()) for block in blocks)
            mean_ttd = np.concatenate([block.ttd for block in blocks]).mean()
            engine_rate = engine_readings / engine_time
            print(f"{team.label if compiled else '':<10}{impl:<12}{args.engine_runs:>6}"
                  f"{engine_readings:>10}{mean_ttd:>10.1f}{engine_time:>8.2f}"
                  f"{engine_rate:>12.0f}{engine_rate / loop_rate:>7.0f}x")
        print(f"{'':<10}{'loop':<12}{args.loop_runs:>6}{sum(ttd):>10}{np.mean(ttd):>10.1f}"
              f"{loop_time:>8.2f}{loop_rate:>12.0f}{1:>7}x")

        agent = Agent.from_scenario(build_scenario(config), team.label)
        start = time.process_time()
        agent_ttd = []
        for _ in range(args.agent_runs):
            world = World(grid, (int(rng.integers(grid.n_cells)),), config.sensor.fpr, config.sensor.fnr)
            agent_ttd.append(search_once(world, agent, int(rng.integers(grid.n_cells)), rng).ttd)
        agent_time = time.process_time() - start
        agent_rate = sum(agent_ttd) / agent_time
        print(f"{'':<10}{'agent':<12}{args.agent_runs:>6}{sum(agent_ttd):>10}{np.mean(agent_ttd):>10.1f}"
              f"{agent_time:>8.2f}{agent_rate:>12.0f}{agent_rate / loop_rate:>8.2f}x")

    team_configs = {
        "2 saccadic": {"search": {"strategy": "saccadic", "agents": 2}},
        "3 saccadic": {"search": {"strategy": "saccadic", "agents": 3}},
        "mixed": {"agent": [{"strategy": "saccadic"}, {"strategy": "random"},
                            {"strategy": "epsilon_greedy"}]},
    }
    if "teams" in parts:
        print(f"teams, perfect communication ({args.team_runs} engine runs, "
              f"{args.team_loop_runs} loop runs; ratio to the team loop, and compiled / vectorised)")
    for label, sections in team_configs.items() if "teams" in parts else ():
        team_config = config_from_dict({
            "grid": {"rows": args.rows, "cols": args.cols},
            "run": {"runs": args.team_runs, "block_size": args.block_size, "seed": args.seed},
            **sections})
        team = teams(team_config)[0]
        loop_time, loop_runs = timed(lambda: [
            baseline_team_run(grid, [s.value for s in team.strategies], config.model.fpr,
                              config.model.fnr, upper, lower, rng)
            for _ in range(args.team_loop_runs)], lambda runs: sum(r for r, _ in runs))
        loop_readings = [r for r, _ in loop_runs]
        loop_rate = sum(loop_readings) / loop_time
        rates = {}
        for impl, compiled in (("compiled", True), ("vectorised", False)):
            engine_time, blocks = timed(lambda: engine_blocks(
                team_config, team, args.team_runs, args.block_size, compiled), _readings)
            engine_readings = sum(int(block.readings.sum()) for block in blocks)
            mean_ttd = np.concatenate([block.ttd for block in blocks]).mean()
            rates[impl] = engine_readings / engine_time
            print(f"{label if compiled else '':<11}{impl:<11}{args.team_runs:>6}"
                  f"{engine_readings:>10}{mean_ttd:>10.1f}{engine_time:>8.2f}"
                  f"{rates[impl]:>12.0f}{rates[impl] / loop_rate:>7.0f}x")
        print(f"{'':<10}{'loop':<12}{args.team_loop_runs:>6}{sum(loop_readings):>10}"
              f"{np.mean([t for _, t in loop_runs]):>10.1f}{loop_time:>8.2f}{loop_rate:>12.0f}"
              f"{1:>7}x")
        print(f"{'':<10}compiled / vectorised: {rates['compiled'] / rates['vectorised']:.1f}x")

    if "moving" in parts:
        _moving_rows(args, config, grid, upper, lower, rng)


def _moving_rows(args, config, grid, upper, lower, rng) -> None:
    """The moving-target rows (see the module docstring)."""
    matrix = RandomWalk(0.9, 4).matrix(grid)
    loop_time, ttd = timed(lambda: [
        baseline_run(grid, "saccadic", config.model.fpr, config.model.fnr, upper, lower, rng,
                     motion=matrix, stay=0.9) for _ in range(args.moving_loop_runs)], sum)
    loop_rate = sum(ttd) / loop_time
    print("saccadic, moving target (random walk, stay 0.9, known to the agents); ratio to the loop")
    rates = {}
    for label, extra, compiled, runs in (
            ("compiled", {}, True, args.moving_runs),
            ("exact batch", {}, False, args.moving_exact_runs),
            ("2, lossy", {"search": {"strategy": "saccadic", "agents": 2},
                          "comms": {"model": "inverse_distance", "range": 4.0}}, True,
             args.moving_runs)):
        moving = config_from_dict({
            "grid": {"rows": args.rows, "cols": args.cols},
            "world": {"motion": "random_walk", "stay": 0.9},
            "model": {"motion": "random_walk", "stay": 0.9},
            "search": {"strategy": "saccadic"},
            "run": {"runs": runs, "block_size": args.block_size, "seed": args.seed}, **extra})
        team = teams(moving)[0]
        try:
            engine_time, blocks = timed(lambda: engine_blocks(
                moving, team, runs, args.block_size, compiled), _readings)
        except ValueError as error:
            print(f"{'':<10}{label:<12} refused: {error}")
            continue
        engine_readings = sum(int(block.readings.sum()) for block in blocks)
        rates[label] = engine_readings / engine_time
        mean_ttd = np.concatenate([block.ttd for block in blocks]).mean()
        print(f"{'':<10}{label:<12}{runs:>6}{engine_readings:>10}{mean_ttd:>10.1f}"
              f"{engine_time:>8.2f}{rates[label]:>12.0f}{rates[label] / loop_rate:>7.0f}x")
    print(f"{'':<10}{'loop':<12}{args.moving_loop_runs:>6}{sum(ttd):>10}{np.mean(ttd):>10.1f}"
          f"{loop_time:>8.2f}{loop_rate:>12.0f}{1:>7}x")
    if "compiled" in rates and "exact batch" in rates:
        print(f"{'':<10}compiled / exact batch: {rates['compiled'] / rates['exact batch']:.1f}x")


def _readings(blocks) -> int:
    return sum(int(block.readings.sum()) for block in blocks)


if __name__ == "__main__":
    main()
