"""The compiled search loop: one numba kernel for a team of any size (one agent is a team of one).

:func:`advance` runs every search of a block forward by up to a chunk of steps, on two
records: the block's lowered inputs :class:`Plan` (read only) and its :class:`State` (updated
in place; the driver in :mod:`~rocsafe_dbn.simulation.kernels` returns to Python between
chunks, where a pending signal such as Ctrl-C is raised). Per step it draws the same variates
from the same :class:`numpy.random.Generator` in the same order as the vectorised loop of
:func:`~rocsafe_dbn.simulation.engine.run_block`:

1. a moving target's steps (one uniform per present target per run still searching);
2. the strategies' uniforms, group by group in the order of
   :meth:`~rocsafe_dbn.simulation.team.Team.groups`, each kind of variate as one
   ``(runs still searching, agents of the group)`` array in row-major order, for stopped
   agents too (their choices are discarded);
3. the world's readings, reading variable by reading variable in the world model's slice
   order, one uniform per run still searching (a stopped agent reads where it stays), compared
   with the binary detector's rate or, for a sensor whose reading depends on the distance to
   the one target (the radiation sensor), with its table ``P(1 | cell, target)``;
4. with several agents, the exchange's ``(runs, A, A)`` uniforms, whatever the
   communication model.

So on a static world the two implementations give the same per-run records (the agreement
tests prove it record for record). A moving target's step is drawn here from its sparse
transition (the vectorised loop forward-samples the world model instead), so moving-target
results agree in distribution, not draw for draw.

What differs is arithmetic, not semantics. The filter keeps log-weights; the kernel's belief
rows are linear, ``b_i = w_i exp(offset) / Z`` with the weights ``w_i`` of the cells and
``absent`` scaled so that the best cell's is near 1 (the driver converts the rows at lowering
and back to log-weights at the end). A reading multiplies one weight by its likelihood ratio and
renews the running total with no exponential; a moving target's prediction is a sparse product
(:func:`_predict`); the strategies compare weights (the ties rule ``b_i >= b_top (1 - TIE_RTOL)``
becomes ``w_i >= w_top (1 - TIE_RTOL)``), and the SPRT compares the total with
``w_absent exp(threshold)`` instead of taking a log per reading. The results differ from the
vectorised loop's in the last bits (about 1e-13 relative after many readings), far inside the
tolerances that decide ties (1e-12 relative) and SPRT thresholds (1e-9 absolute). A row is
rescaled when a weight passes ``BIG_WEIGHT`` or the total falls below ``TINY_TOTAL``.

Knowledge is ``known[r, j, k]``, the number of reader ``k``'s readings agent ``j`` holds (every
agent's log is a prefix of each reader's readings, see :mod:`~rocsafe_dbn.simulation.engine`);
a receiver applies reader ``k``'s readings ``known_before .. known_after - 1`` in that order,
reader by reader, which is the vectorised loop's order for each belief row.

The strategies' rules are restated here (a compiled kernel cannot call the numpy strategies);
``strategies/`` holds the reference definitions. Every index the kernel reads is checked
before it runs (:func:`~rocsafe_dbn.simulation.kernels.lowering.check_plan`): numba does not
check bounds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from rocsafe_dbn.inference.static_target import EPS, REBASE_GAP, RECOMPUTE_TOLERANCE, TINY_TOTAL
from rocsafe_dbn.inference.ties import TIE_RTOL
from rocsafe_dbn.simulation.kernels.trace import record_run_zero

# Strategy codes (numba cannot dispatch on enums; module-level ints are compile-time constants).
RANDOM, SWEEP, EPSILON_GREEDY, SACCADIC, COST_WEIGHTED = range(5)
PERFECT, INVERSE_DISTANCE = range(2)  # communication codes
# Weights above this, or a total below TINY_TOTAL, are rescaled (the filter's REBASE_GAP, as a
# factor).
BIG_WEIGHT = math.exp(REBASE_GAP)


class Plan(NamedTuple):
    """A block's search lowered to arrays (read only in the kernel).

    ``n`` cells, ``A`` agents, ``R`` runs, ``T`` targets, ``K`` max targets.
    """

    coordinates: np.ndarray  # (n, 2) cell centres, cell units
    agent_code: np.ndarray  # (A,) strategy code of each agent
    group_code: np.ndarray  # (G,) strategy code of each group
    group_start: np.ndarray  # (G+1,) group g is group_agents[group_start[g]:group_start[g+1]]
    group_agents: np.ndarray  # (A,)
    cycle: np.ndarray  # (L,) the sweep's path
    near_cells: np.ndarray  # (n, m) epsilon-greedy candidates, nearest first
    near_count: np.ndarray  # (n,)
    near_shell_end: np.ndarray  # (n, m)
    near_max_shell: int
    all_cells: np.ndarray  # (n, n) every cell from every origin, nearest first
    all_count: np.ndarray  # (n,)
    all_shell_end: np.ndarray  # (n, n)
    all_max_shell: int
    epsilon: float
    cost_weighted: bool  # some agent's strategy is cost_weighted
    inverse_costs: np.ndarray  # (n, n) its 1 / (cost of a look at j from i), or (1, 1)
    true_fpr: np.ndarray  # (A,) the world's rates
    true_fnr: np.ndarray  # (A,)
    reading_order: np.ndarray  # (A,) the agents in the order the world draws their readings
    log_miss: np.ndarray  # (A, 2) per agent and reading (0, 1): added to the row's offset
    ratio: np.ndarray  # (A, 2) the same: the read cell's weight is multiplied by it
    prior_log_odds: np.ndarray  # (R*A,)
    likelihood: bool  # the likelihood-ratio statistic (else posterior odds)
    log_upper: float  # the SPRT's stopping points for the log statistic, tolerance included
    log_lower: float
    max_steps: int
    comms: int  # PERFECT or INVERSE_DISTANCE
    comms_range: float
    trace_rows: int
    snapshot_steps: np.ndarray  # (S,)
    model_moving: bool  # the agents predict with the sparse transition below
    model_indptr: np.ndarray  # (n+2,) CSR rows of the agents' (n+1, n+1) column-stochastic matrix
    model_indices: np.ndarray
    model_data: np.ndarray
    world_moving: bool  # the world's targets move by the sparse transition below
    world_indptr: np.ndarray  # (n+2,) CSC columns: column j lists the next states from j
    world_indices: np.ndarray
    world_data: np.ndarray  # cumulative probabilities within each column
    world_table: bool  # the world's readings come from world_p_one (one target), not the rates
    world_p_one: np.ndarray  # (A, n, n+1) P(reading 1 | drone's cell, target state), or (A, 1, 1)


class State(NamedTuple):
    """A block's search state, updated in place chunk by chunk (``clock`` = [step, runs left])."""

    w: np.ndarray  # (R*A, n+1) linear weights (BatchStaticTargetFilter's), row r * A + a
    offset: np.ndarray  # (R*A,)
    total: np.ndarray
    error: np.ndarray
    targets: np.ndarray  # (R, T) the targets' cells now, -1 absent
    positions: np.ndarray  # (R, A)
    memory: np.ndarray  # (R, A) sweep cycle indices
    agent_active: np.ndarray  # (R, A)
    agent_ttd: np.ndarray  # (R, A)
    agent_found: np.ndarray  # (R, A, K)
    agent_correct: np.ndarray  # (R, A, K)
    agent_n_found: np.ndarray  # (R, A)
    distance: np.ndarray  # (R, A)
    n_read: np.ndarray  # (R, A)
    known: np.ndarray  # (R, A, A)
    held_at_stop: np.ndarray  # (R, A)
    history_cell: np.ndarray  # (R, A, capacity >= steps) if _logs_readings, else (R, A, 0)
    history_value: np.ndarray
    active: np.ndarray  # (R,) runs with an agent still searching, first clock[1] entries
    clock: np.ndarray  # (2,) the step reached, the number of runs still searching
    u_explore: np.ndarray  # (R, A) scratch
    u_uniform: np.ndarray
    u_choice: np.ndarray
    values: np.ndarray  # (R, A) scratch
    draws: np.ndarray  # (R, A, A) scratch
    before: np.ndarray  # (A, A) scratch
    scores: np.ndarray  # (1, n+1) scratch
    spare: np.ndarray  # (n+1,) scratch
    bounds_stale: np.ndarray  # (R*A,) w_absent moved since upper/lower were set
    upper: np.ndarray
    lower: np.ndarray
    top_valid: np.ndarray  # (R*A,) top_w, top_count hold for this row's cells
    top_w: np.ndarray
    top_count: np.ndarray
    trace: np.ndarray  # (capacity >= steps, trace_rows)
    snapshots: np.ndarray  # (S, n+1)
    found_step: np.ndarray  # (R, A, K) the step at which each returned cell was recorded
    prior_w: np.ndarray  # (R*A, n+1) the filter's weights before any reading (a re-filter's
    prior_offset: np.ndarray  # (R*A,) start), or (0, n+1) and (0,) where no agent re-filters
    # Run 0's trace (kernels/trace.py), empty unless recorded: every step's cells and
    # readings (grown chunk by chunk), agent 0's thinned beliefs, [kept, stride, last, stopped].
    run0_cells: np.ndarray = np.zeros((0, 0), dtype=np.int64)  # (capacity >= steps, A)
    run0_readings: np.ndarray = np.zeros((0, 0), dtype=np.int8)  # (capacity >= steps, A)
    run0_frames: np.ndarray = np.zeros((0, 0))  # (F, n+1)
    run0_frame_steps: np.ndarray = np.zeros(0, dtype=np.int64)  # (F,)
    run0_last: np.ndarray = np.zeros(0)  # (n+1,)
    run0_status: np.ndarray = np.array([0, 1, 0, 1], dtype=np.int64)  # (4,)
    run0_max: np.ndarray = np.zeros(1)  # (1,)


