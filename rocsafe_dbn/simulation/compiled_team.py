"""The several-agent search loop compiled with numba: the engine's fast path for teams.

This is the toolkit's own kernel, a restatement of the vectorised loop of
:func:`~rocsafe_dbn.simulation.engine.run_block` for a team of ``A >= 2`` agents with binary
detectors searching a static world (docs/concepts/several.md): mixed strategies, heterogeneous sensors
(each agent's own model rates and true rates), perfect or inverse-distance communication. Per
step it draws the same variates from the same :class:`numpy.random.Generator` in the same order
as the vectorised loop:

1. the strategies' uniforms, group by group in the order of
   :meth:`~rocsafe_dbn.simulation.team.Team.groups`, each kind of variate as one
   ``(runs still searching, agents of the group)`` array in row-major order, for stopped
   agents too (their choices are discarded);
2. the world's readings, reading variable by reading variable in the world model's slice
   order, one uniform per run still searching (a stopped agent reads where it stays);
3. the exchange's ``(runs, A, A)`` uniforms, drawn whatever the communication model.

So the two implementations give the same per-run records;
``tests/simulation/test_simulation_compiled_team.py`` proves it record for record. What
differs is arithmetic, as in :mod:`~rocsafe_dbn.simulation.compiled_engine` (whose filter
update, ties rule and maximum this module reuses): strategies compare log-weights instead of
normalised beliefs, and the SPRT compares the running total with exponentiated thresholds.

Knowledge is ``known[r, j, k]``, the number of reader ``k``'s readings agent ``j`` holds (every
agent's log is a prefix of each reader's readings, see :mod:`~rocsafe_dbn.simulation.engine`);
a receiver applies reader ``k``'s readings ``known_before .. known_after - 1`` in that order,
reader by reader, which is the vectorised loop's order for each belief row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.inference.static_target import check_open_rates, reading_log_terms
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.simulation.compiled_engine import (
    EPSILON_GREEDY,
    RANDOM,
    SACCADIC,
    STRATEGY_CODES,
    SWEEP,
    _apply,
    _choose,
    _recompute,
    _top,
)
from rocsafe_dbn.simulation.config import CommsModel
from rocsafe_dbn.sprt import SPRT, Statistic
from rocsafe_dbn.strategies import Strategy
from rocsafe_dbn.strategies.cost import CostWeightedStrategy
from rocsafe_dbn.strategies.greedy import (
    EpsilonGreedyStrategy,
    SaccadicStrategy,
    pairwise_distances,
)
from rocsafe_dbn.strategies.sweep import SweepStrategy
from rocsafe_dbn.strategies.ties import CandidateTable

PERFECT, INVERSE_DISTANCE = range(2)  # communication codes of the kernel


# Inlined: a call passing a dozen arrays costs more than the choice itself.
@njit(cache=True, error_model="numpy", inline="always")
def _move(code, w, row, origin, n, u_explore, u_uniform, u_choice, memory, r, a, cycle,
          near_cells, near_count, near_shell_end, near_max_shell, all_cells, all_count,
          all_shell_end, all_max_shell, epsilon, log_inverse_costs, scores):
    """The next cell of one agent (belief row ``row``), as its strategy's ``select`` would
    choose it with the given uniforms; the sweep's cycle index is advanced in ``memory``."""
    if code == RANDOM:
        return min(int(u_choice * n), n - 1)
    if code == SWEEP:
        index = memory[r, a] % cycle.shape[0]
        memory[r, a] = (index + 1) % cycle.shape[0]
        return cycle[index]
    if code == EPSILON_GREEDY:
        count = near_count[origin]
        if count == 0:
            return origin
        if u_explore < epsilon:
            return near_cells[origin, min(int(u_uniform * count), count - 1)]
        top = -np.inf
        for j in range(count):  # the best neighbour: _choose reads only the candidates
            top = max(top, w[row, near_cells[origin, j]])
        return _choose(w[row], origin, near_cells, near_count, near_shell_end, near_max_shell,
                       top, u_choice)
    if code == SACCADIC:
        return _choose(w[row], origin, all_cells, all_count, all_shell_end, all_max_shell,
                       _top(w[row], n), u_choice)
    # COST_WEIGHTED: belief per unit cost, in log space
    for c in range(n):
        scores[c] = w[row, c] + log_inverse_costs[origin, c]
    return _choose(scores, origin, all_cells, all_count, all_shell_end, all_max_shell,
                   _top(scores, n), u_choice)


