"""The Monte Carlo engine: many independent searches advanced at once.

One *block* of ``R`` runs is the unit of randomness: its world (start cells, then slice 0 of
the world model) and its search (moves, the world's later slices, message losses) come from
two streams derived with :class:`numpy.random.SeedSequence` from ``(seed, *stream, block)``,
so a block's results depend on the configuration, the team and the block index only, never
on how blocks are grouped into batches or spread over processes.

Everything a block needs comes from the built :class:`~rocsafe_dbn.simulation.scenario_types.Scenario`
(:func:`~rocsafe_dbn.simulation.scenario.build_scenario`, made once per experiment): this module
reads no configuration. Both sides of a run are declared models: the truth
is forward-sampled from the world model (:class:`~rocsafe_dbn.simulation.world.WorldRuns`),
and each agent filters its own model, on the grid fast path when the model's structure allows
it and with the batched exact filter otherwise (:mod:`~rocsafe_dbn.simulation.beliefs`).
Every step advances all runs that are still searching, vectorised with numpy: the world takes
one slice (a moving target moves), each strategy chooses for all runs at once from its
agents' *predicted* beliefs, each drone reads, and the SPRT tests all rows at once. The agents
never see the world's targets; they receive its evidence variables only. Teams of any size
with binary detectors on the built-in world run the same loop compiled
(:mod:`~rocsafe_dbn.simulation.kernels`), drawing the same variates in the same order, so
this loop is their reference (a moving target's steps are drawn differently there: equal in
distribution).

A returned cell is correct when a target is in it at the step it is returned (for a static
target: when it holds one).

Per step (docs/concepts/several.md): every active agent moves, reads, updates its own belief and tests;
then agents exchange logs. Knowledge is kept as ``known[r, j, k]``, the number of reader
``k``'s readings that agent ``j`` holds: every agent's log is a prefix of each reader's
readings, because a message carries the sender's whole log (readings missed earlier arrive
when two agents next talk) and prefixes are closed under union. So a reading is applied
exactly once, when ``known`` grows past it.
"""

from __future__ import annotations

import enum
import zlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from rocsafe_dbn.choices import CommsModel, FilterChoice, TargetMethod
from rocsafe_dbn.inference import FilterKind
from rocsafe_dbn.models.builders import PriorShape, gaussian_cell_priors
from rocsafe_dbn.models.cpds import BinarySensorCPD, StaticCPD
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.variables import Role
from rocsafe_dbn.simulation.beliefs import (
    ExactBeliefs,
    ParticleBeliefs,
    StaticTargetBeliefs,
    particle_rng,
)
from rocsafe_dbn.simulation.run_trace import RunTrace, RunTraceRecorder
from rocsafe_dbn.simulation.scenario_types import (
    CommsSettings,
    PriorSettings,
    Scenario,
    SearchModels,
)
from rocsafe_dbn.simulation.team import Team
from rocsafe_dbn.simulation.world import WorldRuns
from rocsafe_dbn.sprt import SPRT, Decision
from rocsafe_dbn.strategies import Strategy, StrategyName

if TYPE_CHECKING:
    from rocsafe_dbn.simulation.kernels import Motion

Beliefs = StaticTargetBeliefs | ExactBeliefs

# Strategies that never read the belief: the engine skips computing it for them.
BELIEF_FREE = frozenset({StrategyName.RANDOM, StrategyName.SWEEP})
# The strategies the compiled kernel implements (kernels.STRATEGY_CODES;
# a test keeps the two equal). A team with another strategy runs on the vectorised loop.
COMPILED_STRATEGIES = frozenset({StrategyName.RANDOM, StrategyName.SWEEP, StrategyName.EPSILON_GREEDY,
                                 StrategyName.SACCADIC, StrategyName.COST_WEIGHTED})
# The kernel's belief rows are linear weights, which hold about 745 nats between a cell and the
# best before the cell underflows to 0 for good (log-weights have no such floor). SPRT
# thresholds further apart than this (alpha * beta below about 1e-260) can carry a search
# there, so such searches run on the vectorised loop.
KERNEL_SPRT_SPAN = 600.0
TRACE_RUNS = 64  # runs of block 0 whose belief in presence is recorded step by step
SNAPSHOT_STEPS = (1, 5, 20, 50, 100)


class SearchLoop(enum.Enum):
    """The implementation that simulates a block (docs/performance.md), as :func:`search_loop`
    chooses it; ``simulate`` names it per team."""

    KERNEL = "compiled kernel"  # simulation/kernels: any team size, static or moving target
    STATIC_TARGET = "vectorised static-target loop"  # run_block's loop on the grid fast path
    EXACT = "batched exact filter"  # run_block's loop on the generic exact filter
    PARTICLE = "particle filter"  # run_block's loop on the particle filter
    OCCUPANCY = "vectorised occupancy loop"  # simulation/occupancy_engine
    TIMED = "timed event loop"  # simulation/timed: a scene's drones in seconds, with batteries
    OCCUPANCY_KERNEL = "compiled occupancy kernel"  # simulation/kernels/occupancy