@njit(cache=True, error_model="numpy")
def _top(a, row, n):
    """The largest of ``a[row, :n]``, with four running maxima so that the comparisons do not
    wait on each other (no NaNs here, so the order of comparisons cannot change the result).
    A row of a 2-d array rather than a 1-d view: making the view takes and drops a reference
    to the array (two atomic operations) at every call."""
    b0 = b1 = b2 = b3 = -np.inf
    m = n - n % 4
    for i in range(0, m, 4):
        b0 = max(b0, a[row, i])
        b1 = max(b1, a[row, i + 1])
        b2 = max(b2, a[row, i + 2])
        b3 = max(b3, a[row, i + 3])
    for i in range(m, n):
        b0 = max(b0, a[row, i])
    return max(max(b0, b1), max(b2, b3))


@njit(cache=True, error_model="numpy")
def _recompute(w, offset, total, error, r, n):
    """BatchStaticTargetFilter._recompute for one linear row: divide by the best cell, re-sum
    exactly."""
    top = _top(w, r, n)
    if not (top > 0.0 and np.isfinite(top)):
        top = 1.0
    for i in range(n + 1):
        w[r, i] /= top
    offset[r] += math.log(top)
    s = 0.0
    for i in range(n):
        s += w[r, i]
    total[r] = s
    error[r] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _reading(old, total, error, factor):
    """BatchStaticTargetFilter.update's arithmetic for one reading on one row, on scalars: the
    read cell's weight ``old`` becomes ``new = old * factor`` (the reading's likelihood ratio),
    the running total and its error bound follow. Returns ``(new, total, error, renew)``;
    ``renew`` means the row must be summed again (:func:`_recompute`). Scalars in and out, so
    that the per-reading code (:func:`_own_readings`, :func:`_exchange`) takes no reference to
    an array."""
    new = old * factor
    t = total - old + new
    bad = not (t > 0.0) or not np.isfinite(t)
    safe = 1.0 if bad else t
    error += EPS * (total + old + new)
    return (new, safe, error,
            bad or safe < TINY_TOTAL or error > RECOMPUTE_TOLERANCE * safe or new > BIG_WEIGHT)


