"""The independent-cell occupancy map as a search method (docs/concepts/several.md).

Same worlds, streams and :class:`~rocsafe_dbn.simulation.engine.BlockResult` as the sequential
engine; only the belief and the stopping rule differ. The loop below is the reference; where the
search lowers (:func:`occupancy_kernel_inputs`) it runs compiled, with the same records
(:mod:`~rocsafe_dbn.simulation.kernels.occupancy`).

Belief. Each run keeps one :class:`~rocsafe_dbn.inference.BatchOccupancyFilter` row: the
log-odds that each cell is occupied. The prior of cell ``i`` is ``p_present * s_i / max_j s_j``
with ``s`` the configured prior shape, so on a uniform prior every cell is occupied a priori
with probability ``p_present`` (the single-target SPRT's question, "is a target there?", asked
of each cell), and a Gaussian prior lowers the cells far from its mean. With several agents
and perfect communication every reading reaches every agent at once, so the team shares one
map (addition of log-odds commutes: the order of fused readings cannot matter); lossy
communication is not supported by this method and is refused when the scenario is built
(:func:`~rocsafe_dbn.simulation.scenario.build_scenario`, with the other checks this method
needs: a static target, binary detectors).

Stopping rule: a per-cell SPRT. After every step each undecided cell's statistic is compared
with Wald's thresholds ``A = (1 - beta) / alpha`` and ``B = beta / (1 - alpha)``: the cell is
declared occupied when the log statistic is ``>= log A`` and cleared when ``<= log B``; a
decision is final. The search ends when every cell is decided or ``max_targets`` cells are
declared occupied (cells crossing ``log A`` in the same step beyond that bound are taken in
order of their statistic and the rest left undecided). The statistic is

* ``likelihood``: ``log P(e_i | occupied_i) / P(e_i | free_i)`` of cell ``i``'s own readings.
  Given the occupancy states the readings of a cell are i.i.d. Bernoulli, and the interleaving
  with other cells does not change that sequence, so each cell's test is Wald's SPRT and its
  error rates obey Wald's bounds: ``P(declare occupied | free) <= alpha / (1 - beta)``,
  ``P(clear | occupied) <= beta / (1 - alpha)`` (approximately ``alpha``, ``beta`` when the
  overshoot is small), whatever the prior. A search that ends early (``max_targets`` reached,
  ``max_steps``) leaves cells undecided, which only removes errors. Over ``n`` cells the chance
  of any false declaration is at most ``n * alpha / (1 - beta)`` (union bound).
* ``posterior``: the cell's posterior log-odds, i.e. the likelihood statistic plus the prior
  log-odds ``lambda_i``. This is Wald's test with thresholds ``A e^{-lambda_i}`` and
  ``B e^{-lambda_i}``, so the bounds above hold relative to the prior odds
  (``P(occupied | free) <= e^{lambda_i} / A`` approximately), and, under the model, a
  declared-occupied cell is free with posterior probability at most ``1 / (1 + A)``. A cell
  whose prior already lies outside ``(B, A)`` is decided before any reading.

Strategies receive, per run, a belief over cells proportional to the probability that the cell
is occupied and still undecided, with ``absent`` weighted by the probability that every
undecided cell is free, normalised to sum to one: decided cells are never worth a look.
"""

from __future__ import annotations

import numpy as np

from rocsafe_dbn.choices import CommsModel
from rocsafe_dbn.inference import BatchOccupancyFilter
from rocsafe_dbn.models.builders import PriorShape
from rocsafe_dbn.models.cpds import BinarySensorCPD
from rocsafe_dbn.simulation.engine import (
    BELIEF_FREE,
    SNAPSHOT_STEPS,
    TRACE_RUNS,
    BlockResult,
    agent_priors,
    block_rngs,
    draw_starts,
)
from rocsafe_dbn.simulation.scenario_types import PriorSettings, Scenario, SearchModels
from rocsafe_dbn.simulation.team import Team
from rocsafe_dbn.simulation.world import WorldRuns
from rocsafe_dbn.sprt import SPRT, Statistic
from rocsafe_dbn.strategies import Strategy

UNDECIDED, OCCUPIED, CLEARED = 0, 1, 2


