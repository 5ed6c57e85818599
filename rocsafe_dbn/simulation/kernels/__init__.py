"""The compiled search kernel: a block's search lowered once to arrays, then run by numba.

Layout (docs/performance.md):

- :mod:`~rocsafe_dbn.simulation.kernels.loop` holds the one compiled loop,
  :func:`~rocsafe_dbn.simulation.kernels.loop.advance`, for a team of any size, on two records:
  the block's :class:`~rocsafe_dbn.simulation.kernels.loop.Plan` (read only) and its
  :class:`~rocsafe_dbn.simulation.kernels.loop.State` (updated in place);
- this module lowers the engine's objects (a
  :class:`~rocsafe_dbn.inference.BatchStaticTargetFilter`, the strategies, the sensors' rates, the
  SPRT, a moving target's sparse transition) to those records, checks every index the kernel
  will read (:func:`check_plan`; numba does not check bounds), and drives the loop chunk by
  chunk, returning to Python between chunks so that a signal (Ctrl-C) is raised promptly.

The engine decides what reaches the kernel (:func:`~rocsafe_dbn.simulation.engine.run_block`);
the vectorised loop there is the kernel's reference.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rocsafe_dbn.choices import CommsModel
from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.inference.static_target import check_open_rates, reading_log_terms
from rocsafe_dbn.models.cpds import BinarySensorCPD, TransitionCPD
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.simulation.kernels.loop import (
    COST_WEIGHTED,
    EPSILON_GREEDY,
    INVERSE_DISTANCE,
    PERFECT,
    RANDOM,
    SACCADIC,
    SWEEP,
    Plan,
    State,
    advance,
)
from rocsafe_dbn.sprt import SPRT, Statistic
from rocsafe_dbn.strategies import Strategy, StrategyName
from rocsafe_dbn.strategies.cost import CostWeightedStrategy
from rocsafe_dbn.strategies.greedy import (
    EpsilonGreedyStrategy,
    SaccadicStrategy,
    pairwise_distances,
)
from rocsafe_dbn.strategies.sweep import SweepStrategy
from rocsafe_dbn.strategies.ties import CandidateTable

if TYPE_CHECKING:
    import scipy.sparse

__all__ = [
    "STRATEGY_CODES",
    "KernelInputError",
    "Plan",
    "State",
    "check_plan",
    "run_search",
]

STRATEGY_CODES = {
    StrategyName.RANDOM: RANDOM,
    StrategyName.SWEEP: SWEEP,
    StrategyName.EPSILON_GREEDY: EPSILON_GREEDY,
    StrategyName.SACCADIC: SACCADIC,
    StrategyName.COST_WEIGHTED: COST_WEIGHTED,
}
# Work (agent-cell visits) per chunk between returns to Python: a chunk takes well under a
# second, so Ctrl-C is answered promptly, and a block takes few calls.
CHUNK_WORK = 20_000_000


class KernelInputError(ValueError):
    """A lowered input the kernel would read out of bounds (a bug or a bad model file)."""


@dataclass(frozen=True)
class Motion:
    """A target's transition lowered to sparse arrays: ``matrix`` ``(n+1, n+1)``
    column-stochastic (column ``j`` the law of the next state from ``j``, ``absent`` last)."""

    matrix: scipy.sparse.sparray | np.ndarray

    def model_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSR rows: ``b'(i) = sum_k data[k] b(indices[k])`` for ``k`` in row ``i``."""
        import scipy.sparse  # a moving target only: a static search loads no scipy

        csr = scipy.sparse.csr_array(self.matrix)
        csr.eliminate_zeros()
        return _ints(csr.indptr), _ints(csr.indices), _floats(csr.data)

    def world_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSC columns with cumulative probabilities, to draw the next state from ``j``."""
        import scipy.sparse

        csc = scipy.sparse.csc_array(self.matrix)
        csc.eliminate_zeros()
        csc.sort_indices()
        data = _floats(csc.data)
        for j in range(csc.shape[1]):
            lo, hi = csc.indptr[j], csc.indptr[j + 1]
            data[lo:hi] = np.cumsum(data[lo:hi])
        return _ints(csc.indptr), _ints(csc.indices), data


def _ints(a: object) -> np.ndarray:
    # Writable C-contiguous copies of fixed dtypes: numba compiles one specialisation per
    # argument type (read-only arrays are a type of their own), so every search shares one.
    return np.array(a, dtype=np.int64, order="C")


def _floats(a: object) -> np.ndarray:
    return np.array(a, dtype=np.float64, order="C")


def _table(t: CandidateTable | None, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    if t is None:
        none = np.zeros((n, 0), dtype=np.int64)
        return none, np.zeros(n, dtype=np.int64), none.copy(), 1
    return _ints(t.cells), _ints(t.counts), _ints(t.shell_end), int(t.max_shell)


def lower(filt: BatchStaticTargetFilter, prior_log_odds: np.ndarray, targets: np.ndarray,
          positions: np.ndarray, groups: list[tuple[Strategy, np.ndarray]],
          memories: list[np.ndarray], grid: Grid, model_rates: np.ndarray,
          true_rates: np.ndarray, reading_order: np.ndarray, sprt: SPRT, max_targets: int,
          max_steps: int, comms: CommsModel, comms_range: float, trace_rows: int,
          snapshot_steps: tuple[int, ...], model_motion: Motion | None = None,
          world_motion: Motion | None = None,
          world_p_one: np.ndarray | None = None) -> tuple[Plan, State]:
    """A block's :class:`Plan` and initial :class:`State` (see :func:`run_search`).

    ``world_p_one`` ``(A, n, n+1)``, if given, is each drone's ``P(reading 1 | its cell, the
    target's state)`` (one target; ``true_rates`` are then unused): a radiation sensor's world.
    """
    n = grid.n_cells
    runs, A = positions.shape
    model_rates, true_rates = np.asarray(model_rates, float), np.asarray(true_rates, float)
    check_open_rates(model_rates[:, 0], model_rates[:, 1])
    agent_code = np.zeros(A, dtype=np.int64)
    memory = np.zeros((runs, A), dtype=np.int64)
    group_agents = _ints(np.concatenate([agents for _, agents in groups]))
    group_start = _ints(np.cumsum([0] + [len(agents) for _, agents in groups]))
    near = everything = None
    cycle = np.zeros(1, dtype=np.int64)
    epsilon = 0.0
    inverse_costs = np.ones((1, 1))
    for (strategy, agents), start in zip(groups, memories, strict=True):
        agent_code[agents] = STRATEGY_CODES[strategy.name]
        if isinstance(strategy, SweepStrategy):
            cycle = _ints(strategy.cycle)
            memory[:, agents] = start[:, :, 0]
        elif isinstance(strategy, EpsilonGreedyStrategy):
            near, epsilon = strategy.candidates, float(strategy.epsilon)
        elif isinstance(strategy, (SaccadicStrategy, CostWeightedStrategy)):
            # Both list every cell from every origin, nearest first: one table serves both.
            everything = strategy.candidates
        if isinstance(strategy, CostWeightedStrategy):
            costs = strategy.look_cost + strategy.travel_cost * pairwise_distances(grid)
            inverse_costs = 1.0 / costs
    near_cells, near_count, near_shell_end, near_max_shell = _table(near, n)
    all_cells, all_count, all_shell_end, all_max_shell = _table(everything, n)
    log_miss, delta = reading_log_terms(model_rates[:, 0], model_rates[:, 1])  # (A, 2)
    no_motion = (np.zeros(n + 2, dtype=np.int64), np.zeros(1, dtype=np.int64), np.zeros(1))
    model_sparse = model_motion.model_arrays() if model_motion is not None else no_motion
    world_sparse = world_motion.world_arrays() if world_motion is not None else no_motion
    plan = Plan(
        coordinates=_floats(grid.coordinates), agent_code=agent_code,
        group_code=_ints([STRATEGY_CODES[s.name] for s, _ in groups]),
        group_start=group_start, group_agents=group_agents, cycle=cycle,
        near_cells=near_cells, near_count=near_count, near_shell_end=near_shell_end,
        near_max_shell=near_max_shell, all_cells=all_cells, all_count=all_count,
        all_shell_end=all_shell_end, all_max_shell=all_max_shell, epsilon=epsilon,
        cost_weighted=bool((agent_code == COST_WEIGHTED).any()),
        inverse_costs=_floats(inverse_costs), true_fpr=_floats(true_rates[:, 0]),
        true_fnr=_floats(true_rates[:, 1]), reading_order=_ints(reading_order),
        log_miss=_floats(log_miss), ratio=_floats(np.exp(delta)),
        prior_log_odds=_floats(prior_log_odds),
        likelihood=sprt.statistic is Statistic.LIKELIHOOD,
        log_upper=float(sprt.stop_upper), log_lower=float(sprt.stop_lower),
        max_steps=int(max_steps), comms=PERFECT if comms is CommsModel.PERFECT else INVERSE_DISTANCE,
        comms_range=float(comms_range), trace_rows=int(trace_rows),
        snapshot_steps=_ints(snapshot_steps).reshape(-1),
        model_moving=model_motion is not None, model_indptr=model_sparse[0],
        model_indices=model_sparse[1], model_data=model_sparse[2],
        world_moving=world_motion is not None, world_indptr=world_sparse[0],
        world_indices=world_sparse[1], world_data=world_sparse[2],
        world_table=world_p_one is not None,
        world_p_one=_floats(np.zeros((A, 1, 1)) if world_p_one is None else world_p_one))
    w, offset, total, error = filt.state_arrays()
    _to_linear(w, offset, total, error)
    K = int(max_targets)
    rows = runs * A
    state = State(
        w=w, offset=offset, total=total, error=error, targets=_ints(targets),
        positions=_ints(positions), memory=memory,
        agent_active=np.ones((runs, A), dtype=np.bool_),
        agent_ttd=np.zeros((runs, A), dtype=np.int64),
        agent_found=np.full((runs, A, K), -1, dtype=np.int64),
        agent_correct=np.zeros((runs, A, K), dtype=np.bool_),
        agent_n_found=np.zeros((runs, A), dtype=np.int64), distance=np.zeros((runs, A)),
        n_read=np.zeros((runs, A), dtype=np.int64),
        known=np.zeros((runs, A, A), dtype=np.int64),
        held_at_stop=np.zeros((runs, A), dtype=np.int64),
        history_cell=np.zeros((runs, A, 0), dtype=np.int64),
        history_value=np.zeros((runs, A, 0), dtype=np.bool_),
        active=np.arange(runs, dtype=np.int64), clock=np.array([0, runs], dtype=np.int64),
        u_explore=np.zeros((runs, A)), u_uniform=np.zeros((runs, A)),
        u_choice=np.zeros((runs, A)), values=np.zeros((runs, A), dtype=np.bool_),
        draws=np.zeros((runs, A, A)), before=np.zeros((A, A), dtype=np.int64),
        scores=np.zeros((1, n + 1)), spare=np.zeros(n + 1),
        bounds_stale=np.ones(rows, dtype=np.bool_), upper=np.zeros(rows), lower=np.zeros(rows),
        top_valid=np.zeros(rows, dtype=np.bool_), top_w=np.zeros(rows),
        top_count=np.zeros(rows, dtype=np.int64),
        trace=np.full((0, int(trace_rows)), np.nan),
        snapshots=np.full((len(snapshot_steps), n + 1), np.nan),
        found_step=np.zeros((runs, A, K), dtype=np.int64),
        # The prior is kept only where a late reading makes an agent filter again (loop._refilter).
        prior_w=w.copy() if _refilters(plan) else np.zeros((0, n + 1)),
        prior_offset=offset.copy() if _refilters(plan) else np.zeros(0))
    return plan, state


def _refilters(plan: Plan) -> bool:
    """Whether the kernel may filter a belief again from its prior (:func:`loop._refilter`): a
    moving target, several agents, links that can deliver a reading after its step."""
    return plan.model_moving and plan.agent_code.shape[0] > 1 and plan.comms != PERFECT


def _to_linear(w: np.ndarray, offset: np.ndarray, total: np.ndarray, error: np.ndarray) -> None:
    """The filter's log rows in the kernel's linear form, in place: ``w_i`` the belief's
    weights over the best cell's (``b_i = w_i exp(offset)``), ``total`` their sum over the
    cells (a reading is then one product, a prediction a sparse product: no exponential)."""
    top = w[:, :-1].max(axis=1)
    top = np.where(np.isfinite(top), top, 0.0)
    w -= top[:, None]
    np.exp(w, out=w)
    offset += top
    total[:] = w[:, :-1].sum(axis=1)
    error[:] = 0.0


def _to_log(w: np.ndarray) -> None:
    """The inverse of :func:`_to_linear` on the weights (the offset is shared), in place."""
    with np.errstate(divide="ignore"):
        np.log(w, out=w)


def _fail(name: str, what: str) -> None:
    raise KernelInputError(f"compiled search: {name} {what}")


def _within(name: str, a: np.ndarray, low: int, high: int) -> None:
    """Every entry of ``a`` in ``[low, high)``."""
    if a.size and (a.min() < low or a.max() >= high):
        _fail(name, f"holds {int(a.min())}..{int(a.max())}, outside {low}..{high - 1}")


def _check_table(name: str, cells: np.ndarray, count: np.ndarray, shell_end: np.ndarray,
                 n: int, needed: bool) -> None:
    if cells.shape[0] != n or shell_end.shape != cells.shape or count.shape != (n,):
        _fail(name, f"has shapes {cells.shape}, {count.shape}, {shell_end.shape} for {n} cells")
    _within(f"{name} counts", count, 0, cells.shape[1] + 1)
    if needed and (count < 1).any():
        _fail(name, "lists no candidate for some cell")
    used = np.arange(cells.shape[1])[None, :] < count[:, None]
    _within(f"{name} cells", cells[used], 0, n)
    _within(f"{name} shell ends", shell_end[used], 0, cells.shape[1])


def _check_sparse(name: str, indptr: np.ndarray, indices: np.ndarray, n: int) -> None:
    if indptr.shape != (n + 2,) or indptr[0] != 0 or (np.diff(indptr) < 0).any():
        _fail(name, f"is not a sparse ({n + 1}, {n + 1}) transition")
    if indptr[-1] > indices.shape[0]:
        _fail(name, f"lists {int(indptr[-1])} entries, holds {indices.shape[0]}")
    _within(f"{name} states", indices[: indptr[-1]], 0, n + 1)


def check_plan(plan: Plan, state: State) -> None:
    """Check every index and shape the kernel reads without bounds checks.

    Raises :class:`KernelInputError` naming the first bad input (a grid whose coordinates do
    not match the beliefs' cells, a start or target outside the grid, a candidate table or a
    transition listing a cell that does not exist, ...).
    """
    rows, width = state.w.shape
    n = width - 1
    runs, A = state.positions.shape
    if n < 1:
        _fail("beliefs", f"have {width} states; a search needs at least one cell and 'absent'")
    if plan.coordinates.shape != (n, 2):
        _fail("grid", f"has {plan.coordinates.shape[0]} cell coordinates for a {n}-cell model")
    if rows != runs * A:
        _fail("beliefs", f"have {rows} rows for {runs} runs of {A} agents")
    for name in ("offset", "total", "error"):
        if getattr(state, name).shape != (rows,):
            _fail(name, f"has shape {getattr(state, name).shape}, not ({rows},)")
    if plan.prior_log_odds.shape != (rows,):
        _fail("prior_log_odds", f"has shape {plan.prior_log_odds.shape}, not ({rows},)")
    _within("start cells", state.positions, 0, n)
    if state.targets.shape[0] != runs:
        _fail("targets", f"have {state.targets.shape[0]} rows for {runs} runs")
    _within("target cells", state.targets, -1, n)
    if state.agent_found.shape[2] < 1:
        _fail("max_targets", "is below 1")
    _within("strategy codes", plan.agent_code, 0, len(STRATEGY_CODES))
    if plan.agent_code.shape != (A,) or not np.array_equal(np.sort(plan.group_agents), np.arange(A)):
        _fail("groups", f"do not cover the {A} agents once each")
    if (plan.group_start.shape != (plan.group_code.shape[0] + 1,) or plan.group_start[0] != 0
            or plan.group_start[-1] != A or (np.diff(plan.group_start) < 0).any()):
        _fail("groups", "have inconsistent bounds")
    for name in ("true_fpr", "true_fnr"):
        if getattr(plan, name).shape != (A,):
            _fail(name, f"has shape {getattr(plan, name).shape}, not ({A},)")
    for name in ("log_miss", "ratio"):
        if getattr(plan, name).shape != (A, 2):
            _fail(name, f"has shape {getattr(plan, name).shape}, not ({A}, 2)")
    if not np.array_equal(np.sort(plan.reading_order), np.arange(A)):
        _fail("reading_order", f"is not an order of the {A} agents")
    codes = set(plan.agent_code.tolist())
    if SWEEP in codes:
        if plan.cycle.shape[0] < 1:
            _fail("sweep path", "is empty")
        _within("sweep path", plan.cycle, 0, n)
        _within("sweep memory", state.memory, 0, np.iinfo(np.int64).max)
    _check_table("epsilon-greedy candidates", plan.near_cells, plan.near_count,
                 plan.near_shell_end, n, needed=False)
    _check_table("candidates", plan.all_cells, plan.all_count, plan.all_shell_end, n,
                 needed=bool(codes & {SACCADIC, COST_WEIGHTED}))
    if COST_WEIGHTED in codes and plan.inverse_costs.shape != (n, n):
        _fail("travel costs", f"have shape {plan.inverse_costs.shape}, not ({n}, {n})")
    if plan.model_moving:
        _check_sparse("agents' target transition", plan.model_indptr, plan.model_indices, n)
    if plan.world_moving:
        _check_sparse("world's target transition", plan.world_indptr, plan.world_indices, n)
        if (np.diff(plan.world_indptr) < 1).any():
            _fail("world's target transition", "has a state with no next state")
    if plan.world_table:
        if plan.world_p_one.shape != (A, n, n + 1):
            _fail("world's reading table", f"has shape {plan.world_p_one.shape}, not ({A}, {n}, {n + 1})")
        if state.targets.shape[1] > 1:
            _fail("world's reading table", f"is for one target, the world has {state.targets.shape[1]}")
    if state.snapshots.shape != (plan.snapshot_steps.shape[0], n + 1):
        _fail("snapshots", f"have shape {state.snapshots.shape}")
    prior_rows = state.w.shape[0] if _refilters(plan) else 0
    if (state.prior_w.shape != (prior_rows, width) or state.prior_offset.shape != (prior_rows,)
            or state.found_step.shape != state.agent_found.shape):
        _fail("re-filter state", "does not match the beliefs")
    if plan.trace_rows > runs or state.trace.shape[1] != plan.trace_rows:
        _fail("trace", f"records {plan.trace_rows} rows of {runs} runs")
    if state.run0_frames.shape[0] and (
            state.run0_frames.shape[1] != n + 1 or state.run0_last.shape != (n + 1,)
            or state.run0_frame_steps.shape != state.run0_frames.shape[:1]
            or state.run0_cells.shape[1] != A or state.run0_readings.shape[1] != A
            or state.run0_status.shape != (4,) or state.run0_max.shape != (1,)):
        _fail("run 0's trace", "does not match the block")


def _grown(a: np.ndarray, axis: int, size: int, fill: object) -> np.ndarray:
    if a.shape[axis] >= size:
        return a
    shape = list(a.shape)
    shape[axis] = max(size, 2 * a.shape[axis], 64)
    out = np.full(shape, fill, dtype=a.dtype)
    out[(slice(None),) * axis + (slice(0, a.shape[axis]),)] = a
    return out


@contextmanager
def _interrupts_between_chunks() -> Iterator[Callable[[], bool]]:
    """While the kernel runs, Ctrl-C is only noted; the driver raises KeyboardInterrupt
    between chunks, in plain Python. Raised while numba's dispatcher types a call's
    arguments (Python code), it had escaped as ``SystemError: ... returned a result with an
    exception set``. Only the main thread's default handler is replaced."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield lambda: False
        return
    noted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: noted.append(signum))
    try:
        yield lambda: bool(noted)
    finally:
        signal.signal(signal.SIGINT, previous)
    if noted:  # a Ctrl-C during the last chunk: raised now, not lost with the handler
        raise KeyboardInterrupt