@njit(cache=True, error_model="numpy")
def belief_into(w, total, row, out):
    """Row ``row``'s normalised belief ``(n+1,)`` written into ``out`` (what reads a belief out
    of the State calls this)."""
    n = w.shape[1] - 1
    norm = total[row] + w[row, n]
    for c in range(n + 1):
        out[c] = w[row, c] / norm


@njit(cache=True, error_model="numpy")
def _choose(scores, row, origin, cand_cells, cand_count, shell_end, max_shell, threshold, u):
    """CandidateTable.choose for one agent on the scores ``scores[row]``: the best-scoring
    candidate, nearest, then at random (-1 if no candidate reaches ``threshold``).

    ``threshold`` is the ties rule's bound (``(1 - TIE_RTOL)`` times the best score over the
    candidates); the origin lists at least one candidate (the callers check). Written with
    one exit and every array read on every path (see :func:`_read`).
    """
    count = cand_count[origin]
    first = 0  # candidates are listed nearest first
    while first < count and scores[row, cand_cells[origin, first]] < threshold:
        first += 1
    found = first < count
    end = shell_end[origin, min(first, count - 1)]  # the last candidate as near as the first
    if max_shell == 1:
        end = first
    if not found:
        end = first - 1
    ties = 0
    for j in range(first, end + 1):
        ties += scores[row, cand_cells[origin, j]] >= threshold
    pick = min(int(u * ties), max(ties - 1, 0))
    j = first  # on to the pick-th tie of the shell
    while found and (pick > 0 or scores[row, cand_cells[origin, j]] < threshold):
        if scores[row, cand_cells[origin, j]] >= threshold:
            pick -= 1
        j += 1
    cell = cand_cells[origin, min(j, count - 1)]
    return cell if found else -1