@dataclass(frozen=True)
class BlockResult:
    """Per-run records of one block. Shapes: ``R`` runs, ``A`` agents, ``K`` max targets.

    ``ttd`` (R,) steps until the last agent stopped; ``found`` (R, K) the team's returned cells
    (-1 padded; the team's answer is that of the last agent to stop); ``n_found`` (R,);
    ``targets`` (R, T) true target cells; ``distance`` (R,) total travel of the team in cell
    units; ``agent_ttd`` (R, A); ``agent_found`` (R, A, K); ``agent_n_found`` (R, A);
    ``truncated`` (R,) runs stopped by ``max_steps`` undecided; ``trace`` (steps, TRACE_RUNS)
    agent 0's belief in presence as its SPRT tested it (after its own reading, before any
    exclusion or exchange; block 0 only, NaN once it has stopped); ``snapshots``
    (len(SNAPSHOT_STEPS), n+1) belief of run 0, agent 0 (block 0 only, NaN if it had stopped);
    ``first_run`` run 0's :class:`~rocsafe_dbn.simulation.run_trace.RunTrace` when it was asked
    for (``run_block(..., first_run_trace=True)``, block 0), else None (not stored).
    With a survey (``[survey]``), ``survey_readings`` (R,) the readings the team took (or was
    given) before the search; ``readings`` and ``ttd`` count the search's readings only (a run
    the survey decided has 0).

    A search in seconds (:mod:`~rocsafe_dbn.simulation.timed`) also records, per run (else
    None): ``time_s`` the team's clock at the end of the reading whose update stopped the SPRT
    (from take-off); ``air_time_s`` every drone's air time (flight and hover) until then;
    ``recharges`` the team's recharges; ``max_sortie_air_s`` the longest air time between two
    recharges of any drone. Its ``ttd`` and ``agent_ttd`` count the team's readings.
    """

    block: int
    ttd: np.ndarray
    found: np.ndarray
    n_found: np.ndarray
    correct: np.ndarray
    targets: np.ndarray
    distance: np.ndarray
    agent_ttd: np.ndarray
    agent_found: np.ndarray
    agent_n_found: np.ndarray
    truncated: np.ndarray
    readings: np.ndarray
    trace: np.ndarray
    snapshots: np.ndarray
    survey_readings: np.ndarray | None = None
    time_s: np.ndarray | None = None
    air_time_s: np.ndarray | None = None
    recharges: np.ndarray | None = None
    max_sortie_air_s: np.ndarray | None = None
    first_run: RunTrace | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}


@dataclass(frozen=True, eq=False)
class StepView:
    """The engine's state after one step (moves, readings, tests and the exchange), for an
    ``observer`` of :func:`run_block` (tests, debugging). The arrays are the engine's own: read
    them during the call, never keep or modify them.

    ``active`` (R, A) agents still searching; ``known`` (R, A, A) readings of reader ``k``
    held by agent ``j``; ``n_read`` (R, A); ``history_cell``/``history_value`` (R, A, >=
    max n_read) every reader's log (recorded only with several agents); ``agent_found``
    (R, A, K) and ``agent_n_found`` (R, A); ``beliefs`` the agents' beliefs, row ``r * A + a``;
    ``positions`` (R, A) the cell each agent is over (where it read this step, if it moved).
    """

    step: int
    active: np.ndarray
    known: np.ndarray
    n_read: np.ndarray
    history_cell: np.ndarray
    history_value: np.ndarray
    agent_found: np.ndarray
    agent_n_found: np.ndarray
    beliefs: Beliefs
    positions: np.ndarray


def block_sizes(runs: int, block_size: int) -> list[int]:
    """Sizes of the blocks that make up ``runs`` runs (the last may be partial)."""
    full, rest = divmod(runs, block_size)
    return [block_size] * full + ([rest] if rest else [])


def block_rngs(seed: int, stream: tuple[int, ...], block: int, label: str) -> tuple[np.random.Generator, np.random.Generator]:
    """The world's and the search's random streams of a block.

    The world stream does not depend on the team, so every team meets the same worlds
    (common random numbers make strategy comparisons sharper).
    """
    team_key = zlib.crc32(label.encode())
    world = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*stream, block, 0)))
    search = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*stream, block, 1, team_key)))
    return world, search


