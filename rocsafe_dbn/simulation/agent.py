"""One search, one run at a time: the readable reference of SPEC sections 6 and 7.

The pieces are kept apart as the testbed of SPEC section 9 asks:

- a :class:`World` holds the truth (the grid, the target cells, the *true* sensor rates) and
  answers readings; nothing else sees its targets;
- an :class:`Agent` holds what the searcher knows: a declared world model (its prior and its
  *modelled* sensor, which may differ from the truth), a move-selection strategy and an SPRT;
- :func:`search_once` is the agent loop: choose a cell, move, read, update, test; on accepting
  H1 record the most probable cell, condition on "no target there" and search again (the
  sequential method of section 7), until the SPRT accepts H0 or ``max_targets`` cells are
  recorded. It returns a frozen :class:`SearchResult`.

This loop does per run what the vectorised engine (:mod:`rocsafe_dbn.simulation.engine`) does
for thousands of runs at once; the tests check that the two agree in distribution. It is the
one to read, and the one to use in notebooks for a single search.

Examples
--------
>>> import numpy as np
>>> from rocsafe_dbn.models import Grid
>>> grid = Grid.lattice(3, 3)
>>> world = World(grid, targets=(4,), fpr=0.2, fnr=0.15)
>>> agent = Agent.build(grid, "saccadic", fpr=0.2, fnr=0.15)
>>> result = search_once(world, agent, start=0, rng=np.random.default_rng(1))
>>> result.ttd == len(result.cells) == len(result.p_present)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rocsafe_dbn.inference import GridFilter
from rocsafe_dbn.models import BinarySensor, Grid, PriorShape, TwoTBN, grid_search_model
from rocsafe_dbn.simulation.config import ExperimentConfig
from rocsafe_dbn.simulation.team import build_strategy
from rocsafe_dbn.sprt import SPRT, Decision, Statistic
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, select_one

__all__ = ["Agent", "SearchResult", "World", "agent_from_config", "search_once"]


@dataclass(frozen=True, eq=False)
class World:
    """The truth of one run: where the targets are and how the sensor really behaves.

    Attributes
    ----------
    grid:
        The cells.
    targets:
        Flat indices of the cells holding a target (distinct; empty: no target).
    fpr, fnr:
        The true sensor: ``P(1 | no target in the read cell)``, ``P(0 | target in it)``.
    """

    grid: Grid
    targets: tuple[int, ...]
    fpr: float
    fnr: float

    def __post_init__(self) -> None:
        targets = tuple(self.grid.index(int(t)) for t in self.targets)
        if len(set(targets)) != len(targets):
            raise ValueError(f"world targets must be distinct cells, got {targets}")
        for name in ("fpr", "fnr"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"world {name} must be in [0, 1], got {value!r}")
        object.__setattr__(self, "targets", targets)

    def read(self, cell: int, rng: np.random.Generator) -> int:
        """A reading (0/1) at ``cell`` drawn with the true rates (one uniform variate)."""
        p_one = 1.0 - self.fnr if cell in self.targets else self.fpr
        return int(rng.random() < p_one)


@dataclass(frozen=True, eq=False)
class Agent:
    """What the searcher knows and how it decides; it never sees a :class:`World`'s targets.

    Attributes
    ----------
    model:
        The agent's declared single-target search model (prior over ``TargetLoc`` and its
        *modelled* binary sensor), filtered by :class:`~rocsafe_dbn.inference.GridFilter`.
    strategy:
        Move selection (any :class:`~rocsafe_dbn.strategies.Strategy`).
    sprt:
        The stopping rule.
    max_targets:
        At most this many cells are returned (SPEC section 7); 1 is the single-target search.
    """

    model: TwoTBN
    strategy: Strategy
    sprt: SPRT
    max_targets: int = 1

    def __post_init__(self) -> None:
        bad = isinstance(self.max_targets, bool) or not isinstance(self.max_targets, int)
        if bad or self.max_targets < 1:
            raise ValueError(f"max_targets must be a positive integer, got {self.max_targets!r}")
        if self.model.layout is None or self.model.layout.grid.n_cells != self.strategy.grid.n_cells:
            raise ValueError("the agent's model and strategy must be on the same grid")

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
        sprt: SPRT | None = None,
        max_targets: int = 1,
        **strategy_params: Any,
    ) -> Agent:
        """An agent with modelled sensor ``(fpr, fnr)``, the given prior and strategy.

        ``sprt`` defaults to SPEC section 9's ``SPRT(alpha=0.1, beta=0.15)`` on the posterior
        statistic; ``strategy_params`` go to :func:`~rocsafe_dbn.strategies.make_strategy`.
        """
        model = grid_search_model(
            grid, [BinarySensor(fpr, fnr)], p_present, prior,
            prior_mean=prior_mean, prior_variance=prior_variance,
        )
        return cls(
            model=model,
            strategy=make_strategy(strategy, grid, **strategy_params),
            sprt=SPRT(0.1, 0.15, Statistic.POSTERIOR) if sprt is None else sprt,
            max_targets=max_targets,
        )


@dataclass(frozen=True, eq=False)
class SearchResult:
    """One search. ``T`` is the number of readings taken (the time to decision).

    Attributes
    ----------
    ttd:
        Readings taken, ``T`` (all of them, over every sequential search of section 7).
    found:
        Returned cells in the order they were accepted (distinct; empty: concluded absent).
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
    """

    ttd: int
    found: tuple[int, ...]
    decision: Decision
    distance: float
    cells: np.ndarray
    readings: np.ndarray
    p_present: np.ndarray

    @property
    def truncated(self) -> bool:
        return self.decision is Decision.CONTINUE


def search_once(
    world: World,
    agent: Agent,
    start: int,
    rng: np.random.Generator,
    max_steps: int = 20_000,
) -> SearchResult:
    """Run one search of ``agent`` in ``world`` from cell ``start`` (SPEC sections 6 and 7).

    Per step: the strategy chooses a cell from the agent's belief and position, the agent
    moves there, the world answers a reading with its true rates, the agent's filter applies it
    with the modelled rates, and the SPRT tests. On PRESENT the most probable cell (lowest index
    among ties) is recorded; unless ``max_targets`` are now recorded, the belief is conditioned
    on "no target at that cell" and the search goes on. The SPRT keeps the original prior odds,
    so the likelihood statistic stays Wald's ratio against the prior.
    """
    grid = world.grid
    if grid.n_cells != agent.strategy.grid.n_cells:
        raise ValueError("world and agent are on different grids")
    position = grid.index(int(start))
    belief = GridFilter(agent.model)
    memory = None
    found: list[int] = []
    cells: list[int] = []
    readings: list[int] = []
    trace: list[float] = []
    distance = 0.0
    decision = Decision.CONTINUE
    while len(cells) < max_steps:
        cell, memory = select_one(agent.strategy, belief.belief, position, rng, memory)
        distance += float(grid.distance(np.array(position), np.array(cell)))
        position = cell
        reading = world.read(cell, rng)
        belief.update(cell, reading)
        cells.append(cell)
        readings.append(reading)
        trace.append(float(belief.p_present))
        decision = Decision(int(agent.sprt.decide_filter(belief)))  # one filter: a scalar
        if decision is Decision.ABSENT:
            break
        if decision is Decision.PRESENT:
            best = belief.most_probable_cell
            found.append(best)
            if len(found) >= agent.max_targets:
                break
            belief.exclude(best)
            decision = Decision.CONTINUE
    return SearchResult(
        ttd=len(cells),
        found=tuple(found),
        decision=decision,
        distance=distance,
        cells=np.array(cells, dtype=np.int64),
        readings=np.array(readings, dtype=np.int8),
        p_present=np.array(trace, dtype=float),
    )


def agent_from_config(
    config: ExperimentConfig, strategy: str | StrategyName, world: World | None = None
) -> Agent:
    """The agent an experiment configuration describes, as the engine sets it up.

    The Gaussian prior of SPEC section 9 is centred on the world's first target, so it needs
    ``world`` (the experimenter's prior knowledge, not something the agent observes).
    """
    grid = Grid.lattice(config.grid.rows, config.grid.cols)
    prior_mean = None
    if config.model.prior is PriorShape.GAUSSIAN:
        if world is None or not world.targets:
            raise ValueError("a gaussian prior is centred on the world's first target: pass a world with one")
        row, col = grid.coordinates[world.targets[0]]
        prior_mean = (float(row), float(col))
    shape = config.model.prior if prior_mean is not None else PriorShape.UNIFORM
    model = grid_search_model(
        grid, [BinarySensor(config.model.fpr, config.model.fnr)], config.model.p_present, shape,
        prior_mean=prior_mean, prior_variance=config.model.prior_variance,
    )
    return Agent(
        model=model,
        strategy=build_strategy(StrategyName(strategy), grid, config),
        sprt=SPRT(config.sprt.alpha, config.sprt.beta, config.sprt.statistic),
        max_targets=config.search.target_limit,
    )