@njit(cache=True, error_model="numpy", inline="always")
def _kept_top(top, count, old, new):
    """A row's exact maximum ``top`` and the number of cells equal to it, ``count``, after one
    cell's weight moved from ``old`` to ``new``. A count of 0 means the maximum left its last
    cell and is no longer known (the caller marks the row for a rescan). Scalars in and out:
    an array passed to a function, even an inlined one, is reference-counted at each call."""
    if new > top:
        return new, 1
    if new == top:
        return top, count + 1 if old != new else count
    if old == top:
        return top, count - 1
    return top, count


# Helpers on arrays, not on the records: inside a loop, reading an array out of a record at
# each use cost 6x in a micro-benchmark (numba re-extracts and reference-counts it around
# every call). Each phase of a step is its own function that unpacks the few fields it
# uses once: one function holding every array of both records made one-agent blocks 3x
# slower (the arrays' pointers and strides no longer fit in registers).
#
# numba takes a reference to an array (an atomic increment, and a decrement after) wherever
# a variable is bound to it: an inlined helper's array parameters, a row view ``w[row]``, and
# a called function's parameters unless every path through it ends with the same uses of
# its arrays (an early return, a ``break``, a use or a call under an ``if``: LLVM's
# reference-count pruning then keeps them). Per reading and per move these pairs cost more
# than the arithmetic (about a quarter of a three-agent search's time), so the helpers
# called there (:func:`_read`, :func:`_choose`, :func:`_top`) take rows of 2-d arrays and
# scalars, have one exit and read their arrays on every path; the rare renewals are called
# by the phases.
@njit(cache=True, error_model="numpy")
def _read(w, offset, total, error, bounds_stale, top_valid, top_w, top_count, row, cell, lm,
          factor):
    """One reading on one row (:func:`_reading`), keeping the exact maximum of its cells and
    how many cells equal it (so saccadic needs no O(n) scan while the maximum stays put:
    cells never read keep bit-identical weights, so equality is the common case). Returns
    ``True`` if the row's total must be renewed: the caller then calls :func:`_recompute` (a call
    here would make numba count references at every reading); the row's bounds and maximum
    are already marked stale."""
    old = w[row, cell]
    new, t, e, renew = _reading(old, total[row], error[row], factor)
    w[row, cell] = new
    offset[row] += lm
    total[row] = t
    error[row] = e
    # Kept even when about to be marked unknown (top_valid false): the values are then unused.
    top, count = _kept_top(top_w[row], top_count[row], old, new)
    top_w[row] = top
    top_count[row] = count
    valid = top_valid[row]
    top_valid[row] = valid and not renew and count > 0
    stale = bounds_stale[row]
    bounds_stale[row] = stale or renew
    return renew


@njit(cache=True, error_model="numpy")
def _predict(w, offset, total, error, indptr, indices, data, q, row, n):
    """The target's motion on one belief row: ``b'(i) = sum_j M[i, j] b(j)`` over the sparse
    rows of the agents' transition (O(n * neighbours), no exponential). The new total is
    summed from the predicted cells; the row is rescaled only when its weights drift out of
    range. Returns the best cell's weight and how many cells equal it."""
    for i in range(n + 1):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            acc += data[k] * w[row, indices[k]]
        q[i] = acc
    s = 0.0
    top = 0.0
    for i in range(n):
        v = q[i]
        w[row, i] = v
        s += v
        top = max(top, v)
    w[row, n] = q[n]
    total[row] = s
    error[row] = 0.0
    if not (s >= TINY_TOTAL) or top > BIG_WEIGHT:
        _recompute(w, offset, total, error, row, n)
        top = _top(w, row, n)
    count = 0
    for i in range(n):
        count += w[row, i] == top
    return top, count


@njit(cache=True, error_model="numpy")
def _targets_step(P, S, rng, n_active):
    """A moving target's step in every run still searching (one uniform per present target)."""
    indptr, indices, cumulative = P.world_indptr, P.world_indices, P.world_data
    targets, active = S.targets, S.active
    for i in range(n_active):
        r = active[i]
        for t in range(targets.shape[1]):
            c = targets[r, t]
            if c >= 0:
                u = rng.random()
                k = indptr[c]
                end = indptr[c + 1] - 1
                while k < end and cumulative[k] <= u:
                    k += 1
                targets[r, t] = indices[k]


