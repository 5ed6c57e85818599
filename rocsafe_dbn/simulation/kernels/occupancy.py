"""The occupancy method (``[search] method = "occupancy"``) on the compiled kernel.

Same searches as the vectorised loop of
:func:`~rocsafe_dbn.simulation.occupancy_engine.run_occupancy_block`, its reference: the
block is lowered with the sequential kernel's :func:`~rocsafe_dbn.simulation.kernels.lower`
(strategy tables, rates, the world's reading order) and each step reuses its phases, which
draw the same variates in the same order as the vectorised loop does
(:func:`~rocsafe_dbn.simulation.kernels.loop._strategy_uniforms`,
:func:`~rocsafe_dbn.simulation.kernels.loop._moves`,
:func:`~rocsafe_dbn.simulation.kernels.loop._readings`,
:func:`~rocsafe_dbn.simulation.kernels.loop._compact`). Only the belief and the stopping rule
are this module's:

- the team's one map of per-cell log-odds ``logodds (R, n)``, updated at the read cells only
  (:class:`~rocsafe_dbn.inference.BatchOccupancyFilter`'s O(1) update, its terms computed by
  the same numpy expression, :func:`~rocsafe_dbn.inference.occupancy.reading_log_odds`);
- the strategies' scores: the kernel's strategies compare linear weights, and the vectorised
  loop hands them a belief proportional to ``p_i`` on undecided cells and 0 on decided ones, so
  the weights ``w[r * A + a, i]`` are ``p_i`` and 0, renewed at the cells read (with the
  running maximum that saccadic reads, as the sequential kernel keeps it);
- the per-cell SPRT: a cell's statistic moves only when it is read, so after step 0 (tested on
  every cell, in Python, by the reference's own routine) only the cells read in a step are
  tested; cells crossing the upper threshold together are taken by decreasing statistic, then
  lowest index, as the reference's stable sort takes them.

Records agree with the reference as the sequential kernel's do: integers exactly, floats
(distance, trace, snapshots) to rounding (another exp/log and summation order).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from rocsafe_dbn.simulation.kernels import (
    CHUNK_WORK,
    KernelInputError,
    _grown,
    _interrupts_between_chunks,
    check_plan,
)
from rocsafe_dbn.simulation.kernels.loop import (
    Plan,
    State,
    _compact,
    _cost_weighted_moves,
    _kept_top,
    _moves,
    _readings,
    _strategy_uniforms,
)

UNDECIDED, OCCUPIED, CLEARED = 0, 1, 2  # as occupancy_engine's


class Occupancy(NamedTuple):
    """The occupancy map of a block's runs (updated in place), beside the kernel's State.

    ``R`` runs, ``n`` cells, ``A`` agents. The runs' outcome is kept in the State's records
    (``agent_ttd``, ``agent_found``, ``agent_n_found``, the same for every agent of a run).
    """

    logodds: np.ndarray  # (R, n) posterior log-odds that each cell is occupied
    cell_prior: np.ndarray  # (R, n) the prior log-odds (the likelihood statistic subtracts it)
    decided: np.ndarray  # (R, n) int8 UNDECIDED, OCCUPIED or CLEARED
    undecided: np.ndarray  # (R,) cells still undecided
    terms: np.ndarray  # (A, 2) log-odds increment of a reading 0 and of a reading 1, per agent
    scored: bool  # some strategy reads the belief: keep State.w = p (undecided), 0
    crossing: np.ndarray  # (A,) scratch


def check_occupancy(state: State, occ: Occupancy) -> None:
    """Shapes of the occupancy map against the kernel's State (numba checks no bounds)."""
    runs, A = state.positions.shape
    n = state.w.shape[1] - 1
    for name in ("logodds", "cell_prior", "decided"):
        if getattr(occ, name).shape != (runs, n):
            raise KernelInputError(f"compiled occupancy search: {name} has shape "
                                   f"{getattr(occ, name).shape}, not ({runs}, {n})")
    if occ.undecided.shape != (runs,) or occ.terms.shape != (A, 2) or occ.crossing.shape != (A,):
        raise KernelInputError("compiled occupancy search: the map's per-run or per-agent "
                               "arrays do not match the block")


