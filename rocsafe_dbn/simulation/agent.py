"""One search, one run at a time: the readable reference of the engine.

Both sides are declared models, kept apart as a testbed should:

- a :class:`World` is a declared world model (the truth: targets, their motion, the *true*
  sensor), forward-sampled by :class:`~rocsafe_dbn.inference.ForwardSampler`, the same sampler
  the engine draws its worlds with; nothing else sees its targets;
- an :class:`Agent` holds what the searcher knows: its own declared search model (a prior,
  perhaps a motion model, its *modelled* sensor, which may differ from the truth), a
  move-selection strategy and an SPRT. Its filter is chosen from the model's structure
  (:attr:`Agent.filter_kind`): the O(1) grid fast path for a static single target with a known
  position, the generic exact filter otherwise;
- :func:`search_once` is the agent loop. Slice 0 holds the prior and no reading. Each step the
  strategy chooses a cell from the *predicted* belief ``P(target_t | readings so far)``, the
  world takes its next slice (a moving target moves, then the drone reads where it really
  is), the agent's filter applies the evidence and the SPRT tests. On accepting H1 the most
  probable cell is recorded (correct when a target is in it at that step), the belief is
  conditioned on "no target there" and the search goes on (the sequential method), until the
  SPRT accepts H0 or ``max_targets`` cells are recorded.

This loop does per run what the vectorised engine (:mod:`rocsafe_dbn.simulation.engine`) does
for thousands of runs at once; the tests check that the two agree in distribution.

Examples
--------
>>> import numpy as np
>>> from rocsafe_dbn.models import Grid
>>> grid = Grid.lattice(3, 3)
>>> world = World(grid, targets=(4,), fpr=0.2, fnr=0.15)
>>> agent = Agent.build(grid, "saccadic", fpr=0.2, fnr=0.15)
>>> result = search_once(world, agent, start=0, rng=np.random.default_rng(1))
>>> result.ttd == len(result.cells) == len(result.p_present), agent.filter_kind.value
(True, 'grid')
"""

from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rocsafe_dbn.inference import (
    ExactFilter,
    FilterKind,
    ForwardSampler,
    StaticTargetFilter,
    filter_kind,
)
from rocsafe_dbn.inference.protocol import Filter
from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    PriorShape,
    RandomWalk,
    TabularCPD,
    TwoTBN,
    grid_search_model,
    world_model,
)
from rocsafe_dbn.models.sensors import SensorRates
from rocsafe_dbn.models.variables import Role
from rocsafe_dbn.simulation.scenario_types import Scenario
from rocsafe_dbn.sprt import SPRT, Decision, Statistic
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, select_one

__all__ = ["Agent", "SearchResult", "World", "agent_from_config", "search_once", "world_from_config"]