@njit(cache=True, error_model="numpy")
def _predict_all(P, S, n_active):
    """Every searching agent's belief predicted one step of the target's motion."""
    w, offset, total, error = S.w, S.offset, S.total, S.error
    agent_active, active = S.agent_active, S.active
    bounds_stale, top_valid, top_w, top_count = S.bounds_stale, S.top_valid, S.top_w, S.top_count
    indptr, indices, data, q = P.model_indptr, P.model_indices, P.model_data, S.spare
    n = w.shape[1] - 1
    A = agent_active.shape[1]
    for i in range(n_active):
        r = active[i]
        for a in range(A):
            if agent_active[r, a]:
                row = r * A + a
                absent = w[row, n]
                top, count = _predict(w, offset, total, error, indptr, indices, data, q, row, n)
                # The SPRT's bounds follow w_absent, which an absorbing 'absent' keeps.
                if w[row, n] != absent:
                    bounds_stale[row] = True
                top_w[row] = top
                top_count[row] = count
                top_valid[row] = True


@njit(cache=True, error_model="numpy")
def _strategy_uniforms(P, S, rng, n_active):
    """The strategies' variates, group by group, as their batched select draws them."""
    group_code, group_start, group_agents = P.group_code, P.group_start, P.group_agents
    u_explore, u_uniform, u_choice = S.u_explore, S.u_uniform, S.u_choice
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


@njit(cache=True, error_model="numpy")
def _moves(P, S, n_active):
    """Each searching agent moves, from its (predicted) belief; travel is added up
    (cost_weighted agents: :func:`_cost_weighted_moves`)."""
    agent_code, coordinates, cycle, epsilon = P.agent_code, P.coordinates, P.cycle, P.epsilon
    near_cells, near_count, near_shell_end = P.near_cells, P.near_count, P.near_shell_end
    all_cells, all_count, all_shell_end = P.all_cells, P.all_count, P.all_shell_end
    near_max_shell, all_max_shell = P.near_max_shell, P.all_max_shell
    w, positions, memory, agent_active = S.w, S.positions, S.memory, S.agent_active
    distance, active = S.distance, S.active
    u_explore, u_uniform, u_choice = S.u_explore, S.u_uniform, S.u_choice
    top_valid, top_w, top_count = S.top_valid, S.top_w, S.top_count
    n = w.shape[1] - 1
    A = positions.shape[1]
    for i in range(n_active):
        r = active[i]
        for a in range(A):
            if not agent_active[r, a] or agent_code[a] == COST_WEIGHTED:
                continue
            origin = positions[r, a]
            # The strategy's rule, written here rather than in a helper taking the tables:
            # see the note above _read on the references numba takes (~300 ns per move).
            row = r * A + a
            code = agent_code[a]
            if code == RANDOM:
                cell = min(int(u_choice[i, a] * n), n - 1)
            elif code == SWEEP:
                index = memory[r, a] % cycle.shape[0]
                memory[r, a] = (index + 1) % cycle.shape[0]
                cell = cycle[index]
            elif code == EPSILON_GREEDY:
                count = near_count[origin]
                if count == 0:
                    cell = origin
                elif u_explore[i, a] < epsilon:
                    cell = near_cells[origin, min(int(u_uniform[i, a] * count), count - 1)]
                else:  # the best neighbour: _choose reads only the candidates
                    top = -np.inf
                    for j in range(count):
                        top = max(top, w[row, near_cells[origin, j]])
                    cell = _choose(w, row, origin, near_cells, near_count, near_shell_end,
                                   near_max_shell, top * (1.0 - TIE_RTOL), u_choice[i, a])
            else:  # SACCADIC (cost_weighted agents were skipped)
                if not top_valid[row]:
                    top = _top(w, row, n)
                    count = 0
                    for c in range(n):
                        count += w[row, c] == top
                    top_w[row] = top
                    top_count[row] = count
                    top_valid[row] = True
                cell = _choose(w, row, origin, all_cells, all_count, all_shell_end,
                               all_max_shell, top_w[row] * (1.0 - TIE_RTOL), u_choice[i, a])
            dy = coordinates[origin, 0] - coordinates[cell, 0]
            dx = coordinates[origin, 1] - coordinates[cell, 1]
            distance[r, a] += math.sqrt(dy * dy + dx * dx)
            positions[r, a] = cell


