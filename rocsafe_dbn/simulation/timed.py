"""The search in seconds: a scene's drones flying, hovering and recharging in time order.

With ``[grid] spacing_m`` and ``[[drone]]`` tables the scenario carries a
:class:`~rocsafe_dbn.simulation.scene.Scene` and :func:`~rocsafe_dbn.simulation.engine.run_block`
hands its blocks to :func:`run_timed_block` (``simulate`` names this loop "timed event loop").
The rules (docs/howto/search-time.md):

- Every drone starts on the ground at its depot cell at clock 0, with its initial charge.
- A reading at cell ``c`` costs the take-off climb (if the drone is on the ground), the straight
  flight from where the drone is to ``c`` at its speed, then ``sample_time_s`` of hover; the
  reading is taken at the end of the hover.
- Drones act asynchronously, in time order: the drone whose current reading (or recharge) ends
  first acts next, ties to the lower drone index. It takes its reading, which every drone
  receives at once (perfect comms: the team holds one shared belief), the SPRT tests it, and
  if the search goes on the drone chooses its next cell from the belief at that moment.
- Battery: before flying to its chosen cell a drone checks that the climb, the flight, the
  hover, the flight back to its depot and the landing fit the charge it has left above the
  reserve. If not, it flies back, lands, recharges for ``recharge_time_s`` (to full) and then
  chooses again from the depot (the belief may have moved on meanwhile; a sweep resumes at the
  cell it was going to).
- With a survey (``[survey]``) the search starts from its posterior: every survey reading
  conditions the team's belief (each with its reader's modelled rates; a file's with the first
  drone's), the SPRT is tested once on it (a run it decides takes 0 readings and 0 s), and the
  drones then start on the ground at their depots (the survey's routes end there) with a full
  battery, at clock 0: ``time_s`` counts from the start of the search, the survey's own
  duration is the plan's ``time_s`` (:func:`~rocsafe_dbn.simulation.survey_prior.planned_survey`).
- Time to decision (``time_s``) is the clock at the end of the reading whose update stops the
  SPRT; ``ttd`` counts the team's readings until then. Energy (``air_time_s``) is every drone's
  air time until then (a drone in the middle of a flight counts the part flown). A sortie is the
  air time between two recharges; ``max_sortie_air_s`` the longest of a run.

Vectorised over runs with numpy: each pass of the loop handles one event of every run still
searching. The world is the declared one (:class:`~rocsafe_dbn.simulation.world.WorldRuns`):
it takes one slice per reading of the team, so the random streams differ from the stepped
engine's (the worlds, drawn from the world stream, are the same).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.simulation import survey_prior
from rocsafe_dbn.simulation.engine import (
    SNAPSHOT_STEPS,
    TRACE_RUNS,
    BlockResult,
    _condition_world,
    agent_priors,
    block_rngs,
    draw_starts,
)
from rocsafe_dbn.simulation.scenario_types import Scenario
from rocsafe_dbn.simulation.scene import Scene
from rocsafe_dbn.simulation.team import Team
from rocsafe_dbn.simulation.world import WorldRuns
from rocsafe_dbn.sprt import SPRT, Decision

__all__ = ["TimedEvent", "run_timed_block", "seconds_to_read"]

# Charge comparisons allow for rounding in sums of seconds.
_SLACK_S = 1e-9


@dataclass(frozen=True, eq=False)
class TimedEvent:
    """One pass of the timed loop, for an ``observer`` of :func:`run_timed_block` (tests): the
    readings taken in it, one per run at most. Arrays ``(m,)``: ``runs``, ``drones``,
    ``times`` (the clock when each reading was taken), ``cells``, ``values``."""

    runs: np.ndarray
    drones: np.ndarray
    times: np.ndarray
    cells: np.ndarray
    values: np.ndarray


@dataclass
class _Drones:
    """The drones' state, ``(R, A)`` arrays (the loop's own bookkeeping)."""

    clock: np.ndarray  # when each drone's next event happens
    pending: np.ndarray  # the cell whose reading ends then; -1: the drone chooses then
    position: np.ndarray  # the cell it is over (or at, on the ground) at that time
    airborne: np.ndarray
    left: np.ndarray  # usable air seconds left above the reserve
    air: np.ndarray  # air seconds through the current segment
    air_from: np.ndarray  # the current segment's air interval
    air_to: np.ndarray
    sortie: np.ndarray  # air seconds of the current sortie, through the current segment
    closing: np.ndarray  # the current segment is a return: the sortie ends with it
    recharges: np.ndarray


def seconds_to_read(scene: Scene, drones: np.ndarray, position: np.ndarray, airborne: np.ndarray,
                    left: np.ndarray) -> np.ndarray:
    """``(m, n)`` seconds until a reading at each cell would end, for ``m`` drones (indices
    ``drones``) at cells ``position``, in the air or not, with ``left`` usable seconds: the climb
    if on the ground, the flight and the hover; where that and the way home do not fit the
    charge, the way home, the recharge, the climb, the flight out and the hover."""
    speed = scene.speed_m_s[drones][:, None]
    hover = scene.sample_time_s[drones][:, None]
    lift = np.where(airborne, 0.0, scene.climb_s[drones])[:, None]
    home = scene.home_m[drones] / speed + scene.descent_s[drones][:, None]  # (m, n) back to land
    direct = lift + scene.metres_to_all(position) / speed + hover
    fits = direct + home <= left[:, None] + _SLACK_S
    back = np.where(airborne, scene.home_m[drones, position] / speed[:, 0]
                    + scene.descent_s[drones], 0.0)
    via = ((back + scene.recharge_time_s[drones] + scene.climb_s[drones])[:, None]
           + scene.home_m[drones] / speed + hover)
    return np.where(fits, direct, via)


def run_timed_block(scenario: Scenario, team: Team, block: int, runs: int,
                    stream: tuple[int, ...] = (),
                    observer: Callable[[TimedEvent], None] | None = None) -> BlockResult:
    """Simulate ``runs`` searches in seconds of ``team`` (block ``block``): see the module.

    ``observer``, if given, is called with a :class:`TimedEvent` after every pass that took a
    reading (it draws no random numbers).
    """
    scene = scenario.scene
    if scene is None:
        raise ValueError("run_timed_block needs a scenario with a scene ([grid] spacing_m and "
                         "[[drone]] tables)")
    models = scenario.models_of(team)
    grid, A, K, sprt = models.grid, team.size, scenario.target_limit, scenario.sprt
    n = grid.n_cells
    world_rng, rng = block_rngs(scenario.run.seed, stream, block, team.label)
    starts = draw_starts(team, runs, n, world_rng)  # the depots
    world = WorldRuns(models.world, starts, world_rng, sampler=models.world_sampler)
    plan = scenario.survey
    if plan is not None and not plan.flown:
        _condition_world(scenario, models, world, block, stream)
    targets = world.targets()
    # Perfect comms: every drone holds the same belief (the agents' priors agree, checked when
    # the scenario was built), so the team keeps one row per run.
    filt = BatchStaticTargetFilter(agent_priors(scenario.prior, models, targets)[::A])
    prior_log_odds = filt.prior_log_odds.copy()
    sensors = models.agent_sensors()
    fpr = np.array([s.fpr for s in sensors if s is not None])
    fnr = np.array([s.fnr for s in sensors if s is not None])
    survey_readings = None
    if plan is not None:  # the search starts from the survey's posterior
        values = (survey_prior.draw_survey_readings(
            plan, models.world_sensors(), targets,
            survey_prior.survey_rng(scenario.run.seed, stream, block))
            if plan.flown else plan.values)
        assert values is not None
        survey_prior.apply_survey(filt, plan, values, 1, fpr=fpr, fnr=fnr)
        survey_readings = np.full(runs, plan.n_readings, dtype=np.int64)
    groups = [(scenario.strategies[s], agents) for s, agents in team.groups()]
    memories = [s.initial_memory(starts[:, agents], rng) for s, agents in groups]
    group_of, column_of = np.empty(A, dtype=np.int64), np.empty(A, dtype=np.int64)
    for g, (_, agents) in enumerate(groups):
        group_of[agents], column_of[agents] = g, np.arange(len(agents))

    shape = (runs, A)
    d = _Drones(clock=np.zeros(shape), pending=np.full(shape, -1, dtype=np.int64),
                position=starts.copy(), airborne=np.zeros(shape, dtype=bool),
                left=np.broadcast_to(scene.initial_s if plan is None else scene.full_s,
                                     shape).copy(), air=np.zeros(shape),
                air_from=np.zeros(shape), air_to=np.zeros(shape), sortie=np.zeros(shape),
                closing=np.zeros(shape, dtype=bool), recharges=np.zeros(shape, dtype=np.int64))
    active = np.ones(runs, dtype=bool)
    truncated = np.zeros(runs, dtype=bool)
    n_read = np.zeros(runs, dtype=np.int64)
    time_s = np.zeros(runs)
    air_time = np.zeros(runs)
    max_sortie = np.zeros(runs)
    distance = np.zeros(runs)
    found = np.full((runs, K), -1, dtype=np.int64)
    correct = np.zeros((runs, K), dtype=bool)
    n_found = np.zeros(runs, dtype=np.int64)
    record = block == 0
    trace_rows = min(TRACE_RUNS, runs)
    trace = np.full((64, trace_rows), np.nan)
    snapshots = np.full((len(SNAPSHOT_STEPS), n + 1), np.nan)
    max_steps = scenario.run.max_steps
    if plan is not None:  # the SPRT tested once on the survey's posterior: 0 readings, 0 s
        every = np.arange(runs)
        active[every[_test(sprt, filt, world, prior_log_odds, every, K, found, correct,
                           n_found)]] = False

    def stop(rows: np.ndarray, at: np.ndarray) -> None:
        """Runs ``rows`` end at clock ``at``: the parts of segments not flown by then are not air time."""
        active[rows] = False
        time_s[rows] = at
        unflown = np.maximum(0.0, d.air_to[rows] - np.maximum(at[:, None], d.air_from[rows]))
        air_time[rows] = (d.air[rows] - unflown).sum(axis=1)
        open_sortie = (d.sortie[rows] - unflown).max(axis=1)
        max_sortie[rows] = np.maximum(max_sortie[rows], open_sortie)

    while active.any():
        act = np.flatnonzero(active)
        a = np.argmin(d.clock[act], axis=1)  # the first of equal clocks: the lower drone index
        t = d.clock[act, a]
        closing = d.closing[act, a]
        if closing.any():  # back at the depot and recharged: that sortie is over
            rows, drones = act[closing], a[closing]
            max_sortie[rows] = np.maximum(max_sortie[rows], d.sortie[rows, drones])
            d.sortie[rows, drones] = 0.0
            d.closing[rows, drones] = False

        reading = d.pending[act, a] >= 0
        if reading.any():
            rows, drones, at = act[reading], a[reading], t[reading]
            cells = d.pending[rows, drones]
            d.pending[rows, drones] = -1
            now = world.step(rows, d.position[rows], rng)  # one slice per reading of the team
            values = world.readings(now)[np.arange(len(rows)), drones]
            filt.update(rows, cells, values, fpr[drones], fnr[drones])
            n_read[rows] += 1
            if observer is not None:
                observer(TimedEvent(rows, drones, at, cells, values))
            if record:
                trace = _record(filt, rows, n_read, trace, snapshots)
            decided = _test(sprt, filt, world, prior_log_odds, rows, K, found, correct, n_found)
            cut = ~decided & (n_read[rows] >= max_steps)
            truncated[rows[cut]] = True
            if (decided | cut).any():
                stop(rows[decided | cut], at[decided | cut])

        going = active[act]
        rows, drones, at = act[going], a[going], t[going]
        for g, (strategy, agents) in enumerate(groups):
            pick = np.flatnonzero(group_of[drones] == g)
            if pick.size == 0:
                continue
            r, k, tk = rows[pick], drones[pick], at[pick]
            column = column_of[k]
            here = d.position[r, k]
            if strategy.weighs_time:
                seconds = seconds_to_read(scene, k, here, d.airborne[r, k], d.left[r, k])[:, None]
            else:
                seconds = np.zeros((len(r), 1, n))
            chosen, memory = strategy.select_timed(
                filt.belief(r)[:, None, :], here[:, None], memories[g][r, column][:, None], rng,
                seconds)
            cell = chosen[:, 0]
            _fly(scene, grid.distance, d, r, k, tk, cell, distance)
            flying = d.pending[r, k] >= 0  # the reading fits the battery: the choice stands
            memories[g][r[flying], column[flying]] = memory[flying, 0]

    agent_ttd = np.repeat(n_read[:, None], A, axis=1)
    last_trace = int(n_read[:trace_rows].max(initial=0)) if record else 0
    return BlockResult(
        block=block, ttd=n_read.copy(), found=found, n_found=n_found, correct=correct,
        targets=targets, distance=distance, agent_ttd=agent_ttd,
        agent_found=np.repeat(found[:, None, :], A, axis=1),
        agent_n_found=np.repeat(n_found[:, None], A, axis=1), truncated=truncated,
        readings=n_read.copy(), survey_readings=survey_readings,
        trace=trace[:last_trace] if record else np.zeros((0, trace_rows)),
        snapshots=snapshots, time_s=time_s, air_time_s=air_time,
        recharges=d.recharges.sum(axis=1), max_sortie_air_s=max_sortie)


def _fly(scene: Scene, cell_distance: Callable[[np.ndarray, np.ndarray], np.ndarray], d: _Drones,
         r: np.ndarray, k: np.ndarray, t: np.ndarray, cell: np.ndarray,
         distance: np.ndarray) -> None:
    """Drones ``k`` of runs ``r``, acting at clock ``t``, head for ``cell``: the reading if it
    fits the battery (pending, ending at the new clock), else home to recharge."""
    speed = scene.speed_m_s[k]
    here, airborne = d.position[r, k], d.airborne[r, k]
    lift = np.where(airborne, 0.0, scene.climb_s[k])
    out = lift + scene.metres(here, cell) / speed + scene.sample_time_s[k]
    back = scene.home_m[k, cell] / speed + scene.descent_s[k]
    fits = out + back <= d.left[r, k] + _SLACK_S

    rf, kf, dur = r[fits], k[fits], out[fits]
    distance[rf] += cell_distance(here[fits], cell[fits])
    d.pending[rf, kf] = cell[fits]
    d.position[rf, kf] = cell[fits]
    d.airborne[rf, kf] = True
    d.air_from[rf, kf], d.air_to[rf, kf] = t[fits], t[fits] + dur
    d.clock[rf, kf] = t[fits] + dur
    d.left[rf, kf] -= dur
    d.air[rf, kf] += dur
    d.sortie[rf, kf] += dur

    home = ~fits
    rh, kh, th = r[home], k[home], t[home]
    depot = scene.depots[kh]
    ret = np.where(airborne[home], scene.home_m[kh, here[home]] / speed[home]
                   + scene.descent_s[kh], 0.0)
    distance[rh] += cell_distance(here[home], depot)
    d.position[rh, kh] = depot
    d.airborne[rh, kh] = False
    d.air_from[rh, kh], d.air_to[rh, kh] = th, th + ret
    d.air[rh, kh] += ret
    d.sortie[rh, kh] += ret
    d.closing[rh, kh] = True
    d.left[rh, kh] = scene.full_s[kh]
    d.recharges[rh, kh] += 1
    d.clock[rh, kh] = th + ret + scene.recharge_time_s[kh]


def _test(sprt: SPRT, filt: BatchStaticTargetFilter, world: WorldRuns,
          prior_log_odds: np.ndarray, rows: np.ndarray, K: int, found: np.ndarray,
          correct: np.ndarray, n_found: np.ndarray) -> np.ndarray:
    """The SPRT on the team's belief of runs ``rows`` just updated; sequential localisation on
    H1. Returns which of ``rows`` have decided."""
    statistic = sprt.log_statistic(*filt.log_joints(rows), prior_log_odds[rows])
    decision = np.atleast_1d(sprt.decide(np.atleast_1d(statistic)))
    decided = decision == Decision.ABSENT
    present = decision == Decision.PRESENT
    if present.any():
        p_rows = rows[present]
        cells = filt.most_probable_cells(p_rows)
        count = n_found[p_rows]
        found[p_rows, count] = cells
        correct[p_rows, count] = (world.targets(p_rows) == cells[:, None]).any(axis=1)
        n_found[p_rows] = count + 1
        done = count + 1 >= K
        decided[np.flatnonzero(present)[done]] = True
        filt.exclude(p_rows[~done], cells[~done])  # no target there: search again
    return decided


def _record(filt: BatchStaticTargetFilter, rows: np.ndarray, n_read: np.ndarray,
            trace: np.ndarray, snapshots: np.ndarray) -> np.ndarray:
    """Block 0's trace of the belief in presence after each reading of its first runs, and run
    0's belief after the readings of SNAPSHOT_STEPS (before any exclusion, as the SPRT saw it)."""
    traced = rows[rows < trace.shape[1]]
    if traced.size:
        index = n_read[traced] - 1
        while index.max() >= len(trace):
            trace = np.concatenate([trace, np.full_like(trace, np.nan)])
        trace[index, traced] = filt.p_present(traced)
    if rows.size and rows[0] == 0 and int(n_read[0]) in SNAPSHOT_STEPS:
        snapshots[SNAPSHOT_STEPS.index(int(n_read[0]))] = filt.belief(np.array([0]))[0]
    return trace