def draw_starts(team: Team, runs: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Start cells ``(R, A)``: each agent's fixed start, or a uniformly random cell per run."""
    random_starts = rng.integers(0, n, size=(runs, team.size), dtype=np.int64)
    return np.where(team.starts >= 0, team.starts, random_starts)


def agent_priors(prior: PriorSettings, models: SearchModels, targets: np.ndarray) -> np.ndarray:
    """The agents' prior over the target ``(R * A, n+1)``, row ``r * A + a``.

    Each agent's model gives its prior; with ``[model] prior = "gaussian"`` the spatial shape
    is instead a discretised Gaussian centred on each run's (first) true target, covariance
    ``prior_variance * I`` in cell units (the experimenter's prior knowledge).
    """
    runs, grid = len(targets), models.grid
    if prior.shape is PriorShape.GAUSSIAN and targets.shape[1] and (targets[:, 0] >= 0).all():
        p = prior.p_present
        shape = gaussian_cell_priors(grid, grid.coordinates[targets[:, 0]], prior.variance)
        joint = np.concatenate([p * shape, np.full((runs, 1), 1.0 - p)], axis=1)
        return np.repeat(joint, len(models.agents), axis=0)
    return np.tile(models.target_priors, (runs, 1))


def run_block(scenario: Scenario, team: Team, block: int, runs: int,
              stream: tuple[int, ...] = (),
              observer: Callable[[StepView], None] | None = None,
              compiled: bool = True, first_run_trace: bool = False) -> BlockResult:
    """Simulate ``runs`` independent searches of ``team`` (block ``block`` of the experiment).

    ``observer``, if given, is called with a :class:`StepView` after every step (it draws no
    random numbers, so results are the same with or without it). A search the compiled kernel
    can lower (:func:`_kernel_models`) and no observer runs on
    :mod:`~rocsafe_dbn.simulation.kernels` unless ``compiled`` is false; it gives the same
    results as the vectorised loop below, which is the reference (a moving target: the same
    distribution). With ``first_run_trace``, block 0 also records its run 0 step by step
    (:attr:`BlockResult.first_run`; not for the occupancy method), on either loop.
    """
    if scenario.scene is not None:
        from rocsafe_dbn.simulation.timed import run_timed_block  # imports this module

        if observer is not None:
            raise ValueError("a search in seconds reports its events to "
                             "simulation.timed.run_timed_block's observer, not run_block's")
        return run_timed_block(scenario, team, block, runs, stream)
    if scenario.method is TargetMethod.OCCUPANCY:
        from rocsafe_dbn.simulation.occupancy_engine import (
            run_occupancy_block,  # imports this module
        )
        return run_occupancy_block(scenario, team, block, runs, stream,
                                   compiled=compiled)
    models = scenario.models_of(team)
    grid = models.grid
    n, A = grid.n_cells, team.size
    K = scenario.target_limit
    sprt = scenario.sprt
    world_rng, rng = block_rngs(scenario.run.seed, stream, block, team.label)
    positions = draw_starts(team, runs, n, world_rng)
    world = WorldRuns(models.world, positions, world_rng, sampler=models.world_sampler)
    if scenario.survey is not None and not scenario.survey.flown:
        _condition_world(scenario, models, world, block, stream)
    targets = world.targets()
    prior = agent_priors(scenario.prior, models, targets)
    groups = [(scenario.strategies[s], agents) for s, agents in team.groups()]
    memories = [s.initial_memory(positions[:, agents], rng) for s, agents in groups]

    beliefs: Beliefs
    extra_evidence: tuple[str, ...] = ()
    loop, lowered = _choose_loop(scenario.filter_choice, models, team,
                                 compiled and observer is None, scenario.sprt)
    if lowered is not None:
        reading_order, model_motion, world_motion = lowered
        beliefs = StaticTargetBeliefs(prior, models.agent_sensors() if model_motion is None
                              else _moving_sensors(models))
        start = (_survey_first(scenario, models, beliefs, world, block, stream, K)
                 if scenario.survey is not None else None)
        return _kernel_block(scenario, models, groups, memories, sprt, beliefs, block, targets,
                             positions, reading_order, K, rng, model_motion, world_motion, start,
                             first_run_trace and block == 0)
    if loop is SearchLoop.STATIC_TARGET:
        beliefs = StaticTargetBeliefs(prior, models.agent_sensors())
    else:
        extra_evidence = _check_exact_team(scenario.comms.model, models)
        gaussian = scenario.prior.shape is PriorShape.GAUSSIAN
        if loop is SearchLoop.PARTICLE:
            beliefs = ParticleBeliefs(models.agents, runs, positions,
                                      prior[::A] if gaussian else None, models.particles,
                                      particle_rng(scenario.run.seed, stream, block))
        else:
            beliefs = ExactBeliefs(models.agents, runs, positions, prior[::A] if gaussian else None)
    prior_log_odds = beliefs.prior_log_odds

    agent_active = np.ones((runs, A), dtype=bool)
    agent_ttd = np.zeros((runs, A), dtype=np.int64)
    agent_found = np.full((runs, A, K), -1, dtype=np.int64)
    agent_correct = np.zeros((runs, A, K), dtype=bool)
    agent_n_found = np.zeros((runs, A), dtype=np.int64)
    distance = np.zeros((runs, A))
    n_read = np.zeros((runs, A), dtype=np.int64)
    known = np.zeros((runs, A, A), dtype=np.int64)
    held_at_stop = np.zeros((runs, A), dtype=np.int64)
    history_cell = np.zeros((runs, A, 64), dtype=np.int64)
    history_value = np.zeros((runs, A, 64), dtype=bool)
    record_trace = block == 0
    trace_rows = min(TRACE_RUNS, runs)
    trace: list[np.ndarray] = []
    snapshots = np.full((len(SNAPSHOT_STEPS), n + 1), np.nan)
    agents_index = np.arange(A)
    recorder = RunTraceRecorder() if first_run_trace and block == 0 else None
    needs_belief = any(s not in BELIEF_FREE for s in team.strategies)
    survey_readings = None
    if scenario.survey is not None:
        # The survey first: the search starts from its posterior, tested once (step 0).
        start = _survey_first(scenario, models, beliefs, world, block, stream, K)
        agent_active, agent_ttd, agent_found, agent_correct, agent_n_found = (
            start.agent_active, start.agent_ttd, start.agent_found, start.agent_correct,
            start.agent_n_found)
        survey_readings = start.readings
        if observer is not None:
            observer(StepView(0, agent_active, known, n_read, history_cell, history_value,
                              agent_found, agent_n_found, beliefs, positions))

    step = 0
    while agent_active.any() and step < scenario.run.max_steps:
        step += 1
        act = np.flatnonzero(agent_active.any(axis=1))
        rows = (act[:, None] * A + agents_index).ravel()
        if needs_belief:
            belief = beliefs.predicted_belief(rows).reshape(len(act), A, n + 1)
        else:
            belief = np.broadcast_to(np.zeros(()), (len(act), A, n + 1))
        moves = positions[act].copy()
        for g, (strategy, agents) in enumerate(groups):
            chosen, memories[g][act] = strategy.select(
                belief[:, agents], positions[act][:, agents], memories[g][act], rng)
            moves[:, agents] = chosen
        moving = agent_active[act]
        moves = np.where(moving, moves, positions[act])
        distance[act] += grid.distance(positions[act], moves)
        positions[act] = moves

        # The world takes its next slice (the agents never see its targets).
        now = world.step(act, moves, rng)
        values = world.readings(now)

        # Each moving agent logs and applies its own reading, then tests.
        if A == 1:  # every run in ``act`` has its one agent active
            r_idx, a_idx = np.arange(len(act)), np.zeros(len(act), dtype=np.int64)
        else:
            r_idx, a_idx = np.nonzero(moving)
        runs_m = act[r_idx]
        slot = n_read[runs_m, a_idx]
        if A > 1:
            if slot.max(initial=0) >= history_cell.shape[2]:
                history_cell = np.concatenate([history_cell, np.zeros_like(history_cell)], axis=2)
                history_value = np.concatenate([history_value, np.zeros_like(history_value)], axis=2)
            history_cell[runs_m, a_idx, slot] = moves[r_idx, a_idx]
            history_value[runs_m, a_idx, slot] = values[r_idx, a_idx]
        n_read[runs_m, a_idx] += 1
        known[runs_m, a_idx, a_idx] += 1
        own_rows = runs_m * A + a_idx
        beliefs.observe(own_rows, a_idx, moves[r_idx, a_idx], values[r_idx, a_idx],
                        {name: now[name][r_idx] for name in extra_evidence})
        if record_trace:
            # Agent 0's belief as its test sees it: after its own reading, before any exclusion.
            present_log, absent_log = beliefs.log_joints(np.arange(trace_rows) * A)
            trace.append(np.where(agent_active[:trace_rows, 0], 1.0 / (1.0 + np.exp(
                np.minimum(absent_log - present_log, 700.0))), np.nan))
            if step in SNAPSHOT_STEPS and agent_active[0, 0]:
                snapshots[SNAPSHOT_STEPS.index(step)] = beliefs.belief(np.array([0]))[0]
        _test(sprt, beliefs, world, prior_log_odds, own_rows, runs_m, a_idx, K, step,
              agent_active, agent_ttd, agent_found, agent_correct, agent_n_found)
        if A > 1:
            stopped = ~agent_active[runs_m, a_idx]
            held_at_stop[runs_m[stopped], a_idx[stopped]] = known[runs_m[stopped], a_idx[stopped]].sum(axis=1)

        if A > 1:
            _exchange(scenario.comms, grid, beliefs, act, positions, agent_active, known,
                      history_cell, history_value, rng)
        if recorder is not None and not recorder.stopped:  # run 0 is act[0] while it searches
            recorder.record(step, beliefs.belief(np.array([0]))[0], positions[0],
                            np.where(moving[0], values[0], -1), bool(agent_active[0, 0]))
        if observer is not None:
            observer(StepView(step, agent_active, known, n_read, history_cell, history_value,
                              agent_found, agent_n_found, beliefs, positions))

    truncated = np.asarray(agent_active.any(axis=1))
    agent_ttd[agent_active] = step
    held_at_stop[agent_active] = known.sum(axis=2)[agent_active]
    result = _team_result(block, targets, agent_ttd, held_at_stop, agent_found, agent_correct,
                          agent_n_found, distance, n_read, truncated,
                          np.array(trace) if trace else np.zeros((0, trace_rows)), snapshots,
                          survey_readings)
    return result if recorder is None else replace(result, first_run=recorder.result())


def search_loop(scenario: Scenario, team: Team, compiled: bool = True) -> SearchLoop:
    """The implementation :func:`run_block` simulates ``team``'s blocks with (without an
    observer; ``compiled=False`` leaves the kernel out, as there)."""
    if scenario.scene is not None:
        return SearchLoop.TIMED
    if scenario.method is TargetMethod.OCCUPANCY:
        from rocsafe_dbn.simulation.occupancy_engine import occupancy_kernel_inputs

        if compiled and occupancy_kernel_inputs(scenario.models_of(team), team) is not None:
            return SearchLoop.OCCUPANCY_KERNEL
        return SearchLoop.OCCUPANCY
    return _choose_loop(scenario.filter_choice, scenario.models_of(team), team, compiled,
                        scenario.sprt)[0]


def _choose_loop(choice: FilterChoice, models: SearchModels, team: Team, compiled: bool,
                 sprt: SPRT,
                 ) -> tuple[SearchLoop, tuple[np.ndarray, Motion | None, Motion | None] | None]:
    """The loop for a sequential search, and with :attr:`SearchLoop.KERNEL` what the kernel
    needs (:func:`_kernel_models`): the kernel wherever the search lowers and the SPRT's
    thresholds are at most :data:`KERNEL_SPRT_SPAN` apart, else the filter's loop."""
    fits = sprt.stop_upper - sprt.stop_lower <= KERNEL_SPRT_SPAN
    lowered = _kernel_models(choice, models, team) if compiled and fits else None
    if lowered is not None:
        return SearchLoop.KERNEL, lowered
    if models.filter is FilterKind.STATIC_TARGET:
        return SearchLoop.STATIC_TARGET, None
    if models.filter is FilterKind.PARTICLE:
        return SearchLoop.PARTICLE, None
    return SearchLoop.EXACT, None


def _team_result(block: int, targets: np.ndarray, agent_ttd: np.ndarray,
                 held_at_stop: np.ndarray, agent_found: np.ndarray, agent_correct: np.ndarray,
                 agent_n_found: np.ndarray, distance: np.ndarray, n_read: np.ndarray,
                 truncated: np.ndarray, trace: np.ndarray, snapshots: np.ndarray,
                 survey_readings: np.ndarray | None = None) -> BlockResult:
    """A block's records from its per-agent ones (``(R, A)``, ``(R, A, K)``)."""
    # The team's answer: the last agent to stop (ties: the one that held most readings then;
    # a stopped agent still relays logs, but what it received later did not inform it).
    order = agent_ttd * (held_at_stop.max() + 1) + held_at_stop
    last = np.argmax(order, axis=1)
    run_index = np.arange(len(agent_ttd))
    return BlockResult(
        block=block,
        ttd=agent_ttd.max(axis=1),
        found=agent_found[run_index, last],
        n_found=agent_n_found[run_index, last],
        correct=agent_correct[run_index, last],
        targets=targets,
        distance=distance.sum(axis=1),
        agent_ttd=agent_ttd,
        agent_found=agent_found,
        agent_n_found=agent_n_found,
        truncated=truncated,
        readings=n_read.sum(axis=1),
        trace=trace,
        snapshots=snapshots,
        survey_readings=survey_readings,
    )


def _check_exact_team(comms: CommsModel, models: SearchModels, team: bool = True) -> tuple[str, ...]:
    """What the batched exact filter needs of a team; returns the evidence beyond each
    agent's target reading that the world hands it (a GPS reading, say).

    :func:`~rocsafe_dbn.simulation.scenario.build_scenario` makes the same checks for every
    search the compiled kernel cannot run, so a configuration is refused before anything is
    written; here they guard the loop when it is forced (``compiled=False``, an observer).
    ``team=False`` leaves out the checks of several agents (for a team the kernel runs)."""
    A = len(models.agents) if team else 1
    agent = models.agents[0]
    assert agent.layout is not None
    extra = tuple(e for e in agent.names(Role.EVIDENCE) if e != agent.layout.readings[0])
    assert agent.hypothesis is not None
    static = isinstance(agent.transition_cpd(agent.hypothesis.variables[0]), StaticCPD)
    if A > 1:
        if comms is not CommsModel.PERFECT and not static:
            raise ValueError("several agents searching for a moving target need perfect "
                             "communication ([comms] model = \"perfect\"): a reading that arrives "
                             "late is about an earlier position of the target")
        if extra or any(s is None for s in models.agent_sensors()):
            raise ValueError("several agents on the exact filter need binary detectors at known "
                             "cells (their readings are shared); use one agent for this model")
    missing = [e for e in extra if e not in models.world.by_name]
    if missing:
        raise ValueError(f"the agents' model reads {missing}, which the world model does not produce")
    return extra


def _team_kernel_readings(models: SearchModels, team: Team,
                          moving_targets: bool = False) -> np.ndarray | None:
    """The agents in the order the world draws their readings, if the compiled kernel can
    replay this team's searches; else None.

    The kernel restates the built-in static world (targets that stay put, each drone at the
    cell it was sent to, a binary detector per drone whose reading depends on whether a target
    is in that cell, :attr:`SearchModels.plain_world`); any other world is left to the
    vectorised loop.
    """
    world = models.world
    if world.layout is None or not all(s in COMPILED_STRATEGIES for s in team.strategies):
        return None
    if not (models.plain_world or ((moving_targets or models.static_world)
            and _plain_but_moving(models))):
        return None
    readings = world.layout.readings
    assert world.hypothesis is not None
    for cpd in world.transition:
        if moving_targets and cpd.variable in world.hypothesis.variables:
            continue  # lowered by kernels.target_motion
        if cpd.variable in readings:
            if not ((isinstance(cpd, BinarySensorCPD)
                    and np.array_equal(cpd.match, np.arange(models.grid.n_cells)))
                    or _radiation_reading(models, cpd)):
                return None
        elif not cpd.deterministic:
            return None
    order = [readings.index(v) for v in world.slice_order("transition") if v in readings]
    return np.array(order, dtype=np.int64)


def _moving_sensors(models: SearchModels) -> tuple[BinarySensorCPD | None, ...]:
    from rocsafe_dbn.simulation import kernels

    return tuple(kernels.moving_agent_sensors(m) for m in models.agents)


def _kernel_models(choice: FilterChoice, models: SearchModels,
                   team: Team) -> tuple[np.ndarray, Motion | None, Motion | None] | None:
    """What the compiled kernel needs of this search, if it can run it: the world's reading
    order and the agents' and the world's target motions (None: static); else None.

    The agents: the grid fast path's models, or (with ``[model] filter = "auto"``) one target
    moving by a sparse transition, read by binary detectors at known cells, the same motion for
    every agent. The world: the built-in one (:attr:`SearchModels.plain_world`) whose targets
    stay put or share one sparse transition. Several agents on a moving target may have any
    communication model: a reading that arrives late (about an earlier position of the target)
    makes the receiver filter again from its prior with every reading at its own step.
    """
    from rocsafe_dbn.simulation import kernels

    if models.filter is FilterKind.STATIC_TARGET:
        model_motion = None
    elif (models.filter is FilterKind.EXACT and choice is FilterChoice.AUTO
          and all(kernels.moving_agent_sensors(m) is not None for m in models.agents)):
        motions = [kernels.target_motion(m) for m in models.agents]
        model_motion = motions[0]
        if any(m is None or (m.matrix != model_motion.matrix).nnz for m in motions):  # type: ignore[union-attr]
            return None
    else:
        return None
    world_motion = None if models.static_world else kernels.target_motion(models.world)
    if not models.static_world and world_motion is None:
        return None
    reading_order = _team_kernel_readings(models, team, moving_targets=True)
    if reading_order is None:
        return None
    return reading_order, model_motion, world_motion


def _radiation_reading(models: SearchModels, cpd: object) -> bool:
    """Whether ``cpd`` is a radiation reading of the world's one target on the grid's cells,
    which the kernel draws from its table ``P(1 | cell, target)`` (:func:`_world_p_one`)."""
    from rocsafe_dbn.models.radiation import RadiationSensorCPD

    hypothesis = models.world.hypothesis
    return (isinstance(cpd, RadiationSensorCPD) and hypothesis is not None
            and len(hypothesis.variables) == 1 and cpd.parents[1:] == hypothesis.variables
            and np.array_equal(cpd.cells, models.grid.coordinates))


def _world_p_one(models: SearchModels) -> np.ndarray | None:
    """``(A, n, n+1)`` each drone's ``P(reading 1 | its cell, the target's state)`` when a
    drone reads radiation (else None: the kernel uses the binary rates), from the world's own
    reading CPDs."""
    sensors = models.world_sensors()
    if all(isinstance(s, BinarySensorCPD) for s in sensors):
        return None
    n = models.grid.n_cells
    cell, source = (a.ravel() for a in np.indices((n, n + 1)))
    tables = []
    for sensor in sensors:
        if isinstance(sensor, BinarySensorCPD):  # P(1) as the binary detector draws it
            on = np.where(cell == source, 1.0 - sensor.fnr, sensor.fpr)
        else:
            on = sensor.p_one([cell, source])  # type: ignore[attr-defined]
        tables.append(np.asarray(on, dtype=float).reshape(n, n + 1))
    return np.stack(tables)


def _plain_but_moving(models: SearchModels) -> bool:
    """:attr:`SearchModels.plain_world` but for the targets' motion (checked apart) and with
    radiation readings of one target allowed."""
    world, layout, n = models.world, models.world.layout, models.grid.n_cells
    assert layout is not None and world.hypothesis is not None
    for action, location, reading in zip(layout.actions, layout.locations, layout.readings):
        if not models.drone_goes_where_sent(action, location):
            return False
        sensor = world.transition_cpd(reading)
        if _radiation_reading(models, sensor):
            if sensor.parents[0] != location:
                return False
        elif not (isinstance(sensor, BinarySensorCPD) and sensor.location == location
                  and sensor.targets == world.hypothesis.variables
                  and list(sensor.match) == list(range(n))):
            return False
    skip = set(layout.readings) | set(world.hypothesis.variables)
    return all(cpd.deterministic for cpd in world.transition if cpd.variable not in skip)


def _kernel_block(scenario: Scenario, models: SearchModels,
                  groups: list[tuple[Strategy, np.ndarray]], memories: list[np.ndarray],
                  sprt: SPRT, beliefs: StaticTargetBeliefs, block: int, targets: np.ndarray,
                  positions: np.ndarray, reading_order: np.ndarray, K: int,
                  rng: np.random.Generator, model_motion: Motion | None = None,
                  world_motion: Motion | None = None,
                  start: SurveyStart | None = None, first_run_trace: bool = False) -> BlockResult:
    """run_block's loop for a team of any size, on the compiled kernel (from the survey's
    posterior and decisions when ``start`` is given)."""
    from rocsafe_dbn.simulation import kernels  # numba: import when used
    from rocsafe_dbn.simulation.kernels.trace import run_zero_trace, with_run_zero_trace

    runs = len(targets)
    filt, prior_log_odds = beliefs.filt, beliefs.prior_log_odds
    # The vectorised test validates the statistic's inputs (a likelihood SPRT needs a finite
    # prior); the kernel does not, so check once here with the same routine.
    sprt.log_statistic(*filt.log_joints(np.arange(len(prior_log_odds))), prior_log_odds)
    world_p_one = _world_p_one(models)
    true_rates = np.array([(s.fpr, s.fnr) if isinstance(s, BinarySensorCPD) else (0.0, 0.0)
                           for s in models.world_sensors()])  # binary or radiation (checked)
    record = block == 0  # traces and snapshots are kept for block 0 only
    trace_rows = min(TRACE_RUNS, runs)
    plan, state = kernels.lower(
        filt, prior_log_odds, targets, positions, groups, memories, models.grid,
        np.stack([beliefs.fpr, beliefs.fnr], axis=1), true_rates, reading_order, sprt, K,
        scenario.run.max_steps, scenario.comms.model, scenario.comms.range,
        trace_rows if record else 0, SNAPSHOT_STEPS if record else (), model_motion,
        world_motion, world_p_one)
    if start is not None:
        # The kernel's own records, from where the survey left them; the runs the survey
        # decided leave its list of searching runs (kept in run order, as the kernel does).
        for name in ("agent_active", "agent_ttd", "agent_found", "agent_correct", "agent_n_found"):
            getattr(state, name)[...] = getattr(start, name)
        searching = np.flatnonzero(start.agent_active.any(axis=1))
        state.active[: len(searching)] = searching
        state.clock[1] = len(searching)
    if first_run_trace:
        state = with_run_zero_trace(state)
    out = kernels.run_search(plan, state, rng)
    snapshots = (out.snapshots if record
                 else np.full((len(SNAPSHOT_STEPS), models.grid.n_cells + 1), np.nan))
    result = _team_result(block, targets, out.agent_ttd, out.held_at_stop, out.agent_found,
                          out.agent_correct, out.agent_n_found, out.distance, out.n_read,
                          kernels.truncated(out),
                          out.trace if record else np.zeros((0, trace_rows)), snapshots,
                          None if start is None else start.readings)
    return replace(result, first_run=run_zero_trace(out)) if first_run_trace else result


@dataclass(frozen=True, eq=False)
class SurveyStart:
    """Where the survey leaves a block's search: the agents' records after the SPRT was tested
    on the survey's posterior (``(R, A)``, ``(R, A, K)``; a decided agent has ``ttd`` 0), and
    ``readings`` (R,) the survey's readings of each run."""

    agent_active: np.ndarray
    agent_ttd: np.ndarray
    agent_found: np.ndarray
    agent_correct: np.ndarray
    agent_n_found: np.ndarray
    readings: np.ndarray


def _condition_world(scenario: Scenario, models: SearchModels, world: WorldRuns, block: int,
                     stream: tuple[int, ...]) -> None:
    """A file's survey readings describe one scene: each run's true target is redrawn from the
    world's posterior given them (read by drone 0's true sensor), from the survey's stream."""
    from rocsafe_dbn.simulation import survey_prior

    plan = scenario.survey
    assert plan is not None and models.world.hypothesis is not None
    runs = len(world.targets())
    world.state[models.world.hypothesis.variables[0]][:] = survey_prior.draw_world_targets(
        plan, models.world, models.world_sensors()[0], runs,
        survey_prior.survey_rng(scenario.run.seed, stream, block))


def _survey_first(scenario: Scenario, models: SearchModels, beliefs: Beliefs, world: WorldRuns,
                  block: int, stream: tuple[int, ...], K: int) -> SurveyStart:
    """Condition every agent on the scenario's survey (drawn from the world for each run when
    it is flown first, else the file's readings) and test the SPRT once on that posterior
    (:mod:`~rocsafe_dbn.simulation.survey_prior`)."""
    from rocsafe_dbn.simulation import survey_prior

    plan = scenario.survey
    assert plan is not None
    targets = world.targets()
    runs, A = len(targets), len(models.agents)
    if plan.flown:
        values = survey_prior.draw_survey_readings(
            plan, models.world_sensors(), targets,
            survey_prior.survey_rng(scenario.run.seed, stream, block))
    else:
        assert plan.values is not None
        values = plan.values
    survey_prior.apply_survey(beliefs, plan, values, A)
    start = SurveyStart(np.ones((runs, A), dtype=bool), np.zeros((runs, A), dtype=np.int64),
                        np.full((runs, A, K), -1, dtype=np.int64), np.zeros((runs, A, K), dtype=bool),
                        np.zeros((runs, A), dtype=np.int64),
                        np.full(runs, plan.n_readings, dtype=np.int64))
    rows = np.arange(runs * A)
    _test(scenario.sprt, beliefs, world, beliefs.prior_log_odds, rows, rows // A, rows % A, K, 0,
          start.agent_active, start.agent_ttd, start.agent_found, start.agent_correct,
          start.agent_n_found)
    return start


def _test(sprt: SPRT, beliefs: Beliefs, world: WorldRuns, prior_log_odds: np.ndarray,
          rows: np.ndarray, runs: np.ndarray, agents: np.ndarray, K: int, step: int,
          agent_active: np.ndarray, agent_ttd: np.ndarray, agent_found: np.ndarray,
          agent_correct: np.ndarray, agent_n_found: np.ndarray) -> None:
    """The SPRT on the agents that just read; sequential localisation on acceptance of H1."""
    if rows.size == 0:
        return
    statistic = sprt.log_statistic(*beliefs.log_joints(rows), prior_log_odds[rows])
    decision = np.atleast_1d(sprt.decide(np.atleast_1d(statistic)))
    present = decision == Decision.PRESENT
    if present.any():
        p_rows, p_runs, p_agents = rows[present], runs[present], agents[present]
        cells = beliefs.most_probable_cells(p_rows)
        count = agent_n_found[p_runs, p_agents]
        agent_found[p_runs, p_agents, count] = cells
        agent_correct[p_runs, p_agents, count] = (world.targets(p_runs) == cells[:, None]).any(axis=1)
        agent_n_found[p_runs, p_agents] = count + 1
        done = count + 1 >= K
        agent_active[p_runs[done], p_agents[done]] = False
        agent_ttd[p_runs[done], p_agents[done]] = step
        # Not done: condition on "no target at the recorded cell" and search again.
        beliefs.exclude(p_rows[~done], cells[~done])
    absent = decision == Decision.ABSENT
    agent_active[runs[absent], agents[absent]] = False
    agent_ttd[runs[absent], agents[absent]] = step


def _exchange(comms: CommsSettings, grid: Grid, beliefs: Beliefs,
              act: np.ndarray, positions: np.ndarray, agent_active: np.ndarray, known: np.ndarray,
              history_cell: np.ndarray, history_value: np.ndarray, rng: np.random.Generator) -> None:
    """One simultaneous round of messages; each active agent applies the readings it lacked."""
    A = known.shape[1]
    pos = positions[act]
    draws = rng.random((len(act), A, A))  # drawn whatever the model, to keep streams aligned
    if comms.model is CommsModel.PERFECT:
        arrive = np.ones((len(act), A, A), dtype=bool)
    else:
        d = grid.distance(pos[:, :, None], pos[:, None, :])
        p = np.where(d <= 1.0, 1.0, 1.0 / np.maximum(d, 1.0))
        p = np.where(d > comms.range, 0.0, p)
        arrive = draws < p
    arrive |= np.eye(A, dtype=bool)  # arrive[r, i, j]: i's log reaches j
    before = known[act]
    # after[r, j, k] = max over senders i reaching j of before[r, i, k]
    offered = np.where(arrive[:, :, :, None], before[:, :, None, :], 0)
    after = np.maximum(before, offered.max(axis=1))
    known[act] = after
    receivers = agent_active[act]
    for k in range(A):
        gap = np.where(receivers, after[:, :, k] - before[:, :, k], 0)
        gap[:, k] = 0
        level = 0
        while (gap > level).any():
            r_idx, j_idx = np.nonzero(gap > level)
            index = before[r_idx, j_idx, k] + level
            run = act[r_idx]
            beliefs.update(run * A + j_idx, history_cell[run, k, index],
                           history_value[run, k, index], beliefs.fpr[k], beliefs.fnr[k])
            level += 1