@njit(cache=True, error_model="numpy")
def _cost_weighted_moves(P, S, n_active):
    """Each searching cost_weighted agent moves to the cell of best belief per unit cost. A
    pass of its own (moves are independent, so the order of agents does not matter): this
    O(n) loop written inside :func:`_moves` made the other strategies' moves 5-15 % slower,
    and a call to a helper there cost cost_weighted a fifth of its speed."""
    agent_code, coordinates, inverse_costs = P.agent_code, P.coordinates, P.inverse_costs
    all_cells, all_count, all_shell_end = P.all_cells, P.all_count, P.all_shell_end
    all_max_shell = P.all_max_shell
    w, positions, agent_active = S.w, S.positions, S.agent_active
    distance, active, scores, u_choice = S.distance, S.active, S.scores, S.u_choice
    n = w.shape[1] - 1
    A = positions.shape[1]
    for i in range(n_active):
        r = active[i]
        for a in range(A):
            if not agent_active[r, a] or agent_code[a] != COST_WEIGHTED:
                continue
            origin = positions[r, a]
            row = r * A + a
            best = 0.0
            for c in range(n):
                score = w[row, c] * inverse_costs[origin, c]
                scores[0, c] = score
                best = max(best, score)
            cell = _choose(scores, 0, origin, all_cells, all_count, all_shell_end,
                           all_max_shell, best * (1.0 - TIE_RTOL), u_choice[i, a])
            dy = coordinates[origin, 0] - coordinates[cell, 0]
            dx = coordinates[origin, 1] - coordinates[cell, 1]
            distance[r, a] += math.sqrt(dy * dy + dx * dx)
            positions[r, a] = cell


@njit(cache=True, error_model="numpy")
def _readings(P, S, rng, n_active):
    """The world's readings: reading variable by variable, one uniform per run."""
    reading_order, true_fpr, true_fnr = P.reading_order, P.true_fpr, P.true_fnr
    positions, targets, values, active = S.positions, S.targets, S.values, S.active
    n = P.coordinates.shape[0]
    for m in range(reading_order.shape[0]):
        a = reading_order[m]
        fpr, hit_rate = true_fpr[a], 1.0 - true_fnr[a]
        for i in range(n_active):
            r = active[i]
            cell = positions[r, a]
            if P.world_table:  # a sensor whose reading depends on the distance (radiation)
                source = targets[r, 0] if targets.shape[1] > 0 and targets[r, 0] >= 0 else n
                values[i, a] = rng.random() < P.world_p_one[a, cell, source]
                continue
            hit = False
            for t in range(targets.shape[1]):
                if targets[r, t] == cell:
                    hit = True
            values[i, a] = rng.random() < (hit_rate if hit else fpr)


@njit(cache=True, error_model="numpy", inline="always")
def _logs_readings(A, comms):
    """Whether the agents keep a log of their readings (``State.history_*``, which the driver
    grows to hold every step): only a team on links that may drop a message needs one, for
    the readings that arrive after their step (:func:`_exchange`)."""
    return A > 1 and comms != PERFECT


@njit(cache=True, error_model="numpy")
def _own_readings(P, S, n_active, step):
    """Each searching agent logs and applies its own reading; the trace and snapshots."""
    log_miss, ratio = P.log_miss, P.ratio
    trace_rows, snapshot_steps = P.trace_rows, P.snapshot_steps
    w, offset, total, error = S.w, S.offset, S.total, S.error
    positions, values, agent_active, active = S.positions, S.values, S.agent_active, S.active
    n_read, known, history_cell, history_value = S.n_read, S.known, S.history_cell, S.history_value
    bounds_stale, top_valid, top_w, top_count = S.bounds_stale, S.top_valid, S.top_w, S.top_count
    trace, snapshots = S.trace, S.snapshots
    n = w.shape[1] - 1
    A = positions.shape[1]
    logs = _logs_readings(A, P.comms)
    for i in range(n_active):
        r = active[i]
        for a in range(A):
            if not agent_active[r, a]:
                continue
            cell = positions[r, a]
            v = 1 if values[i, a] else 0
            slot = n_read[r, a]
            if logs:
                history_cell[r, a, slot] = cell
                history_value[r, a, slot] = v == 1
            n_read[r, a] = slot + 1
            known[r, a, a] += 1
            row = r * A + a
            if _read(w, offset, total, error, bounds_stale, top_valid, top_w, top_count, row,
                     cell, log_miss[a, v], ratio[a, v]):
                _recompute(w, offset, total, error, row, n)
        if r < trace_rows and agent_active[r, 0]:
            row = r * A
            trace[step - 1, r] = total[row] / (total[row] + w[row, n])
        if r == 0 and agent_active[0, 0]:
            for s in range(snapshot_steps.shape[0]):
                if snapshot_steps[s] == step:
                    belief_into(w, total, 0, snapshots[s])