@dataclass(frozen=True, eq=False)
class World:
    """The truth of one run: a declared world model, sampled forward.

    ``World(grid, targets, fpr, fnr)`` is the source's static world with the targets in the
    given cells (flat indices, distinct; empty: no target) and a binary sensor of true rates
    ``(fpr, fnr)``; :meth:`from_model` takes any declared world (a moving target, a noisy own
    position, a battery, a radiation source).
    """

    grid: Grid
    targets: tuple[int, ...] = ()
    fpr: float = 0.0
    fnr: float = 0.0
    model: TwoTBN = field(default=None, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.model is None:
            targets = tuple(self.grid.index(int(t)) for t in self.targets)
            if len(set(targets)) != len(targets):
                raise ValueError(f"world targets must be distinct cells, got {targets}")
            model = world_model(self.grid, [SensorRates(self.fpr, self.fnr)], len(targets))
            assert model.hypothesis is not None
            n = self.grid.n_cells
            for name, cell in zip(model.hypothesis.variables, targets):
                point = np.zeros(n + 1)
                point[cell] = 1.0
                model = model.with_cpd(TabularCPD(name, (), point), network="initial")
            object.__setattr__(self, "targets", targets)
            object.__setattr__(self, "model", model)
        if self.model.layout is None or self.model.hypothesis is None:
            raise ValueError(f"world model {self.model.name!r} needs a hypothesis and an agent layout")
        object.__setattr__(self, "_sampler", ForwardSampler(self.model))

    @classmethod
    def from_model(cls, model: TwoTBN) -> World:
        """A world that is any declared model with a hypothesis and one agent's layout."""
        if model.layout is None:
            raise ValueError(f"world model {model.name!r} declares no agent layout")
        return cls(model.layout.grid, model=model)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> World:
        """The world of a built scenario (its first team's), as the engine samples it."""
        return cls.from_model(scenario.models[0].world)

    @property
    def sampler(self) -> ForwardSampler:
        return self._sampler  # type: ignore[attr-defined,no-any-return]

    def target_cells(self, state: dict[str, np.ndarray]) -> tuple[int, ...]:
        """The cells holding a target in a sampled slice (absent targets left out)."""
        assert self.model.hypothesis is not None
        absent = self.model.hypothesis.absent
        cells = (int(state[name][0]) for name in self.model.hypothesis.variables)
        return tuple(c for c in cells if c != absent)


@dataclass(frozen=True, eq=False)
class Agent:
    """What the searcher knows and how it decides; it never sees a :class:`World`'s targets.

    Attributes
    ----------
    model:
        The agent's declared search model: a :class:`~rocsafe_dbn.models.TwoTBN` with a
        :class:`~rocsafe_dbn.models.Hypothesis` (a presence question about one target variable)
        and a :class:`~rocsafe_dbn.models.SearchLayout` of one agent.
    strategy:
        Move selection (any :class:`~rocsafe_dbn.strategies.Strategy`).
    sprt:
        The stopping rule.
    max_targets:
        At most this many cells are returned; 1 is the single-target search.
    filter:
        ``None`` chooses the filter from the model's structure; ``FilterKind.EXACT`` forces
        the generic exact filter (which gives the fast path's records on a static model).
    """

    model: TwoTBN
    strategy: Strategy
    sprt: SPRT
    max_targets: int = 1
    filter: FilterKind | None = None

    def __post_init__(self) -> None:
        bad = isinstance(self.max_targets, bool) or not isinstance(self.max_targets, int)
        if bad or self.max_targets < 1:
            raise ValueError(f"max_targets must be a positive integer, got {self.max_targets!r}")
        layout, hypothesis = self.model.layout, self.model.hypothesis
        if layout is None or hypothesis is None or len(hypothesis.variables) != 1:
            raise ValueError(f"model {self.model.name!r} is not a search model: it needs a "
                             "hypothesis on one target variable and an agent layout")
        if len(layout.actions) != 1:
            raise ValueError(f"an Agent searches with a one-agent model; {self.model.name!r} "
                             f"declares {len(layout.actions)}")
        if layout.grid.n_cells != self.strategy.grid.n_cells:
            raise ValueError("the agent's model and strategy must be on the same grid")
        if self.filter is FilterKind.GRID and filter_kind(self.model) is not FilterKind.GRID:
            raise ValueError(f"model {self.model.name!r} does not fit the grid fast path "
                             "(a static single target and a known position)")

    @property
    def filter_kind(self) -> FilterKind:
        """The filter this agent runs: forced by :attr:`filter`, else from the model."""
        return self.filter or filter_kind(self.model)

    def new_filter(self, start: int) -> Filter:
        """A fresh filter of the agent's model with the drone at cell ``start``."""
        if self.filter_kind is FilterKind.GRID:
            return StaticTargetFilter(self.model)
        assert self.model.layout is not None
        return ExactFilter(self.model, initial={self.model.layout.locations[0]: start})

    @classmethod
    def build(
        cls,
        grid: Grid,
        strategy: str | StrategyName,
        fpr: float,
        fnr: float,
        *,
        p_present: float = 0.5,
        prior: PriorShape | str = PriorShape.UNIFORM,
        prior_mean: tuple[float, float] | None = None,
        prior_variance: float = 3.0,
        motion: RandomWalk | None = None,
        sprt: SPRT | None = None,
        max_targets: int = 1,
        filter: FilterKind | None = None,
        **strategy_params: Any,
    ) -> Agent:
        """An agent with modelled sensor ``(fpr, fnr)``, the given prior, motion and strategy.

        ``sprt`` defaults to ``SPRT(alpha=0.1, beta=0.15)`` on the posterior statistic;
        ``strategy_params`` go to :func:`~rocsafe_dbn.strategies.make_strategy`.
        """
        model = grid_search_model(
            grid, [BinarySensor(fpr, fnr)], p_present, prior,
            prior_mean=prior_mean, prior_variance=prior_variance, motion=motion,
        )
        return cls(
            model=model,
            strategy=make_strategy(strategy, grid, **strategy_params),
            sprt=SPRT(0.1, 0.15, Statistic.POSTERIOR) if sprt is None else sprt,
            max_targets=max_targets,
            filter=filter,
        )


    @classmethod
    def from_scenario(cls, scenario: Scenario, strategy: str | StrategyName,
                      world: World | None = None) -> Agent:
        """The agent a built scenario describes, with the model the engine gives agent 0.

        The strategy is the scenario's (built with it when a team uses it). The Gaussian prior
        is centred on the world's first target, so it needs ``world`` (the experimenter's prior
        knowledge, not something the agent observes).
        """
        name = StrategyName(strategy)
        model = scenario.models[0].agents[0]
        grid = scenario.grid
        if scenario.prior.shape is PriorShape.GAUSSIAN:
            if world is None or not world.targets:
                raise ValueError("a gaussian prior is centred on the world's first target: pass a world with one")
            row, col = grid.coordinates[world.targets[0]]
            model = grid_search_model(
                grid, [scenario.teams[0].sensors[0]], scenario.prior.p_present, PriorShape.GAUSSIAN,
                prior_mean=(float(row), float(col)), prior_variance=scenario.prior.variance,
                motion=scenario.target_motion)
        return cls(
            model=model,
            strategy=scenario.strategy(name),
            sprt=scenario.sprt,
            max_targets=scenario.target_limit,
        )


@dataclass(frozen=True, eq=False)
class SearchResult:
    """One search. ``T`` is the number of readings taken (the time to decision).

    Attributes
    ----------
    ttd:
        Readings taken, ``T`` (all of them, over every sequential search).
    found:
        Returned cells in the order they were accepted (distinct; empty: concluded absent).
    correct:
        For each returned cell, whether a target was in it when it was returned.
    decision:
        How the search ended: ``ABSENT`` (H0 accepted), ``PRESENT`` (``max_targets`` cells
        recorded) or ``CONTINUE`` (stopped undecided by ``max_steps``).
    distance:
        Travel in cell units (Euclidean, start cell to each read cell in turn).
    cells, readings:
        ``(T,)`` int64 read cells and ``(T,)`` int8 readings.
    p_present:
        ``(T,)`` belief in presence after each reading, before any conditioning on a recorded
        cell (so a trace reaches the threshold where the test stopped).
    targets:
        ``(T, K)`` the world's target cells at each step (-1 where absent): the truth, for plots.
    """

    ttd: int
    found: tuple[int, ...]
    correct: tuple[bool, ...]
    decision: Decision
    distance: float
    cells: np.ndarray
    readings: np.ndarray
    p_present: np.ndarray
    targets: np.ndarray

    @property
    def truncated(self) -> bool:
        return self.decision is Decision.CONTINUE


def search_once(
    world: World,
    agent: Agent,
    start: int,
    rng: np.random.Generator,
    max_steps: int = 20_000,
    observer: Any = None,
) -> SearchResult:
    """Run one search of ``agent`` in ``world`` from cell ``start`` (see the module docstring).

    ``observer``, if given, is called after every step with ``(step, filter, state)``: the
    agent's filter and the world's slice (for notebooks that plot belief against truth).
    The SPRT keeps the original prior odds, so the likelihood statistic stays Wald's ratio
    against the prior.
    """
    world_layout, layout = world.model.layout, agent.model.layout
    assert world_layout is not None and layout is not None
    grid = world.grid
    if grid.n_cells != layout.grid.n_cells:
        raise ValueError("world and agent are on different grids")
    position = grid.index(int(start))
    state = world.sampler.initial(1, rng, fixed={world_layout.locations[0]: position})
    filt = agent.new_filter(position)
    extra = [e for e in agent.model.names(Role.EVIDENCE) if e != layout.readings[0]]
    memory = None
    found: list[int] = []
    correct: list[bool] = []
    cells: list[int] = []
    readings: list[int] = []
    trace: list[float] = []
    truth: list[tuple[int, ...]] = []
    distance = 0.0
    decision = Decision.CONTINUE
    while len(cells) < max_steps:
        belief = filt.predicted_belief()
        cell, memory = select_one(agent.strategy, belief, position, rng, memory)
        distance += float(grid.distance(np.array(position), np.array(cell)))
        position = cell
        state = world.sampler.step(state, {world_layout.actions[0]: [cell]}, rng)
        reading = int(state[world_layout.readings[0]][0])
        evidence = {layout.readings[0]: reading, **{e: int(state[e][0]) for e in extra}}
        filt.step({layout.actions[0]: cell}, evidence)
        cells.append(cell)
        readings.append(reading)
        trace.append(float(filt.p_present))
        now_targets = world.target_cells(state)
        truth.append(now_targets)
        if observer is not None:
            observer(len(cells), filt, state)
        decision = Decision(int(agent.sprt.decide_filter(filt)))  # one filter: a scalar
        if decision is Decision.ABSENT:
            break
        if decision is Decision.PRESENT:
            best = filt.most_probable_cell
            found.append(best)
            correct.append(best in now_targets)
            if len(found) >= agent.max_targets:
                break
            filt.exclude(best)
            decision = Decision.CONTINUE
    width = max((len(t) for t in truth), default=0)
    return SearchResult(
        ttd=len(cells),
        found=tuple(found),
        correct=tuple(correct),
        decision=decision,
        distance=distance,
        cells=np.array(cells, dtype=np.int64),
        readings=np.array(readings, dtype=np.int8),
        p_present=np.array(trace, dtype=float),
        targets=np.array([list(t) + [-1] * (width - len(t)) for t in truth], dtype=np.int64).reshape(
            len(truth), width),
    )


def agent_from_config(
    config: Any, strategy: str | StrategyName, world: World | None = None
) -> Agent:
    """Deprecated: ``Agent.from_scenario(build_scenario(config), strategy, world)``."""
    warnings.warn("agent_from_config is deprecated; use "
                  "Agent.from_scenario(build_scenario(config), strategy, world)",
                  DeprecationWarning, stacklevel=2)
    return Agent.from_scenario(_built(config.with_strategies([StrategyName(strategy).value])),
                               strategy, world)


def world_from_config(config: Any) -> World:
    """Deprecated: ``World.from_scenario(build_scenario(config))``."""
    warnings.warn("world_from_config is deprecated; use World.from_scenario(build_scenario(config))",
                  DeprecationWarning, stacklevel=2)
    return World.from_scenario(_built(config))


def _built(config: Any) -> Scenario:
    # The deprecated entry points take an ExperimentConfig. The builder is looked up when they are
    # called, so that this module, below the builder, never imports it (nor the configuration).
    builder = importlib.import_module("rocsafe_dbn.simulation.scenario")
    return builder.build_scenario(config)  # type: ignore[no-any-return]