def occupancy_priors(prior: PriorSettings, models: SearchModels, targets: np.ndarray) -> np.ndarray:
    """``(R, n)`` prior occupancy of each cell: ``p_present * s_i / max_j s_j`` (module docstring)."""
    n = models.grid.n_cells
    if prior.shape is PriorShape.UNIFORM:
        return np.full((len(targets), n), prior.p_present)
    shape = agent_priors(prior, models, targets)[:: len(models.agents), :n]
    return prior.p_present * shape / shape.max(axis=1, keepdims=True)


def strategy_belief(p_occupied: np.ndarray, decided: np.ndarray) -> np.ndarray:
    """``(R, n+1)`` the belief handed to strategies (module docstring), rows summing to one."""
    open_ = decided == UNDECIDED
    cells = np.where(open_, p_occupied, 0.0)
    with np.errstate(divide="ignore"):
        log_free = np.where(open_, np.log1p(-p_occupied), 0.0).sum(axis=1)
    weights = np.concatenate([cells, np.exp(log_free)[:, None]], axis=1)
    return weights / weights.sum(axis=1, keepdims=True)


def run_occupancy_block(scenario: Scenario, team: Team, block: int, runs: int,
                        stream: tuple[int, ...] = (), compiled: bool = True) -> BlockResult:
    """Simulate ``runs`` occupancy-map searches of ``team`` (block ``block`` of ``scenario``);
    see the module.

    Where :func:`occupancy_kernel_inputs` lowers the search (and ``compiled``), the block runs
    on the compiled kernel (:mod:`~rocsafe_dbn.simulation.kernels.occupancy`), which gives
    the records of the vectorised loop below, its reference (integers exactly, floats to
    rounding).
    """
    A = team.size
    models = scenario.models_of(team)
    grid = models.grid
    n, K = grid.n_cells, scenario.target_limit
    sprt = scenario.sprt
    world_rng, rng = block_rngs(scenario.run.seed, stream, block, team.label)
    positions = draw_starts(team, runs, n, world_rng)
    world = WorldRuns(models.world, positions, world_rng, sampler=models.world_sampler)
    targets = world.targets()
    sensors = models.agent_sensors()  # binary detectors (checked when the scenario was built)
    model_fpr = np.array([s.fpr for s in sensors if s is not None])
    model_fnr = np.array([s.fnr for s in sensors if s is not None])

    filt = BatchOccupancyFilter(occupancy_priors(scenario.prior, models, targets))
    groups = [(scenario.strategies[s], agents) for s, agents in team.groups()]
    memories = [s.initial_memory(positions[:, agents], rng) for s, agents in groups]
    needs_belief = any(s not in BELIEF_FREE for s in team.strategies)

    decided = np.zeros((runs, n), dtype=np.int8)
    found = np.full((runs, K), -1, dtype=np.int64)
    n_found = np.zeros(runs, dtype=np.int64)
    active = np.ones(runs, dtype=bool)
    ttd = np.zeros(runs, dtype=np.int64)
    distance = np.zeros((runs, A))
    n_read = np.zeros((runs, A), dtype=np.int64)
    trace_rows = min(TRACE_RUNS, runs)
    trace: list[np.ndarray] = []
    snapshots = np.full((len(SNAPSHOT_STEPS), n + 1), np.nan)

    step = 0
    _decide(sprt, filt, np.arange(runs), decided, found, n_found, active, ttd, step, K)
    lowered = occupancy_kernel_inputs(models, team) if compiled else None
    if lowered is not None:
        return _kernel_occupancy_block(scenario, models, groups, memories, filt, block, targets,
                                       positions, decided, found, n_found, active, rng, *lowered)
    while active.any() and step < scenario.run.max_steps:
        step += 1
        act = np.flatnonzero(active)
        if needs_belief:
            belief = np.repeat(strategy_belief(filt.p_occupied[act], decided[act])[:, None], A, axis=1)
        else:
            belief = np.broadcast_to(np.zeros(()), (len(act), A, n + 1))
        moves = positions[act].copy()
        for g, (strategy, agents) in enumerate(groups):
            chosen, memories[g][act] = strategy.select(
                belief[:, agents], positions[act][:, agents], memories[g][act], rng)
            moves[:, agents] = chosen
        distance[act] += grid.distance(positions[act], moves)
        positions[act] = moves

        # The world answers (the agents never see ``targets``); every agent of an active run reads.
        values = world.readings(world.step(act, moves, rng))
        n_read[act] += 1
        filt.update(np.repeat(act, A), moves.ravel(), values.ravel(),
                    np.tile(model_fpr, len(act)), np.tile(model_fnr, len(act)))
        _decide(sprt, filt, act, decided, found, n_found, active, ttd, step, K)

        if block == 0:
            rows = np.arange(trace_rows)
            # P(some cell occupied) = 1 - prod_i (1 - p_i); log(1 - p_i) = -log(1 + e^{logodds_i}).
            some = -np.expm1(-np.logaddexp(0.0, filt.logodds[rows]).sum(axis=1))
            trace.append(np.where(active[rows] | (ttd[rows] == step), some, np.nan))
            if step in SNAPSHOT_STEPS and (active[0] or ttd[0] == step):
                snapshots[SNAPSHOT_STEPS.index(step)] = strategy_belief(
                    filt.p_occupied[:1], decided[:1])[0]

    truncated = active.copy()
    ttd[active] = step
    return BlockResult(
        block=block,
        ttd=ttd,
        found=found,
        n_found=n_found,
        correct=(found[:, :, None] == targets[:, None, :]).any(axis=2) & (found >= 0),
        targets=targets,
        distance=distance.sum(axis=1),
        agent_ttd=np.repeat(ttd[:, None], A, axis=1),
        agent_found=np.repeat(found[:, None, :], A, axis=1),
        agent_n_found=np.repeat(n_found[:, None], A, axis=1),
        truncated=truncated,
        readings=n_read.sum(axis=1),
        trace=np.array(trace) if trace else np.zeros((0, trace_rows)),
        snapshots=snapshots,
    )