@njit(cache=True, error_model="numpy")
def _p(logodds):
    """The vectorised loop's ``p = 1 / (1 + exp(-logodds))``."""
    return 1.0 / (1.0 + math.exp(-logodds))


@njit(cache=True, error_model="numpy")
def _rescore(w, top_valid, top_w, top_count, row, cell, new):
    """Set one score, keeping the row's running maximum and its count
    (:func:`~rocsafe_dbn.simulation.kernels.loop._kept_top`, as the sequential kernel does).
    One path through, as :func:`~rocsafe_dbn.simulation.kernels.loop._read` (where it says
    why): the maximum is updated even where it is unknown, and then unused."""
    old = w[row, cell]
    w[row, cell] = new
    top, count = _kept_top(top_w[row], top_count[row], old, new)
    top_w[row] = top
    top_count[row] = count
    valid = top_valid[row]
    top_valid[row] = valid and count > 0


@njit(cache=True, error_model="numpy")
def _log1p_exp(x):
    """``log(1 + e^x)`` as numpy's ``logaddexp(0, x)``."""
    if x > 0.0:
        return x + math.log1p(math.exp(-x))
    return math.log1p(math.exp(x))


@njit(cache=True, error_model="numpy")
def _update_and_test(P, S, M, n_active, step):
    """Every run still searching: its agents' readings added to the map in agent order, the
    per-cell SPRT on the cells read, the scores renewed, the trace and snapshots."""
    logodds, cell_prior, decided, undecided = M.logodds, M.cell_prior, M.decided, M.undecided
    terms, crossing = M.terms, M.crossing
    positions, values, active, n_read = S.positions, S.values, S.active, S.n_read
    agent_active, agent_ttd = S.agent_active, S.agent_ttd
    agent_found, agent_n_found = S.agent_found, S.agent_n_found
    w, top_valid, top_w, top_count = S.w, S.top_valid, S.top_w, S.top_count
    trace, snapshots, snapshot_steps = S.trace, S.snapshots, P.snapshot_steps
    likelihood, log_upper, log_lower = P.likelihood, P.log_upper, P.log_lower
    n = logodds.shape[1]
    A = positions.shape[1]
    K = agent_found.shape[2]
    for i in range(n_active):
        r = active[i]
        for a in range(A):
            v = 1 if values[i, a] else 0
            logodds[r, positions[r, a]] += terms[a, v]
            n_read[r, a] += 1
        # The per-cell SPRT on the undecided cells read (each once); the crossing ones in
        # the reference's order: decreasing statistic, then lowest cell.
        count = 0
        for a in range(A):
            cell = positions[r, a]
            seen = False
            for b in range(a):
                seen = seen or positions[r, b] == cell
            if seen or decided[r, cell] != UNDECIDED:
                continue
            stat = logodds[r, cell] - (cell_prior[r, cell] if likelihood else 0.0)
            if stat <= log_lower:
                decided[r, cell] = CLEARED
                undecided[r] -= 1
            elif stat >= log_upper:
                j = count
                while j > 0:
                    other = crossing[j - 1]
                    s = logodds[r, other] - (cell_prior[r, other] if likelihood else 0.0)
                    if s > stat or (s == stat and other < cell):
                        break
                    crossing[j] = other
                    j -= 1
                crossing[j] = cell
                count += 1
        found = agent_n_found[r, 0]
        for j in range(count):
            if found >= K:
                break
            cell = crossing[j]
            for a in range(A):
                agent_found[r, a, found] = cell
            decided[r, cell] = OCCUPIED
            undecided[r] -= 1
            found += 1
        done = found >= K or undecided[r] == 0
        for a in range(A):
            agent_n_found[r, a] = found
            if done:
                agent_active[r, a] = False
                agent_ttd[r, a] = step
        if M.scored and not done:
            for a in range(A):
                cell = positions[r, a]
                new = 0.0 if decided[r, cell] != UNDECIDED else _p(logodds[r, cell])
                for b in range(A):
                    _rescore(w, top_valid, top_w, top_count, r * A + b, cell, new)
        if r < trace.shape[1]:  # P(some cell occupied) = 1 - prod_i (1 - p_i)
            total = 0.0
            for c in range(n):
                total += _log1p_exp(logodds[r, c])
            trace[step - 1, r] = -math.expm1(-total)
        if r == 0:
            for s in range(snapshot_steps.shape[0]):
                if snapshot_steps[s] == step:  # occupancy_engine.strategy_belief of run 0
                    log_free = 0.0
                    for c in range(n):
                        if decided[0, c] == UNDECIDED:
                            log_free += math.log1p(-1.0 / (1.0 + math.exp(-logodds[0, c])))
                    norm = math.exp(log_free)
                    for c in range(n):
                        p = 1.0 / (1.0 + math.exp(-logodds[0, c]))
                        snapshots[s, c] = p if decided[0, c] == UNDECIDED else 0.0
                        norm += snapshots[s, c]
                    snapshots[s, n] = math.exp(log_free)
                    for c in range(n + 1):
                        snapshots[s, c] /= norm