@njit(cache=True, error_model="numpy")
def search_team(w, offset, total, error, prior_log_odds, targets, positions, memory,
                coordinates, agent_code, group_code, group_start, group_agents, cycle,
                near_cells, near_count, near_shell_end, near_max_shell,
                all_cells, all_count, all_shell_end, all_max_shell, epsilon, log_inverse_costs,
                true_fpr, true_fnr, reading_order, log_miss, delta, likelihood, log_upper,
                log_lower, max_targets, max_steps, comms, comms_range, trace_rows,
                snapshot_steps, snapshots, rng):
    """Run every search of a block of ``R`` runs of an ``A``-agent team to its end.

    Shapes: ``w`` (R*A, n+1) and ``offset``/``total``/``error``/``prior_log_odds`` (R*A,) are
    a BatchGridFilter's state, row ``r * A + a``; ``targets`` (R, T); ``positions`` (R, A)
    start cells, then the final ones; ``memory`` (R, A) sweep cycle indices; ``agent_code``
    (A,) each agent's strategy code; groups ``g`` are ``group_agents[group_start[g]:
    group_start[g + 1]]`` with strategy ``group_code[g]``; ``true_fpr``/``true_fnr`` (A,) the
    world's rates; ``reading_order`` (A,) the agents in the order the world draws their
    readings; ``log_miss``/``delta`` (A, 2) each agent's model log terms for a reading of 0
    and of 1; ``comms`` PERFECT or INVERSE_DISTANCE (P(arrive) = 1 within distance 1, 1/d up
    to ``comms_range``, 0 beyond); ``snapshots`` (len(snapshot_steps), n+1) filled at those
    steps with run 0's agent 0 belief if it is still searching.

    Returns ``(agent_ttd, agent_found, agent_n_found, distance, n_read, held_at_stop,
    truncated, trace)``: per agent (R, A) (``agent_found`` (R, A, K)), ``held_at_stop`` the
    readings an agent held when it stopped (the team's answer breaks ties on it),
    ``truncated`` (R,), ``trace`` (steps, trace_rows) agent 0's belief in presence after its
    own reading (NaN once it has stopped).
    """
    rows_total, width = w.shape
    n = width - 1
    runs, A = positions.shape
    agent_ttd = np.zeros((runs, A), dtype=np.int64)
    agent_found = np.full((runs, A, max_targets), -1, dtype=np.int64)
    agent_n_found = np.zeros((runs, A), dtype=np.int64)
    distance = np.zeros((runs, A))
    n_read = np.zeros((runs, A), dtype=np.int64)
    known = np.zeros((runs, A, A), dtype=np.int64)
    held_at_stop = np.zeros((runs, A), dtype=np.int64)
    agent_active = np.ones((runs, A), dtype=np.bool_)
    history_cell = np.zeros((runs, A, 64), dtype=np.int64)
    history_value = np.zeros((runs, A, 64), dtype=np.bool_)
    active = np.arange(runs)  # runs with an agent still searching, in order
    n_active = runs
    u_explore = np.empty((runs, A))
    u_uniform = np.empty((runs, A))
    u_choice = np.empty((runs, A))
    values = np.empty((runs, A), dtype=np.bool_)
    draws = np.empty((runs, A, A))
    before = np.empty((A, A), dtype=np.int64)
    scores = np.empty(n)
    ratio = np.exp(delta)
    bounds_stale = np.ones(rows_total, dtype=np.bool_)
    upper = np.empty(rows_total)
    lower = np.empty(rows_total)
    trace = np.full((64 if trace_rows else 0, trace_rows), np.nan)
    step = 0
    while n_active > 0 and step < max_steps:
        step += 1
        if trace_rows and step > trace.shape[0]:
            grown = np.full((2 * trace.shape[0], trace_rows), np.nan)
            grown[: trace.shape[0]] = trace
            trace = grown
        # 1. The strategies' variates, group by group, as their batched select draws them.
        for g in range(group_code.shape[0]):
            code = group_code[g]
            first, last = group_start[g], group_start[g + 1]
            if code == EPSILON_GREEDY:
                for i in range(n_active):
                    for m in range(first, last):
                        u_explore[i, group_agents[m]] = rng.random()
                for i in range(n_active):
                    for m in range(first, last):
                        u_uniform[i, group_agents[m]] = rng.random()
            if code != SWEEP:
                for i in range(n_active):
                    for m in range(first, last):
                        u_choice[i, group_agents[m]] = rng.random()
        # Moves of the agents still searching, from the beliefs at the start of the step.
        for i in range(n_active):
            r = active[i]
            for a in range(A):
                if not agent_active[r, a]:
                    continue
                origin = positions[r, a]
                cell = _move(agent_code[a], w, r * A + a, origin, n, u_explore[i, a],
                             u_uniform[i, a], u_choice[i, a], memory, r, a, cycle, near_cells,
                             near_count, near_shell_end, near_max_shell, all_cells, all_count,
                             all_shell_end, all_max_shell, epsilon, log_inverse_costs, scores)
                distance[r, a] += math.hypot(coordinates[origin, 0] - coordinates[cell, 0],
                                             coordinates[origin, 1] - coordinates[cell, 1])
                positions[r, a] = cell
        # 2. The world's readings: reading variable by variable, one uniform per run.
        for m in range(A):
            a = reading_order[m]
            for i in range(n_active):
                r = active[i]
                cell = positions[r, a]
                hit = False
                for t in range(targets.shape[1]):
                    if targets[r, t] == cell:
                        hit = True
                values[i, a] = rng.random() < ((1.0 - true_fnr[a]) if hit else true_fpr[a])
        # Grow the logs if a reader may pass their end this step.
        longest = 0
        for i in range(n_active):
            for a in range(A):
                longest = max(longest, n_read[active[i], a])
        if longest >= history_cell.shape[2]:
            cap = history_cell.shape[2]
            grown_cell = np.zeros((runs, A, 2 * cap), dtype=np.int64)
            grown_value = np.zeros((runs, A, 2 * cap), dtype=np.bool_)
            grown_cell[:, :, :cap] = history_cell
            grown_value[:, :, :cap] = history_value
            history_cell, history_value = grown_cell, grown_value
        # Each run: its searching agents log and apply their own readings, then test.
        for i in range(n_active):
            r = active[i]
            for a in range(A):
                if not agent_active[r, a]:
                    continue
                row = r * A + a
                cell, value = positions[r, a], values[i, a]
                slot = n_read[r, a]
                history_cell[r, a, slot] = cell
                history_value[r, a, slot] = value
                n_read[r, a] += 1
                known[r, a, a] += 1
                v = 1 if value else 0
                if _apply(w, offset, total, error, row, cell, log_miss[a, v], delta[a, v],
                          ratio[a, v], n):
                    bounds_stale[row] = True
            if r < trace_rows and agent_active[r, 0]:
                present = offset[r * A] + math.log(total[r * A])
                absent = offset[r * A] + w[r * A, n]
                trace[step - 1, r] = 1.0 / (1.0 + math.exp(min(absent - present, 700.0)))
            if r == 0 and agent_active[0, 0]:
                for s in range(snapshot_steps.shape[0]):
                    if snapshot_steps[s] == step:
                        scale = max(w[0, n], 0.0)  # as BatchGridFilter.belief
                        norm = total[0] * math.exp(-scale) + math.exp(w[0, n] - scale)
                        for c in range(n + 1):
                            snapshots[s, c] = math.exp(w[0, c] - scale) / norm
            for a in range(A):
                if not agent_active[r, a]:
                    continue
                row = r * A + a
                if bounds_stale[row]:
                    base = w[row, n] + (prior_log_odds[row] if likelihood else 0.0)
                    upper[row], lower[row] = math.exp(log_upper + base), math.exp(log_lower + base)
                    bounds_stale[row] = False
                searching = True
                if total[row] >= upper[row]:
                    best = 0
                    for c in range(1, n):
                        if w[row, c] > w[row, best]:
                            best = c
                    agent_found[r, a, agent_n_found[r, a]] = best
                    agent_n_found[r, a] += 1
                    if agent_n_found[r, a] >= max_targets:
                        searching = False
                    else:  # condition on "no target at the recorded cell" and search on
                        w[row, best] = -np.inf
                        _recompute(w, offset, total, error, row, n)
                        bounds_stale[row] = True
                elif total[row] <= lower[row]:
                    searching = False
                if not searching:
                    agent_active[r, a] = False
                    agent_ttd[r, a] = step
                    held = 0
                    for k in range(A):
                        held += known[r, a, k]
                    held_at_stop[r, a] = held
        # 3. One round of messages: sender s's log reaches receiver j with its probability.
        for i in range(n_active):
            for s in range(A):
                for j in range(A):
                    draws[i, s, j] = rng.random()
        kept = 0
        for i in range(n_active):
            r = active[i]
            for j in range(A):
                for k in range(A):
                    before[j, k] = known[r, j, k]
            for s in range(A):
                for j in range(A):
                    if s == j:
                        continue
                    if comms == INVERSE_DISTANCE:
                        ps, pj = positions[r, s], positions[r, j]
                        d = math.hypot(coordinates[ps, 0] - coordinates[pj, 0],
                                       coordinates[ps, 1] - coordinates[pj, 1])
                        p = 1.0 if d <= 1.0 else 1.0 / max(d, 1.0)
                        if d > comms_range:
                            p = 0.0
                        if not draws[i, s, j] < p:
                            continue
                    for k in range(A):
                        if before[s, k] > known[r, j, k]:
                            known[r, j, k] = before[s, k]
            # Receivers still searching apply what they lacked, reader by reader, in order.
            for j in range(A):
                if not agent_active[r, j]:
                    continue
                row = r * A + j
                for k in range(A):
                    if k == j:
                        continue
                    for index in range(before[j, k], known[r, j, k]):
                        v = 1 if history_value[r, k, index] else 0
                        if _apply(w, offset, total, error, row, history_cell[r, k, index],
                                  log_miss[k, v], delta[k, v], ratio[k, v], n):
                            bounds_stale[row] = True
            searching = False
            for a in range(A):
                searching = searching or agent_active[r, a]
            if searching:
                active[kept] = r
                kept += 1
        n_active = kept
    truncated = np.zeros(runs, dtype=np.bool_)
    for i in range(n_active):  # stopped by max_steps undecided
        r = active[i]
        truncated[r] = True
        for a in range(A):
            if agent_active[r, a]:
                agent_ttd[r, a] = step
                held = 0
                for k in range(A):
                    held += known[r, a, k]
                held_at_stop[r, a] = held
    return (agent_ttd, agent_found, agent_n_found, distance, n_read, held_at_stop, truncated,
            trace[:step])