def _decide(sprt: SPRT, filt: BatchOccupancyFilter, rows: np.ndarray, decided: np.ndarray,
            found: np.ndarray, n_found: np.ndarray, active: np.ndarray, ttd: np.ndarray,
            step: int, K: int) -> None:
    """The per-cell SPRT on runs ``rows``; ends the runs that are done (module docstring)."""
    if rows.size == 0:
        return
    statistic = (filt.logodds[rows] if sprt.statistic is Statistic.POSTERIOR
                 else filt.log_likelihood_ratio[rows])
    open_ = decided[rows] == UNDECIDED
    # SPRT.decide's stopping points (lattice statistics hit the thresholds exactly).
    decided[rows] = np.where(open_ & (statistic <= sprt.stop_lower), CLEARED, decided[rows])
    crossing = open_ & (statistic >= sprt.stop_upper)
    count = crossing.sum(axis=1)
    if count.any():
        order = np.argsort(np.where(crossing, -statistic, np.inf), axis=1, kind="stable")
        base = n_found[rows].copy()
        for j in range(min(K, int(count.max()))):
            take = (j < count) & (base + j < K)
            r, cells = rows[take], order[take, j]
            found[r, base[take] + j] = cells
            decided[r, cells] = OCCUPIED
            n_found[r] += 1
    done = (n_found[rows] >= K) | (decided[rows] != UNDECIDED).all(axis=1)
    active[rows[done]] = False
    ttd[rows[done]] = step


def occupancy_kernel_inputs(models: SearchModels,
                            team: Team) -> tuple[np.ndarray, np.ndarray | None] | None:
    """What the compiled occupancy search needs, if it can run ``team``'s searches: the world's
    reading order and, for a radiation sensor, its table ``P(1 | cell, target)``; else None.

    The world must be the sequential kernel's (the built-in static world, or radiation
    readings of one target; the strategies compiled), and the agents' detectors' rates
    strictly inside (0, 1) (the kernel adds their log-odds terms).
    """
    from rocsafe_dbn.simulation.engine import _team_kernel_readings, _world_p_one

    reading_order = _team_kernel_readings(models, team)
    if reading_order is None:
        return None
    rates = [(s.fpr, s.fnr) for s in models.agent_sensors() if s is not None]
    if len(rates) != team.size or not all(0 < r < 1 for pair in rates for r in pair):
        return None
    world_p_one = _world_p_one(models)
    assert models.world.hypothesis is not None
    if world_p_one is not None and len(models.world.hypothesis.variables) > 1:
        return None
    return reading_order, world_p_one