@njit(cache=True, error_model="numpy")
def advance_occupancy(P, S, M, rng, until):
    """Run the block's occupancy searches on until step ``until`` (or ``P.max_steps``) or
    until every run has stopped; returns the step reached (as loop.advance)."""
    step = S.clock[0]
    n_active = S.clock[1]
    limit = min(until, P.max_steps)
    while n_active > 0 and step < limit:
        step += 1
        _strategy_uniforms(P, S, rng, n_active)
        _moves(P, S, n_active)
        if P.cost_weighted:
            _cost_weighted_moves(P, S, n_active)
        _readings(P, S, rng, n_active)
        _update_and_test(P, S, M, n_active, step)
        n_active = _compact(S, n_active)
    S.clock[0] = step
    S.clock[1] = n_active
    return step


def run_occupancy_search(plan: Plan, state: State, occ: Occupancy,
                         rng: np.random.Generator) -> State:
    """Run a lowered occupancy block to its end, chunk by chunk, as
    :func:`~rocsafe_dbn.simulation.kernels.run_search` does (a Ctrl-C noted during a chunk is
    raised between chunks); runs still searching at ``max_steps`` get it as their TTD.

    Raises :class:`~rocsafe_dbn.simulation.kernels.KernelInputError` before the kernel runs
    if an input is out of bounds.
    """
    check_plan(plan, state)
    check_occupancy(state, occ)
    A = state.positions.shape[1]
    with _interrupts_between_chunks() as interrupted:
        while state.clock[1] > 0 and state.clock[0] < plan.max_steps:
            step = int(state.clock[0])
            chunk = int(max(8, min(4096, CHUNK_WORK // max(1, int(state.clock[1]) * A * 16))))
            until = min(step + chunk, plan.max_steps)
            state = state._replace(trace=_grown(state.trace, 0, until, np.nan))
            advance_occupancy(plan, state, occ, rng, until)
            if interrupted():
                raise KeyboardInterrupt
    left = state.active[: state.clock[1]]
    state.agent_ttd[left] = state.clock[0]
    return state._replace(trace=state.trace[: state.clock[0]])


@njit(cache=True, error_model="numpy")
def initial_scores(w, logodds, decided):
    """The strategies' scores before step 1: ``w[r * A + a, i] = p_i``, 0 where
    decided (computed as the kernel renews them, so that equal log-odds give equal scores)."""
    runs, n = logodds.shape
    A = w.shape[0] // runs
    for r in range(runs):
        for c in range(n):
            new = 0.0 if decided[r, c] != UNDECIDED else _p(logodds[r, c])
            for a in range(A):
                w[r * A + a, c] = new