@njit(cache=True, error_model="numpy")
def _tests(P, S, n_active, step):
    """The SPRT on every agent that just read; sequential localisation on acceptance of H1."""
    prior_log_odds, likelihood = P.prior_log_odds, P.likelihood
    log_upper, log_lower = P.log_upper, P.log_lower
    w, offset, total, error = S.w, S.offset, S.total, S.error
    targets, agent_active, active, known = S.targets, S.agent_active, S.active, S.known
    agent_ttd, agent_found, agent_correct = S.agent_ttd, S.agent_found, S.agent_correct
    agent_n_found, held_at_stop, found_step = S.agent_n_found, S.held_at_stop, S.found_step
    bounds_stale, upper, lower, top_valid = S.bounds_stale, S.upper, S.lower, S.top_valid
    n = w.shape[1] - 1
    A = agent_active.shape[1]
    K = agent_found.shape[2]
    for i in range(n_active):
        r = active[i]
        for a in range(A):
            if not agent_active[r, a]:
                continue
            row = r * A + a
            # The log statistic is log(total / w_absent) (- prior log-odds), so the test
            # compares the running total with w_absent exp(threshold (+ prior log-odds)),
            # renewed only when w_absent moves (rescaling, exclusion, prediction): no log per
            # reading. The thresholds include SPRT.decide's tolerance. log(w_absent) goes
            # into the exponent, so that a threshold beyond exp's range (709) does not
            # overflow while w_absent is small; w_absent = 0 accepts H1.
            if bounds_stale[row]:
                base = math.log(w[row, n]) + (prior_log_odds[row] if likelihood else 0.0)
                upper[row] = math.exp(log_upper + base)
                lower[row] = math.exp(log_lower + base)
                bounds_stale[row] = False
            searching = True
            if total[row] >= upper[row]:
                # The most probable cell: the lowest index tied with the best (the filters'
                # most_probable_cells, inference/ties.py).
                top = 0.0  # written out, as the per-reading code is (see _read)
                for c in range(n):
                    top = max(top, w[row, c])
                bound = top * (1.0 - TIE_RTOL)
                best = 0
                while w[row, best] < bound:
                    best += 1
                count = agent_n_found[r, a]
                agent_found[r, a, count] = best
                hit = False
                for t in range(targets.shape[1]):
                    hit = hit or targets[r, t] == best
                agent_correct[r, a, count] = hit
                found_step[r, a, count] = step
                agent_n_found[r, a] = count + 1
                if count + 1 >= K:
                    searching = False
                else:  # condition on "no target at the recorded cell" and search on
                    w[row, best] = 0.0
                    _recompute(w, offset, total, error, row, n)
                    bounds_stale[row] = True
                    top_valid[row] = False
            elif total[row] <= lower[row]:
                searching = False
            if not searching:
                agent_active[r, a] = False
                agent_ttd[r, a] = step
                held = 0
                for k in range(A):
                    held += known[r, a, k]
                held_at_stop[r, a] = held


@njit(cache=True, error_model="numpy")
def _refilter(P, S, r, j, step):
    """Agent ``j`` of run ``r``'s belief filtered again from its prior over steps 1..``step``:
    at each step the target's motion, then every reading of that step the agent holds, then
    the cells it recorded at that step set to zero (products and zeroing commute within a
    step, so this is the belief it would have had with every reading on time)."""
    w, offset, total, error = S.w, S.offset, S.total, S.error
    known, history_cell, history_value = S.known, S.history_cell, S.history_value
    agent_found, found_step, agent_n_found = S.agent_found, S.found_step, S.agent_n_found
    log_miss, ratio = P.log_miss, P.ratio
    n = w.shape[1] - 1
    A = S.positions.shape[1]
    row = r * A + j
    for c in range(n + 1):
        w[row, c] = S.prior_w[row, c]
    offset[row] = S.prior_offset[row]
    _recompute(w, offset, total, error, row, n)
    for s in range(1, step + 1):
        _predict(w, offset, total, error, P.model_indptr, P.model_indices, P.model_data,
                 S.spare, row, n)
        for k in range(A):
            if known[r, j, k] > s - 1:
                v = 1 if history_value[r, k, s - 1] else 0
                cell = history_cell[r, k, s - 1]
                new, total[row], error[row], renew = _reading(w[row, cell], total[row],
                                                              error[row], ratio[k, v])
                w[row, cell] = new
                offset[row] += log_miss[k, v]
                if renew:
                    _recompute(w, offset, total, error, row, n)
        for f in range(agent_n_found[r, j]):
            if found_step[r, j, f] == s:
                w[row, agent_found[r, j, f]] = 0.0
                _recompute(w, offset, total, error, row, n)
    S.bounds_stale[row] = True
    S.top_valid[row] = False


