"""The single-agent search loop compiled with numba: the engine's fast path (docs/concepts/strategies.md).

:func:`~rocsafe_dbn.simulation.engine.run_block` advances all runs of a block at once with
numpy, which costs a few dozen array operations per step whatever the number of runs: the
interpreter's overhead and numpy's fancy indexing dominate. For the commonest experiment, one
agent with the binary sensor, this kernel runs the same loop compiled: per step it visits the
runs still searching in the same order and draws the same variates from the same
:class:`numpy.random.Generator` in the same order as the vectorised loop (numba's ``Generator``
shares the bit generator's state), so the two implementations give the same per-run results;
``tests/simulation/test_simulation_compiled_engine.py`` proves it for every strategy.

What differs is arithmetic, not semantics. The vectorised strategies compare normalised beliefs
``b_i = exp(w_i) / Z``; the kernel compares the log-weights ``w_i`` (the ties rule
``b_i >= b_top (1 - TIE_RTOL)`` becomes ``w_i >= w_top + log(1 - TIE_RTOL)``), which skips
``n`` exponentials per step; it updates the running total with one exponential instead of two
and tests it against ``exp(threshold + w_absent)`` instead of taking a log per reading. The
results differ in the last bits (about 1e-13 relative after many readings), far inside the
tolerances that decide ties (1e-12 relative) and SPRT thresholds (1e-9 absolute), so a choice
or a decision could only differ if a score fell within ~1e-13 of a tolerance's edge.

The strategies' rules are restated here (a compiled kernel cannot call the numpy strategies);
``strategies/`` holds the reference definitions and their documentation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.inference.static_target import (
    EPS,
    REBASE_GAP,
    RECOMPUTE_TOLERANCE,
    TINY_TOTAL,
    check_open_rates,
    reading_log_terms,
)
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.sprt import SPRT, Statistic
from rocsafe_dbn.strategies import Strategy, StrategyName
from rocsafe_dbn.strategies.cost import CostWeightedStrategy
from rocsafe_dbn.strategies.greedy import pairwise_distances
from rocsafe_dbn.strategies.sweep import SweepStrategy
from rocsafe_dbn.strategies.ties import TIE_RTOL

# Strategy codes of the kernel (numba cannot dispatch on enums; module-level ints are
# compile-time constants to it).
RANDOM, SWEEP, EPSILON_GREEDY, SACCADIC, COST_WEIGHTED = range(5)
STRATEGY_CODES = {
    StrategyName.RANDOM: RANDOM,
    StrategyName.SWEEP: SWEEP,
    StrategyName.EPSILON_GREEDY: EPSILON_GREEDY,
    StrategyName.SACCADIC: SACCADIC,
    StrategyName.COST_WEIGHTED: COST_WEIGHTED,
}
LOG_TIE = math.log1p(-TIE_RTOL)


@njit(cache=True, error_model="numpy")
def _top(scores, n):
    """The largest of ``scores[:n]``, with four running maxima so that the comparisons do not
    wait on each other (no NaNs here, so the order of comparisons cannot change the result)."""
    a = b = c = d = -np.inf
    m = n - n % 4
    for i in range(0, m, 4):
        a = max(a, scores[i])
        b = max(b, scores[i + 1])
        c = max(c, scores[i + 2])
        d = max(d, scores[i + 3])
    for i in range(m, n):
        a = max(a, scores[i])
    return max(max(a, b), max(c, d))


@njit(cache=True, error_model="numpy")
def _recompute(w, offset, total, error, r, n):
    """BatchGridFilter._recompute for one row: rebase on the best cell, re-sum exactly."""
    top = _top(w[r], n)
    if not np.isfinite(top):
        top = 0.0
    for i in range(n + 1):
        w[r, i] -= top
    offset[r] += top
    s = 0.0
    for i in range(n):
        s += math.exp(w[r, i])
    total[r] = s
    error[r] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _update(w, offset, total, error, r, cell, value, log_miss, delta, ratio, n):
    """BatchGridFilter.update for one row: O(1) unless the running total needs renewing
    (then the row is rebased and ``True`` returned).

    ``ratio = exp(delta)``: the new weight's exponential is the old one's times it (one exp
    per reading instead of two; equal to rounding).
    """
    v = 1 if value else 0
    return _apply(w, offset, total, error, r, cell, log_miss[v], delta[v], ratio[v], n)


@njit(cache=True, error_model="numpy", inline="always")  # per reading: no call overhead
def _apply(w, offset, total, error, r, cell, lm, step, factor, n):
    """:func:`_update` given the reading's terms as scalars (``log_miss``, ``delta`` and
    ``ratio`` at the reading): the team kernel indexes them per reader without array views."""
    old = w[r, cell]
    new = old + step
    offset[r] += lm
    w[r, cell] = new
    removed = math.exp(old)
    added = removed * factor
    before = total[r]
    t = before - removed + added
    bad = not (t > 0.0) or not np.isfinite(t)
    safe = 1.0 if bad else t
    error[r] += EPS * (before + removed + added)
    total[r] = safe
    if bad or safe < TINY_TOTAL or error[r] > RECOMPUTE_TOLERANCE * safe or new > REBASE_GAP:
        _recompute(w, offset, total, error, r, n)
        return True
    return False


@njit(cache=True, error_model="numpy")
def _choose(scores, origin, cand_cells, cand_count, shell_end, max_shell, top, u):
    """CandidateTable.choose for one agent: the best-scoring candidate, nearest, then at random.

    ``scores`` are log-space; ``top`` the best score over the candidates.
    """
    threshold = top + LOG_TIE
    first = -1
    for j in range(cand_count[origin]):  # candidates are listed nearest first
        if scores[cand_cells[origin, j]] >= threshold:
            first = j
            break
    if first < 0:
        return -1
    if max_shell == 1:
        return cand_cells[origin, first]
    end = shell_end[origin, first]
    count = 0
    for j in range(first, end + 1):
        if scores[cand_cells[origin, j]] >= threshold:
            count += 1
    pick = min(int(u * count), max(count - 1, 0))
    for j in range(first, end + 1):
        if scores[cand_cells[origin, j]] >= threshold:
            if pick == 0:
                return cand_cells[origin, j]
            pick -= 1
    return -1


@njit(cache=True, error_model="numpy")
def search_block(w, offset, total, error, prior_log_odds, targets, positions, memory,
                 coordinates, strategy, cand_cells, cand_count, shell_end, max_shell, cycle,
                 epsilon, log_inverse_costs, true_fpr, true_fnr, log_miss, delta, likelihood,
                 log_upper, log_lower, max_targets, max_steps, trace_rows, snapshot_steps,
                 snapshots, rng):
    """Run every search of a block to its end; the filter arrays are updated in place.

    Shapes: ``w`` (R, n+1) and ``offset``/``total``/``error``/``prior_log_odds`` (R,) are a
    BatchGridFilter's state; ``targets`` (R, T); ``positions`` (R,) start cells, then the
    final ones; ``memory`` (R,) the sweep's cycle index; ``log_miss``/``delta`` (2,) the
    update's log terms for a reading of 0 and of 1; ``log_upper``/``log_lower`` the SPRT's
    stopping points for the log statistic (tolerance included); ``snapshots``
    (len(snapshot_steps), n+1) filled at those steps if run 0 is still searching.

    Returns ``(ttd, found, n_found, distance, readings, truncated, trace)``: ``trace`` (steps,
    trace_rows) is the belief in presence of the first ``trace_rows`` runs after each reading
    (NaN once a run has stopped), its length the number of steps the block took.
    """
    runs, width = w.shape
    n = width - 1
    ttd = np.zeros(runs, dtype=np.int64)
    found = np.full((runs, max_targets), -1, dtype=np.int64)
    n_found = np.zeros(runs, dtype=np.int64)
    distance = np.zeros(runs)
    readings = np.zeros(runs, dtype=np.int64)
    active = np.arange(runs)
    n_active = runs
    u_explore = np.empty(runs)
    u_uniform = np.empty(runs)
    u_choice = np.empty(runs)  # the random cell, or the tie-break among the best cells
    scores = np.empty(n)
    ratio = np.exp(delta)
    top_valid = np.zeros(runs, dtype=np.bool_)  # top_w, top_count hold for this run's cells
    top_w = np.empty(runs)
    top_count = np.zeros(runs, dtype=np.int64)
    bounds_stale = np.ones(runs, dtype=np.bool_)  # w_absent moved since upper/lower were set
    upper = np.empty(runs)
    lower = np.empty(runs)
    trace = np.full((64 if trace_rows else 0, trace_rows), np.nan)
    step = 0
    while n_active > 0 and step < max_steps:
        step += 1
        if trace_rows and step > trace.shape[0]:
            grown = np.full((2 * trace.shape[0], trace_rows), np.nan)
            grown[: trace.shape[0]] = trace
            trace = grown
        # Moves, with the variates drawn as the vectorised strategy draws them: one array
        # (over the active runs, in order) per kind of variate.
        if strategy == RANDOM or strategy == SACCADIC or strategy == COST_WEIGHTED:
            for i in range(n_active):
                u_choice[i] = rng.random()
        elif strategy == EPSILON_GREEDY:
            for i in range(n_active):
                u_explore[i] = rng.random()
            for i in range(n_active):
                u_uniform[i] = rng.random()
            for i in range(n_active):
                u_choice[i] = rng.random()
        # Each run in turn: move, read, update, test (runs are independent, so one pass).
        kept = 0
        for i in range(n_active):
            r = active[i]
            origin = positions[r]
            if strategy == RANDOM:
                cell = min(int(u_choice[i] * n), n - 1)
            elif strategy == SWEEP:
                index = memory[r] % cycle.shape[0]
                cell = cycle[index]
                memory[r] = (index + 1) % cycle.shape[0]
            elif strategy == EPSILON_GREEDY:
                count = cand_count[origin]
                if count == 0:
                    cell = origin
                elif u_explore[i] < epsilon:
                    cell = cand_cells[origin, min(int(u_uniform[i] * count), count - 1)]
                else:  # the best neighbour: _choose reads only the candidates' weights
                    top = -np.inf
                    for j in range(count):
                        top = max(top, w[r, cand_cells[origin, j]])
                    cell = _choose(w[r], origin, cand_cells, cand_count, shell_end, max_shell,
                                   top, u_choice[i])
            elif strategy == SACCADIC:
                if not top_valid[r]:
                    top_w[r] = _top(w[r], n)
                    top_count[r] = 0
                    for c in range(n):
                        top_count[r] += w[r, c] == top_w[r]
                    top_valid[r] = True
                cell = _choose(w[r], origin, cand_cells, cand_count, shell_end, max_shell,
                               top_w[r], u_choice[i])
            else:  # COST_WEIGHTED
                for c in range(n):
                    scores[c] = w[r, c] + log_inverse_costs[origin, c]
                cell = _choose(scores, origin, cand_cells, cand_count, shell_end, max_shell,
                               _top(scores, n), u_choice[i])
            # Fly there. The world answers: the readings' uniforms follow all the moves'
            # uniforms in the stream, one per active run in order, as in the vectorised loop.
            dy = coordinates[origin, 0] - coordinates[cell, 0]
            dx = coordinates[origin, 1] - coordinates[cell, 1]
            distance[r] += math.sqrt(dy * dy + dx * dx)
            positions[r] = cell
            hit = False
            for t in range(targets.shape[1]):
                if targets[r, t] == cell:
                    hit = True
            value = rng.random() < ((1.0 - true_fnr) if hit else true_fpr)
            readings[r] += 1
            old = w[r, cell]
            if _update(w, offset, total, error, r, cell, value, log_miss, delta, ratio, n):
                bounds_stale[r] = True
                top_valid[r] = False
            elif top_valid[r]:
                # Keep the exact maximum of the cells and how many cells equal it, so that
                # saccadic needs no O(n) scan while the maximum stays put (cells never read
                # keep bit-identical weights, so equality is the common case).
                new = w[r, cell]
                if new > top_w[r]:
                    top_w[r], top_count[r] = new, 1
                elif new == top_w[r]:
                    if old != new:
                        top_count[r] += 1
                elif old == top_w[r]:
                    top_count[r] -= 1
                    if top_count[r] == 0:
                        top_valid[r] = False
            if r < trace_rows:
                present = offset[r] + math.log(total[r])
                absent = offset[r] + w[r, n]
                trace[step - 1, r] = 1.0 / (1.0 + math.exp(min(absent - present, 700.0)))
            if r == 0:
                for s in range(snapshot_steps.shape[0]):
                    if snapshot_steps[s] == step:
                        # As BatchGridFilter.belief: shift by a positive absent weight.
                        scale = max(w[0, n], 0.0)
                        norm = total[0] * math.exp(-scale) + math.exp(w[0, n] - scale)
                        for c in range(n + 1):
                            snapshots[s, c] = math.exp(w[0, c] - scale) / norm
            # The log statistic is log(total) - w_absent (- prior log-odds), so the test
            # compares the running total with exp(threshold + w_absent (+ prior log-odds)),
            # renewed only when w_absent moves (rebasing, exclusion): no log per reading.
            # The thresholds passed in already include SPRT.decide's tolerance.
            if bounds_stale[r]:
                base = w[r, n] + (prior_log_odds[r] if likelihood else 0.0)
                upper[r], lower[r] = math.exp(log_upper + base), math.exp(log_lower + base)
                bounds_stale[r] = False
            searching = True
            if total[r] >= upper[r]:
                best = 0
                for c in range(1, n):
                    if w[r, c] > w[r, best]:
                        best = c
                found[r, n_found[r]] = best
                n_found[r] += 1
                if n_found[r] >= max_targets:
                    searching = False
                else:  # condition on "no target at the recorded cell" and search on (docs/concepts/several.md)
                    w[r, best] = -np.inf
                    _recompute(w, offset, total, error, r, n)
                    bounds_stale[r] = True
                    top_valid[r] = False
            elif total[r] <= lower[r]:
                searching = False
            if searching:
                active[kept] = r
                kept += 1
            else:
                ttd[r] = step
        n_active = kept
    truncated = np.zeros(runs, dtype=np.bool_)
    for i in range(n_active):  # stopped by max_steps undecided
        ttd[active[i]] = step
        truncated[active[i]] = True
    return ttd, found, n_found, distance, readings, truncated, trace[:step]


def run_single_agent(filt: BatchStaticTargetFilter, prior_log_odds: np.ndarray, targets: np.ndarray,
                     positions: np.ndarray, memory: np.ndarray, grid: Grid, strategy: Strategy,
                     model_rates: tuple[float, float], true_rates: tuple[float, float],
                     sprt: SPRT, max_targets: int, max_steps: int, trace_rows: int,
                     snapshot_steps: tuple[int, ...],
                     rng: np.random.Generator) -> dict[str, np.ndarray]:
    """:func:`search_block` on the engine's objects: a one-agent team, its strategy (built by
    the engine, one of :data:`STRATEGY_CODES`), a
    :class:`~rocsafe_dbn.inference.BatchStaticTargetFilter` ``filt`` updated in place, the agent's
    model rates and the world's true rates ``(fpr, fnr)`` (from their sensor CPDs).

    Returns the per-run arrays ``ttd``, ``found`` (R, K), ``n_found``, ``distance``,
    ``readings``, ``truncated``, and ``trace`` (steps, trace_rows) and ``snapshots``
    (len(snapshot_steps), n+1).
    """
    n = grid.n_cells
    code = STRATEGY_CODES[strategy.name]
    fpr, fnr = model_rates
    check_open_rates(fpr, fnr)

    # Writable C-contiguous copies of fixed dtypes: numba compiles one specialisation per
    # argument type (read-only arrays are a type of their own), so every strategy shares one.
    def ints(a: object) -> np.ndarray:
        return np.array(a, dtype=np.int64, order="C")

    def floats(a: object) -> np.ndarray:
        return np.array(a, dtype=np.float64, order="C")

    table = getattr(strategy, "candidates", None)
    no_table = np.zeros((n, 0), dtype=np.int64)
    if isinstance(strategy, CostWeightedStrategy):
        costs = strategy.look_cost + strategy.travel_cost * pairwise_distances(grid)
        log_inverse_costs = -np.log(costs)
    else:
        log_inverse_costs = np.zeros((1, 1))
    log_miss, delta = reading_log_terms(fpr, fnr)  # (2,): reading 0, reading 1
    snapshots = np.full((len(snapshot_steps), n + 1), np.nan)
    w, offset, total, error = filt.state_arrays()
    ttd, found, n_found, distance, readings, truncated, trace = search_block(
        w=w, offset=offset, total=total, error=error, prior_log_odds=floats(prior_log_odds),
        targets=ints(targets), positions=positions, memory=memory,
        coordinates=floats(grid.coordinates), strategy=code,
        cand_cells=no_table if table is None else ints(table.cells),
        cand_count=np.zeros(n, dtype=np.int64) if table is None else ints(table.counts),
        shell_end=no_table if table is None else ints(table.shell_end),
        max_shell=1 if table is None else int(table.max_shell),
        cycle=(ints(strategy.cycle) if isinstance(strategy, SweepStrategy)
               else np.zeros(1, dtype=np.int64)),
        epsilon=float(getattr(strategy, "epsilon", 0.0)),
        log_inverse_costs=floats(log_inverse_costs),
        true_fpr=float(true_rates[0]), true_fnr=float(true_rates[1]),
        log_miss=log_miss, delta=delta, likelihood=sprt.statistic is Statistic.LIKELIHOOD,
        log_upper=sprt.stop_upper, log_lower=sprt.stop_lower,
        max_targets=int(max_targets), max_steps=int(max_steps), trace_rows=int(trace_rows),
        snapshot_steps=ints(snapshot_steps).reshape(-1), snapshots=snapshots, rng=rng)
    return {"ttd": ttd, "found": found, "n_found": n_found, "distance": distance,
            "readings": readings, "truncated": truncated, "trace": trace,
            "snapshots": snapshots}