def run_team(filt: BatchStaticTargetFilter, prior_log_odds: np.ndarray, targets: np.ndarray,
             positions: np.ndarray, groups: list[tuple[Strategy, np.ndarray]],
             memories: list[np.ndarray], grid: Grid, model_rates: np.ndarray,
             true_rates: np.ndarray, reading_order: np.ndarray, sprt: SPRT, max_targets: int,
             max_steps: int, comms: CommsModel, comms_range: float, trace_rows: int,
             snapshot_steps: tuple[int, ...], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """:func:`search_team` on the engine's objects.

    ``groups`` are the team's strategies (built by the engine, each one of
    :data:`~rocsafe_dbn.simulation.compiled_engine.STRATEGY_CODES`) with their agents, in the
    order of :meth:`~rocsafe_dbn.simulation.team.Team.groups`, and ``memories`` their
    ``(R, A_g, m)`` initial memories; ``filt`` holds row ``r * A + a`` and is updated in place;
    ``model_rates``/``true_rates`` ``(A, 2)`` each agent's ``(fpr, fnr)`` in its model and in
    the world; ``reading_order`` the agents in the order the world model draws their readings.

    Returns the per-agent arrays ``agent_ttd``, ``agent_found`` (R, A, K), ``agent_n_found``,
    ``distance``, ``n_read``, ``held_at_stop``, and ``truncated`` (R,), ``trace`` (steps,
    trace_rows) and ``snapshots`` (len(snapshot_steps), n+1).
    """
    n = grid.n_cells
    runs, A = positions.shape
    check_open_rates(model_rates[:, 0], model_rates[:, 1])

    def ints(a: object) -> np.ndarray:  # one numba specialisation: writable, C order, int64
        return np.array(a, dtype=np.int64, order="C")

    def floats(a: object) -> np.ndarray:
        return np.array(a, dtype=np.float64, order="C")

    agent_code = np.zeros(A, dtype=np.int64)
    memory = np.zeros((runs, A), dtype=np.int64)
    group_agents = np.concatenate([agents for _, agents in groups]).astype(np.int64)
    group_start = np.cumsum([0] + [len(agents) for _, agents in groups]).astype(np.int64)
    near = everything = None
    cycle = np.zeros(1, dtype=np.int64)
    epsilon = 0.0
    log_inverse_costs = np.zeros((1, 1))
    for (strategy, agents), start in zip(groups, memories, strict=True):
        agent_code[agents] = STRATEGY_CODES[strategy.name]
        if isinstance(strategy, SweepStrategy):
            cycle = ints(strategy.cycle)
            memory[:, agents] = start[:, :, 0]
        elif isinstance(strategy, EpsilonGreedyStrategy):
            near, epsilon = strategy.candidates, float(strategy.epsilon)
        elif isinstance(strategy, (SaccadicStrategy, CostWeightedStrategy)):
            # Both list every cell from every origin, nearest first: one table serves both.
            everything = strategy.candidates
        if isinstance(strategy, CostWeightedStrategy):
            costs = strategy.look_cost + strategy.travel_cost * pairwise_distances(grid)
            log_inverse_costs = -np.log(costs)
    no_table = np.zeros((n, 0), dtype=np.int64)

    def table(t: CandidateTable | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        if t is None:
            return no_table, np.zeros(n, dtype=np.int64), no_table, 1
        return ints(t.cells), ints(t.counts), ints(t.shell_end), int(t.max_shell)

    near_cells, near_count, near_shell_end, near_max_shell = table(near)
    all_cells, all_count, all_shell_end, all_max_shell = table(everything)
    log_miss, delta = reading_log_terms(model_rates[:, 0], model_rates[:, 1])  # (A, 2)
    snapshots = np.full((len(snapshot_steps), n + 1), np.nan)
    w, offset, total, error = filt.state_arrays()
    out = search_team(
        w, offset, total, error, floats(prior_log_odds), ints(targets), ints(positions),
        memory, floats(grid.coordinates), agent_code,
        ints([STRATEGY_CODES[s.name] for s, _ in groups]), group_start, group_agents, cycle,
        near_cells, near_count, near_shell_end, near_max_shell,
        all_cells, all_count, all_shell_end, all_max_shell, epsilon, floats(log_inverse_costs),
        floats(true_rates[:, 0]), floats(true_rates[:, 1]), ints(reading_order),
        floats(log_miss), floats(delta), sprt.statistic is Statistic.LIKELIHOOD,
        sprt.stop_upper, sprt.stop_lower, int(max_targets), int(max_steps),
        PERFECT if comms is CommsModel.PERFECT else INVERSE_DISTANCE, float(comms_range),
        int(trace_rows), ints(snapshot_steps).reshape(-1), snapshots, rng)
    keys = ("agent_ttd", "agent_found", "agent_n_found", "distance", "n_read", "held_at_stop",
            "truncated", "trace")
    return {**dict(zip(keys, out, strict=True)), "snapshots": snapshots}
