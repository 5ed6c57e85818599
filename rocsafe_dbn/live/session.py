"""A live search: the agent's belief, test and next cells, fed real readings one at a time.

:class:`LiveSearch` is the simulation's agent loop (:func:`~rocsafe_dbn.simulation.agent.search_once`)
turned inside out: the readings come from drones in the air instead of a simulated world, and
after each one the session answers what the simulated agent would have done next. The parts
are the simulation's own: the filter the model's structure asks for (the static-target fast
path, the generic exact filter, or the particle filter), the scenario's strategy objects and
its SPRT, with the sequential method for several targets.

Rules (docs/how-to/live-search.md):

- One belief fuses every drone's readings (each with its own sensor CPD). Each reading is one
  slice of the model: a moving target moves once per reading of the team, in time order.
- The log is kept sorted by ``(time_s, arrival)``. A reading without a time is taken at the
  latest time logged so far (it goes last). A reading older than the newest one logged is
  inserted in its place and the session filters again from the last checkpoint before it
  (one every :data:`CHECKPOINT_EVERY` readings), so the state is always that of the sorted
  log: replaying the log gives it back exactly.
- A reading with the same drone, cell, value and time as one already logged is a duplicate
  and is ignored (a reading without a time is never a duplicate).
- The SPRT tests after every reading. On accepting H1 the most probable cell is recorded and,
  until ``target_limit`` cells are, excluded (the belief conditioned on "no target there") and
  the search goes on. The search's decision is final once H0 is accepted or ``target_limit``
  cells are recorded; later readings are still logged and filtered (``p_present`` follows
  them), the decision stays.
- Each drone's next cell is its strategy's choice from the predicted belief, the drone's last
  position and its strategy memory, as in the simulation. Its memory advances when the drone
  reads. Ties are broken with a random stream seeded by ``(seed, drone, readings of that
  drone)``, so a drone's proposal changes only when the belief does, and a replay draws the
  same.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn._atomic import atomic_write_text
from rocsafe_dbn.choices import TargetMethod
from rocsafe_dbn.inference import (
    ExactFilter,
    FilterKind,
    LoweredModel,
    ParticleFilter,
    StaticTargetFilter,
    filter_kind,
)
from rocsafe_dbn.inference.protocol import Filter
from rocsafe_dbn.live.places import CellPlaces, MissionFormat
from rocsafe_dbn.models import TwoTBN, grid_search_model
from rocsafe_dbn.models.builders import PriorShape
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.variables import Role
from rocsafe_dbn.simulation.scenario_types import Scenario
from rocsafe_dbn.sprt import SPRT, Decision, Statistic
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, strategy_parameters

__all__ = ["CHECKPOINT_EVERY", "FORMAT", "LiveReading", "LiveSearch", "LiveState", "LiveUpdate"]

#: The ``format`` member of a saved session.
FORMAT = "rocsafe-dbn live session"
VERSION = 1
#: Readings between two checkpoints a late reading re-filters from.
CHECKPOINT_EVERY = 16


@dataclass(frozen=True)
class LiveReading:
    """One logged reading.

    Attributes
    ----------
    drone:
        Index of the drone that read.
    cell:
        Flat index of the cell it read (its position then).
    reading:
        The binary reading, 0 or 1.
    time_s:
        When it was read, seconds on the operator's clock (a reading given without a time
        gets the latest time logged before it).
    arrival:
        Order of arrival (0, 1, ...): breaks ties of time.
    timed:
        Whether the time was given (only a timed reading can be a duplicate).
    evidence:
        The model's other evidence of that slice, ``(name, state index)`` pairs (a GPS
        reading of a drone whose own position is uncertain); empty for most models.
    """

    drone: int
    cell: int
    reading: int
    time_s: float
    arrival: int
    timed: bool = True
    evidence: tuple[tuple[str, int], ...] = ()

    @property
    def key(self) -> tuple[float, int]:
        """Where it goes in the log."""
        return (self.time_s, self.arrival)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"drone": self.drone, "cell": self.cell, "reading": self.reading,
                               "time_s": self.time_s, "arrival": self.arrival, "timed": self.timed}
        if self.evidence:
            out["evidence"] = dict(self.evidence)
        return out


@dataclass(frozen=True)
class LiveState:
    """The session after the readings logged so far.

    Attributes
    ----------
    readings:
        Readings in the log.
    p_present:
        ``P(target present | readings)`` as the SPRT tested it after the last reading: before
        a cell it accepted is excluded (as the simulation's traces record it), so the line
        that records a cell shows the belief that crossed the threshold.
    most_probable_cell:
        The most probable cell as tested (what H1 returns).
    decision:
        ``CONTINUE`` while the search goes on, ``ABSENT`` once H0 is accepted, ``PRESENT``
        once ``target_limit`` cells are recorded.
    found:
        The cells recorded so far, in order.
    decided_at:
        Readings logged when the decision was reached (None: not yet).
    positions:
        Each drone's cell: where it last read (its start before).
    next_cells:
        Each drone's next cell.
    belief:
        ``(n + 1,)`` filtered belief over the target, ``absent`` last, after any exclusion
        (what the next cells are chosen from).
    """

    readings: int
    p_present: float
    most_probable_cell: int
    decision: Decision
    found: tuple[int, ...]
    decided_at: int | None
    positions: tuple[int, ...]
    next_cells: tuple[int, ...]
    belief: np.ndarray = field(repr=False)

    def to_json(self, belief: bool = True) -> dict[str, Any]:
        """Plain values (``decision`` as ``"continue"``, ``"present"`` or ``"absent"``)."""
        out: dict[str, Any] = {
            "readings": self.readings, "p_present": self.p_present,
            "most_probable_cell": self.most_probable_cell, "decision": self.decision.name.lower(),
            "found": list(self.found), "decided_at": self.decided_at,
            "positions": list(self.positions), "next_cells": list(self.next_cells),
        }
        if belief:
            out["belief"] = self.belief.tolist()
        return out


@dataclass(frozen=True)
class LiveUpdate:
    """What :meth:`LiveSearch.observe` answers.

    Attributes
    ----------
    state:
        The session after the reading.
    next:
        ``{drone: cell}``: the next cell of the drone that read and of every drone whose next
        cell changed.
    duplicate:
        The reading was a duplicate and was ignored (nothing changed).
    late:
        The reading was older than the newest logged one (the session filtered again).
    """

    state: LiveState
    next: dict[int, int]
    duplicate: bool = False
    late: bool = False

    def to_json(self, belief: bool = False) -> dict[str, Any]:
        """The state's values with ``next`` (keys as strings, as JSON has them),
        ``duplicate`` and ``late``."""
        return {**self.state.to_json(belief=belief),
                "next": {str(k): v for k, v in sorted(self.next.items())},
                "duplicate": self.duplicate, "late": self.late}


@dataclass
class _Drone:
    """One drone's part of the mutable state."""

    position: int
    memory: np.ndarray  # its strategy memory after its last reading
    reads: int = 0
    proposal: int = -1


@dataclass
class _Run:
    """Everything the readings change: copied whole at a checkpoint."""

    filt: Filter
    drones: list[_Drone]
    found: list[int]
    decision: Decision
    decided_at: int | None
    applied: int = 0  # readings of the log applied
    tested: tuple[float, int] | None = None  # (p_present, most probable cell) as last tested


class LiveSearch:
    """A search fed real readings (see the module docstring for the rules).

    Parameters
    ----------
    model:
        The agents' declared search model: a hypothesis on one target variable and a layout
        of one agent (every drone's readings are that agent's) or of one agent per drone.
    strategies:
        One strategy for every drone, or one for all (the simulation's strategy objects,
        :func:`~rocsafe_dbn.strategies.make_strategy`).
    sprt:
        The stopping rule.
    starts:
        Each drone's start cell (flat index or ``(row, col)``): its number of drones.
    target_limit:
        At most this many cells are recorded (the sequential method); 1: a single target.
    filter:
        The filter; ``None`` chooses it from the model's structure
        (:func:`~rocsafe_dbn.inference.filter_kind`).
    particles:
        Particles of the particle filter.
    seed:
        Seeds the strategies' tie-breaks and the particle filter.

    Examples
    --------
    >>> from rocsafe_dbn.models import search_model
    >>> from rocsafe_dbn.strategies import make_strategy
    >>> model = search_model(3, 3, fpr=0.2, fnr=0.15)
    >>> live = LiveSearch(model, make_strategy("sweep", model.layout.grid), SPRT(0.1, 0.15), [0])
    >>> update = live.observe(0, 0, 1, time_s=12.0)
    >>> round(update.state.p_present, 4), update.next  # (1/18*0.85 + 8/18*0.2) / (that + 0.5*0.2)
    (0.5765, {0: 1})
    """

    def __init__(self, model: TwoTBN, strategies: Strategy | Sequence[Strategy], sprt: SPRT,
                 starts: Sequence[int | tuple[int, int]], *, target_limit: int = 1,
                 filter: FilterKind | None = None, particles: int = 1000, seed: int = 0) -> None:
        layout, hypothesis = model.layout, model.hypothesis
        if layout is None or hypothesis is None or len(hypothesis.variables) != 1:
            raise ValueError(f"model {model.name!r} is not a search model: it needs a hypothesis "
                             "on one target variable and an agent layout")
        self.model = model
        self.grid: Grid = layout.grid
        if len(starts) < 1:
            raise ValueError("starts: give each drone's start cell (at least one drone)")
        self.starts = tuple(self.grid.index(s) for s in starts)
        n_drones = len(self.starts)
        if len(layout.actions) not in (1, n_drones):
            raise ValueError(f"model {model.name!r} declares {len(layout.actions)} agents for "
                             f"{n_drones} drones: give a model of one agent or of one per drone")
        self.extra_evidence = tuple(e for e in model.names(Role.EVIDENCE) if e not in layout.readings)
        if self.extra_evidence and (n_drones > 1 or len(layout.actions) > 1):
            raise ValueError(f"model {model.name!r} reads {list(self.extra_evidence)} besides the "
                             "target readings: several drones share binary readings at known cells "
                             "only; follow one drone with this model")
        if isinstance(strategies, Sequence):
            self.strategies = tuple(strategies)
        else:
            self.strategies = (strategies,) * n_drones
        if len(self.strategies) != n_drones:
            raise ValueError(f"strategies: {len(self.strategies)} given for {n_drones} drones")
        for s in self.strategies:
            if s.grid.n_cells != self.grid.n_cells:
                raise ValueError(f"strategy {s.name.value!r} is on a grid of {s.grid.n_cells} "
                                 f"cells, the model on one of {self.grid.n_cells}")
        bad = isinstance(target_limit, bool) or not isinstance(target_limit, int)
        if bad or target_limit < 1:
            raise ValueError(f"target_limit must be a positive integer, got {target_limit!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.sprt = sprt
        self.target_limit = target_limit
        self.filter_kind = filter or filter_kind(model)
        if self.filter_kind is FilterKind.STATIC_TARGET and filter_kind(model) is not FilterKind.STATIC_TARGET:
            raise ValueError(f"model {model.name!r} does not fit the static-target fast path "
                             "(a static single target and known positions)")
        self.particles = int(particles)
        self.seed = seed
        self._log: list[LiveReading] = []
        self._seen: set[tuple[Any, ...]] = set()
        self._run = self._fresh()
        self._checkpoints: list[_Run] = [self._copy(self._run)]

    # ---- building -----------------------------------------------------------------------

    @classmethod
    def from_scenario(cls, scenario: Scenario, team: str | None = None,
                      starts: Sequence[int | tuple[int, int]] | None = None,
                      seed: int | None = None) -> LiveSearch:
        """The session a built scenario describes: its first team (or ``team``, a label),
        that team's agents' model, sensors, strategies and starts, the scenario's SPRT,
        filter, target limit and seed.

        A drone whose start the configuration leaves random (no ``[[agent]] start``) starts
        at cell 0 unless ``starts`` gives it.

        Raises
        ------
        ValueError
            For the occupancy method (no single belief to follow), a Gaussian prior (the
            simulation centres it on the simulated target), or several drones on a model with
            evidence besides the target readings.
        """
        if scenario.method is TargetMethod.OCCUPANCY:
            raise ValueError('search.method = "occupancy" has no live session (it keeps no belief '
                             'over one target\'s cell); use "sequential"')
        if scenario.prior.shape is PriorShape.GAUSSIAN:
            raise ValueError('model.prior = "gaussian" is centred on the simulated target; a live '
                             'session takes the model\'s own prior ("uniform", or a [model] file)')
        chosen = scenario.teams[0] if team is None else scenario.team(team)
        models = scenario.models_of(chosen)
        agents = models.agents
        if all(m is agents[0] for m in agents):
            model = agents[0]
        else:  # drones with different sensors: one model with an agent per drone
            model = grid_search_model(models.grid, list(chosen.sensors), scenario.prior.p_present,
                                      motion=scenario.target_motion)
        if starts is None:
            starts = [int(s) if s >= 0 else 0 for s in chosen.starts]
        elif len(starts) != chosen.size:
            raise ValueError(f"starts: {len(starts)} given for a team of {chosen.size} drones")
        return cls(model, [scenario.strategy(s) for s in chosen.strategies], scenario.sprt, starts,
                   target_limit=scenario.target_limit, filter=models.filter,
                   particles=models.particles, seed=scenario.run.seed if seed is None else seed)

    @property
    def n_drones(self) -> int:
        return len(self.starts)

    def _agent(self, drone: int) -> int:
        assert self.model.layout is not None
        return drone if len(self.model.layout.actions) > 1 else 0

    def _new_filter(self) -> Filter:
        layout = self.model.layout
        assert layout is not None
        initial = {loc: self.starts[min(i, self.n_drones - 1)] for i, loc in enumerate(layout.locations)}
        if self.filter_kind is FilterKind.STATIC_TARGET:
            return StaticTargetFilter(self.model)
        if self.filter_kind is FilterKind.PARTICLE:
            rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(2,)))
            return ParticleFilter(self.model, self.particles, rng, initial=initial)  # type: ignore[return-value]
        return ExactFilter(self.model, initial=initial)

    def _fresh(self) -> _Run:
        drones = [_Drone(position=s, memory=np.zeros(0, dtype=np.int64)) for s in self.starts]
        # Drones of one strategy join it together (several sweepers space out along its path).
        groups: dict[int, list[int]] = {}
        for d, s in enumerate(self.strategies):
            groups.setdefault(id(s), []).append(d)
        for g, members in enumerate(groups.values()):
            strategy = self.strategies[members[0]]
            rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(1, g)))
            positions = np.array([[self.starts[d] for d in members]], dtype=np.int64)
            memory = strategy.initial_memory(positions, rng)
            for k, d in enumerate(members):
                drones[d].memory = np.asarray(memory[0, k], dtype=np.int64).copy()
        run = _Run(filt=self._new_filter(), drones=drones, found=[], decision=Decision.CONTINUE,
                   decided_at=None)
        self._propose(run)
        return run

    def _copy(self, run: _Run) -> _Run:
        # The model and its lowered arrays never change: shared, not copied.
        memo: dict[int, Any] = {}
        for value in vars(run.filt).values():
            if isinstance(value, TwoTBN | LoweredModel | Grid):
                memo[id(value)] = value
        return copy.deepcopy(run, memo)

    # ---- readings -----------------------------------------------------------------------

    def observe(self, drone: int, cell: int | tuple[int, int], reading: int,
                time_s: float | None = None, evidence: Mapping[str, int | str] | None = None) -> LiveUpdate:
        """Log drone ``drone``'s reading ``reading`` at ``cell`` taken at ``time_s`` and
        answer the state after it (see the module docstring for late and duplicate readings).

        ``evidence`` gives the model's other evidence variables of the slice, by name (state
        index or name), when it declares any (:attr:`extra_evidence`: a GPS reading, say);
        ``cell`` is then the cell the drone was sent to.

        Raises
        ------
        ValueError
            For a drone, cell, reading or time out of range (the session is unchanged).
        """
        if isinstance(drone, bool) or not isinstance(drone, int | np.integer) or not 0 <= drone < self.n_drones:
            raise ValueError(f"drone must be a drone index 0..{self.n_drones - 1}, got {drone!r}")
        index = self.grid.index(cell)
        if isinstance(reading, bool):
            reading = int(reading)
        if not isinstance(reading, int | np.integer) or reading not in (0, 1):
            raise ValueError(f"reading must be 0 or 1, got {reading!r}")
        if time_s is not None:
            if isinstance(time_s, bool) or not isinstance(time_s, int | float | np.floating) \
                    or not math.isfinite(float(time_s)):
                raise ValueError(f"time_s must be a finite number of seconds, got {time_s!r}")
            time_s = float(time_s)
        drone, reading = int(drone), int(reading)
        extra = self._evidence(evidence)
        before = self._run.drones
        previous = [d.proposal for d in before]
        if time_s is not None and (drone, index, reading, time_s, extra) in self._seen:
            return LiveUpdate(self.state(), {}, duplicate=True)
        latest = self._log[-1].time_s if self._log else 0.0
        entry = LiveReading(drone, index, reading, latest if time_s is None else time_s,
                            len(self._log), timed=time_s is not None, evidence=extra)
        late = bool(self._log) and entry.key < self._log[-1].key
        self._insert(entry)
        now = [d.proposal for d in self._run.drones]
        changed = {d: c for d, c in enumerate(now) if c != previous[d] or d == drone}
        return LiveUpdate(self.state(), changed, late=late)

    def _evidence(self, given: Mapping[str, int | str] | None) -> tuple[tuple[str, int], ...]:
        """``given`` as ``(name, state index)`` pairs in the model's order, checked."""
        given = dict(given or {})
        if set(given) != set(self.extra_evidence):
            wanted = ", ".join(self.extra_evidence) or "none"
            raise ValueError(f"evidence must give the model's other evidence variables ({wanted}), "
                             f"got {sorted(given) or 'none'}")
        out = []
        for name in self.extra_evidence:
            states = self.model.by_name[name].states
            value = given[name]
            if isinstance(value, str) and value in states:
                out.append((name, states.index(value)))
            elif isinstance(value, int | np.integer) and not isinstance(value, bool) and 0 <= value < len(states):
                out.append((name, int(value)))
            else:
                raise ValueError(f"evidence {name} must be a state index 0..{len(states) - 1} or a "
                                 f"state name, got {value!r}")
        return tuple(out)

    def _insert(self, entry: LiveReading) -> None:
        if entry.timed:
            self._seen.add((entry.drone, entry.cell, entry.reading, entry.time_s, entry.evidence))
        position = len(self._log)
        while position > 0 and self._log[position - 1].key > entry.key:
            position -= 1
        self._log.insert(position, entry)
        if position < self._run.applied:  # late: filter again from the checkpoint before it
            self._restore(position)
        try:
            self._catch_up()
        except ValueError as error:  # the model gives the reading no probability: refuse it whole
            self._seen.discard((entry.drone, entry.cell, entry.reading, entry.time_s, entry.evidence))
            del self._log[position]
            self._restore(position)
            self._catch_up()
            raise ValueError(f"reading refused: {error}") from None

    def _restore(self, position: int) -> None:
        """Go back to the last checkpoint before log position ``position``."""
        k = position // CHECKPOINT_EVERY
        del self._checkpoints[k + 1:]
        self._run = self._copy(self._checkpoints[k])

    def _catch_up(self) -> None:
        run = self._run
        while run.applied < len(self._log):
            self._apply(run, self._log[run.applied])
            run.applied += 1
            if run.applied % CHECKPOINT_EVERY == 0 and len(self._checkpoints) == run.applied // CHECKPOINT_EVERY:
                self._checkpoints.append(self._copy(run))
        self._propose(run)

    def _apply(self, run: _Run, entry: LiveReading) -> None:
        drone = run.drones[entry.drone]
        # The drone took its move: its memory advances as its strategy's choice from the
        # belief it had (what it was proposed, whether or not it flew there).
        _, drone.memory = self._choose(run, entry.drone)
        drone.position = entry.cell
        drone.reads += 1
        if entry.evidence:  # one drone: its action, its reading and the model's other evidence
            layout = self.model.layout
            assert layout is not None
            run.filt.step({layout.actions[0]: entry.cell},
                          {layout.readings[0]: entry.reading, **dict(entry.evidence)})
        else:
            run.filt.update(entry.cell, entry.reading, agent=self._agent(entry.drone))
        run.tested = (float(run.filt.p_present), int(run.filt.most_probable_cell))
        if run.decision is not Decision.CONTINUE:
            return  # the decision is final; the belief still follows the readings
        decision = Decision(int(self.sprt.decide_filter(run.filt)))  # one filter: a scalar
        if decision is Decision.ABSENT:
            run.decision, run.decided_at = decision, run.applied + 1
        elif decision is Decision.PRESENT:
            best = run.filt.most_probable_cell
            run.found.append(best)
            if len(run.found) >= self.target_limit:
                run.decision, run.decided_at = decision, run.applied + 1
            else:
                run.filt.exclude(best)

    def _choose(self, run: _Run, d: int) -> tuple[int, np.ndarray]:
        drone = run.drones[d]
        belief = run.filt.predicted_belief()
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(0, d, drone.reads)))
        cells, memory = self.strategies[d].select(
            np.asarray(belief, dtype=float)[None, None, :], np.array([[drone.position]], dtype=np.int64),
            drone.memory.reshape(1, 1, -1), rng)
        return int(cells[0, 0]), np.asarray(memory[0, 0], dtype=np.int64).copy()

    def _propose(self, run: _Run) -> None:
        # Each reading changes the belief, so every drone's next cell is chosen again (once
        # after a batch of readings: only the last belief's choice is shown).
        for d, drone in enumerate(run.drones):
            drone.proposal = self._choose(run, d)[0]

    # ---- read-outs ----------------------------------------------------------------------

    def state(self) -> LiveState:
        """The session after every logged reading."""
        run = self._run
        p_present, best = run.tested or (float(run.filt.p_present), int(run.filt.most_probable_cell))
        return LiveState(
            readings=len(self._log),
            p_present=p_present,
            most_probable_cell=best,
            decision=run.decision,
            found=tuple(run.found),
            decided_at=run.decided_at,
            positions=tuple(d.position for d in run.drones),
            next_cells=tuple(d.proposal for d in run.drones),
            belief=np.asarray(run.filt.belief, dtype=float).copy(),
        )

    @property
    def log(self) -> tuple[LiveReading, ...]:
        """Every reading logged, in time order (ties: arrival)."""
        return tuple(self._log)

    def next_cell(self, drone: int) -> int:
        """Drone ``drone``'s next cell."""
        if not 0 <= drone < self.n_drones:
            raise ValueError(f"drone must be a drone index 0..{self.n_drones - 1}, got {drone!r}")
        return self._run.drones[drone].proposal

    def next_mission(self, drone: int, path: str | Path, places: CellPlaces,
                     format: MissionFormat | str = MissionFormat.WPL, **options: Any) -> Path:
        """Write drone ``drone``'s next cell as a one-item mission file (``format`` ``"wpl"``
        or ``"qgc"``) at ``path``; ``places`` are the surveyed waypoints of the cells, and
        ``options`` those of :meth:`~rocsafe_dbn.live.places.CellPlaces.write_mission`
        (``home``, ``altitude_m``, ``speed_m_s``, ``hold_s``, ``home_altitude_m``)."""
        return places.write_mission(self.next_cell(drone), path, format, **options)

    # ---- saving -------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """The session as plain values: what it was built from, its log, and its state (for
        readers: :meth:`from_json` rebuilds the state by replaying the log)."""
        strategies = []
        for s in self.strategies:
            params = {}
            for name in strategy_parameters(s.name):
                value = getattr(s, name)
                params[name] = value.tolist() if isinstance(value, np.ndarray) else value
            strategies.append({"name": s.name.value, **params})
        return {
            "format": FORMAT, "version": VERSION,
            "model": self.model.to_dict(),
            "strategies": strategies,
            "sprt": {"alpha": self.sprt.alpha, "beta": self.sprt.beta,
                     "statistic": self.sprt.statistic.value},
            "starts": list(self.starts), "target_limit": self.target_limit,
            "filter": self.filter_kind.value, "particles": self.particles, "seed": self.seed,
            "log": [r.to_json() for r in self._log],
            "state": self.state().to_json(),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> LiveSearch:
        """The session :meth:`to_json` described, its log replayed."""
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            raise ValueError(f"not a saved live session (its format member is not {FORMAT!r})")
        if data.get("version") != VERSION:
            raise ValueError(f"live session version {data.get('version')!r}; this release reads {VERSION}")
        try:
            model = TwoTBN.from_dict(data["model"])
            assert model.layout is not None
            strategies = []
            built: dict[str, Strategy] = {}  # drones of one strategy share it (they join it together)
            for entry in data["strategies"]:
                key = json.dumps(entry, sort_keys=True)
                if key not in built:
                    params = {k: (np.asarray(v, dtype=np.int64) if k == "path" and v is not None else v)
                              for k, v in entry.items() if k != "name"}
                    built[key] = make_strategy(StrategyName(entry["name"]), model.layout.grid, **params)
                strategies.append(built[key])
            sprt = SPRT(data["sprt"]["alpha"], data["sprt"]["beta"], Statistic(data["sprt"]["statistic"]))
            live = cls(model, strategies, sprt, data["starts"], target_limit=data["target_limit"],
                       filter=FilterKind(data["filter"]), particles=data["particles"], seed=data["seed"])
            log = [LiveReading(int(r["drone"]), int(r["cell"]), int(r["reading"]), float(r["time_s"]),
                               int(r["arrival"]), timed=bool(r["timed"]),
                               evidence=live._evidence(r.get("evidence"))) for r in data["log"]]
        except (KeyError, TypeError, AssertionError) as error:
            raise ValueError(f"a saved live session is missing or mistypes {error}") from None
        live._replay(log)
        return live

    def _replay(self, log: list[LiveReading]) -> None:
        for entry in log:
            if not (0 <= entry.drone < self.n_drones and 0 <= entry.cell < self.grid.n_cells
                    and entry.reading in (0, 1) and math.isfinite(entry.time_s)):
                raise ValueError(f"a saved live session logs a reading out of range: {entry}")
            self._log.append(entry)
            if entry.timed:
                self._seen.add((entry.drone, entry.cell, entry.reading, entry.time_s, entry.evidence))
        self._log.sort(key=lambda r: r.key)
        self._catch_up()

    def save(self, path: str | Path) -> None:
        """Write the session to ``path`` (strict JSON, written whole)."""
        atomic_write_text(path, strict_json.dumps(self.to_json()) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> LiveSearch:
        """The session saved at ``path``, its log replayed."""
        text = Path(path).read_text(encoding="utf-8")
        try:
            data = json.loads(text)
        except ValueError as error:
            raise ValueError(f"{path}: not JSON ({error})") from None
        try:
            return cls.from_json(data)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None

    def replayed(self) -> LiveSearch:
        """A new session fed this one's log in time order: it has the same state."""
        return LiveSearch.from_json({**self.to_json(), "state": None})