def run_search(plan: Plan, state: State, rng: np.random.Generator,
               on_chunk: Callable[[State], None] | None = None) -> State:
    """Run a lowered block to its end, chunk by chunk; returns the final :class:`State`
    (the filter's arrays are updated in place).

    Between chunks control returns to Python, where a Ctrl-C noted meanwhile is raised as
    KeyboardInterrupt; ``on_chunk``, if given, is called with the state after each chunk
    (its belief rows linear, ``b_i = w_i exp(offset)``). The filter's arrays are back in log
    space when this returns or raises. Raises :class:`KernelInputError` before the kernel runs if an input is out of bounds.
    """
    try:
        state = _run_chunks(plan, state, rng, on_chunk)
    finally:  # the filter's arrays back in log space, also after an error or a Ctrl-C
        _to_log(state.w)
    return state._replace(trace=state.trace[: state.clock[0]])


def _run_chunks(plan: Plan, state: State, rng: np.random.Generator,
                on_chunk: Callable[[State], None] | None) -> State:
    """:func:`run_search`'s loop over chunks, on the kernel's linear rows."""
    check_plan(plan, state)
    A = state.positions.shape[1]
    n = state.w.shape[1] - 1
    heavy = plan.model_moving or COST_WEIGHTED in plan.agent_code
    logs = A > 1 and plan.comms != PERFECT  # loop._logs_readings
    per_step = A * (n + 1 if heavy else 16)
    with _interrupts_between_chunks() as interrupted:
        while state.clock[1] > 0 and state.clock[0] < plan.max_steps:
            step = int(state.clock[0])
            chunk = int(max(8, min(4096, CHUNK_WORK // max(1, int(state.clock[1]) * per_step))))
            until = min(step + chunk, plan.max_steps)
            state = state._replace(trace=_grown(state.trace, 0, until, np.nan))
            if state.run0_frames.shape[0]:  # run 0's trace (kernels/trace.py)
                state = state._replace(run0_cells=_grown(state.run0_cells, 0, until, -1),
                                       run0_readings=_grown(state.run0_readings, 0, until, -1))
            if logs:
                state = state._replace(history_cell=_grown(state.history_cell, 2, until, 0),
                                       history_value=_grown(state.history_value, 2, until, False))
            advance(plan, state, rng, until)
            if interrupted():
                raise KeyboardInterrupt
            if on_chunk is not None:
                on_chunk(state)
    # Runs stopped by max_steps undecided.
    left = state.active[: state.clock[1]]
    searching = state.agent_active[left]
    state.agent_ttd[left] = np.where(searching, state.clock[0], state.agent_ttd[left])
    state.held_at_stop[left] = np.where(searching, state.known[left].sum(axis=2),
                                        state.held_at_stop[left])
    return state


def truncated(state: State) -> np.ndarray:
    """``(R,)`` runs stopped by ``max_steps`` with an agent still searching."""
    out = np.zeros(state.positions.shape[0], dtype=bool)
    out[state.active[: state.clock[1]]] = True
    return out


def target_motion(model: TwoTBN) -> Motion | None:
    """The sparse transition of ``model``'s one moving target variable, or None if it has no
    single target moving by a :class:`~rocsafe_dbn.models.cpds.TransitionCPD` (several world
    targets must share one matrix)."""
    if model.hypothesis is None:
        return None
    cpds = [model.transition_cpd(t) for t in model.hypothesis.variables]
    moving = [c for c in cpds if isinstance(c, TransitionCPD)]
    if not cpds or len(moving) != len(cpds):
        return None
    first = moving[0].matrix
    if any((c.matrix != first).nnz for c in moving[1:]):
        return None
    return Motion(first)


def moving_agent_sensors(model: TwoTBN) -> BinarySensorCPD | None:
    """The agent model's binary detector if the kernel can filter ``model``: one target
    moving by a sparse transition, ``absent`` last, the agent's position known (the target the
    only unknown), its reading a binary detector of the target; else None."""
    from rocsafe_dbn.inference.lowering import LoweredModel

    hypothesis, layout = model.hypothesis, model.layout
    if (hypothesis is None or layout is None or len(hypothesis.variables) != 1
            or len(layout.readings) != 1 or target_motion(model) is None):
        return None
    target = hypothesis.variables[0]
    if (LoweredModel(model).tracked != (target,)
            or hypothesis.absent != model.variable(target).cardinality - 1):
        return None
    sensor = model.transition_cpd(layout.readings[0])
    if not isinstance(sensor, BinarySensorCPD) or sensor.targets != (target,):
        return None
    return sensor