@njit(cache=True, error_model="numpy")
def _exchange(P, S, rng, n_active, step):
    """One simultaneous round of messages: sender s's log reaches receiver j with its
    probability; each receiver still searching applies what it lacked, reader by reader."""
    coordinates, comms, comms_range = P.coordinates, P.comms, P.comms_range
    log_miss, ratio = P.log_miss, P.ratio
    w, offset, total, error = S.w, S.offset, S.total, S.error
    positions, agent_active, active, known = S.positions, S.agent_active, S.active, S.known
    history_cell, history_value, draws, before = S.history_cell, S.history_value, S.draws, S.before
    values = S.values
    bounds_stale, top_valid, top_w, top_count = S.bounds_stale, S.top_valid, S.top_w, S.top_count
    moving = P.model_moving
    n = w.shape[1] - 1
    A = positions.shape[1]
    for i in range(n_active):
        for s in range(A):
            for j in range(A):
                draws[i, s, j] = rng.random()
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
        for j in range(A):
            if not agent_active[r, j]:
                continue
            row = r * A + j
            if moving:
                # Reading i of a reader was taken at step i + 1: one that arrives late is
                # about an earlier position of the target, so the belief is filtered again
                # from the prior with every reading at its own step.
                late = False
                for k in range(A):
                    late = late or (k != j and before[j, k] < known[r, j, k]
                                    and before[j, k] < step - 1)
                if late:
                    _refilter(P, S, r, j, step)
                    continue
            for k in range(A):
                if k == j:
                    continue
                for index in range(before[j, k], known[r, j, k]):
                    # Reading index of a reader is its reading at step index + 1 (an agent
                    # reads at every step while it searches): this step's is where the
                    # reader stands now, read from the arrays just written rather than its log.
                    # With perfect links every reading arrives in its own step, so the log is
                    # neither read nor kept (see _logs_readings).
                    if index == step - 1:
                        cell = positions[r, k]
                        v = 1 if values[i, k] else 0
                    else:
                        cell = history_cell[r, k, index]
                        v = 1 if history_value[r, k, index] else 0
                    if _read(w, offset, total, error, bounds_stale, top_valid, top_w, top_count,
                             row, cell, log_miss[k, v], ratio[k, v]):
                        _recompute(w, offset, total, error, row, n)


@njit(cache=True, error_model="numpy")
def _compact(S, n_active):
    """Keep the runs with an agent still searching, in order; returns their number."""
    agent_active, active = S.agent_active, S.active
    kept = 0
    for i in range(n_active):
        r = active[i]
        searching = False
        for a in range(agent_active.shape[1]):
            searching = searching or agent_active[r, a]
        if searching:
            active[kept] = r
            kept += 1
    return kept


@njit(cache=True, error_model="numpy")
def advance(P, S, rng, until):
    """Run the block's searches on until step ``until`` (or ``P.max_steps``) or until every run
    has stopped; returns the step reached. ``S`` is updated in place; its history and trace
    must hold ``until`` steps. Each phase runs over every run still searching."""
    A = S.positions.shape[1]
    step = S.clock[0]
    n_active = S.clock[1]
    limit = min(until, P.max_steps)
    while n_active > 0 and step < limit:
        step += 1
        if P.world_moving:  # a moving target steps first (the agents never see where to)
            _targets_step(P, S, rng, n_active)
        if P.model_moving:
            _predict_all(P, S, n_active)
        _strategy_uniforms(P, S, rng, n_active)
        _moves(P, S, n_active)
        if P.cost_weighted:
            _cost_weighted_moves(P, S, n_active)
        _readings(P, S, rng, n_active)
        _own_readings(P, S, n_active, step)
        _tests(P, S, n_active, step)
        if A > 1:
            _exchange(P, S, rng, n_active, step)
        if S.run0_frames.shape[0] > 0:
            record_run_zero(S, step)
        n_active = _compact(S, n_active)
    S.clock[0] = step
    S.clock[1] = n_active
    return step