def _kernel_occupancy_block(scenario: Scenario, models: SearchModels,
                            groups: list[tuple[Strategy, np.ndarray]], memories: list[np.ndarray],
                            filt: BatchOccupancyFilter, block: int, targets: np.ndarray,
                            positions: np.ndarray, decided: np.ndarray, found: np.ndarray,
                            n_found: np.ndarray, active: np.ndarray, rng: np.random.Generator,
                            reading_order: np.ndarray,
                            world_p_one: np.ndarray | None) -> BlockResult:
    """run_occupancy_block's loop on the compiled kernel, from the state after step 0."""
    from rocsafe_dbn.inference import BatchStaticTargetFilter
    from rocsafe_dbn.inference.occupancy import reading_log_odds
    from rocsafe_dbn.simulation import kernels  # numba: import when used
    from rocsafe_dbn.simulation.kernels import occupancy as compiled

    runs, A = positions.shape
    n, K = models.grid.n_cells, scenario.target_limit
    sensors = [s for s in models.agent_sensors() if s is not None]
    rates = np.array([(s.fpr, s.fnr) for s in sensors])
    true_rates = np.array([(s.fpr, s.fnr) if isinstance(s, BinarySensorCPD) else (0.0, 0.0)
                           for s in models.world_sensors()])  # binary or radiation (checked)
    record = block == 0
    trace_rows = min(TRACE_RUNS, runs)
    # The sequential kernel's lowering gives the strategies' tables, the rates and the
    # reading order; its filter arrays hold the strategies' scores here (State.w).
    scores = BatchStaticTargetFilter(np.full((runs * A, n + 1), 1.0 / (n + 1)))
    plan, state = kernels.lower(
        scores, np.zeros(runs * A), targets, positions, groups, memories, models.grid, rates,
        true_rates, reading_order, scenario.sprt, K, scenario.run.max_steps, CommsModel.PERFECT,
        0.0, trace_rows if record else 0, SNAPSHOT_STEPS if record else (), None, None,
        world_p_one)
    state.agent_found[:] = found[:, None, :]
    state.agent_n_found[:] = n_found[:, None]
    state.agent_active[:] = active[:, None]
    still = np.flatnonzero(active)
    state.active[: len(still)] = still
    state.clock[1] = len(still)
    scored = any(s.name not in BELIEF_FREE for s, _ in groups)
    if scored:
        compiled.initial_scores(state.w, filt.logodds, decided)
    terms = reading_log_odds(np.tile([False, True], A), np.repeat(rates[:, 0], 2),
                             np.repeat(rates[:, 1], 2)).reshape(A, 2)
    occ = compiled.Occupancy(
        logodds=np.ascontiguousarray(filt.logodds), cell_prior=np.ascontiguousarray(
            np.broadcast_to(filt.cell_prior_log_odds, (runs, n))),
        decided=decided, undecided=(decided == UNDECIDED).sum(axis=1).astype(np.int64),
        terms=np.ascontiguousarray(terms), scored=scored,
        crossing=np.zeros(A, dtype=np.int64))
    out = compiled.run_occupancy_search(plan, state, occ, rng)
    found, n_found, ttd = out.agent_found[:, 0], out.agent_n_found[:, 0], out.agent_ttd[:, 0]
    return BlockResult(
        block=block,
        ttd=ttd,
        found=found,
        n_found=n_found,
        correct=(found[:, :, None] == targets[:, None, :]).any(axis=2) & (found >= 0),
        targets=targets,
        distance=out.distance.sum(axis=1),
        agent_ttd=out.agent_ttd,
        agent_found=out.agent_found,
        agent_n_found=out.agent_n_found,
        truncated=kernels.truncated(out),
        readings=out.n_read.sum(axis=1),
        trace=out.trace if record else np.zeros((0, trace_rows)),
        snapshots=out.snapshots if record else np.full((len(SNAPSHOT_STEPS), n + 1), np.nan),
    )
