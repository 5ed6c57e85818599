"""What :func:`~rocsafe_dbn.simulation.scenario.build_scenario` makes: the built scenario of an
experiment and its parts, frozen records that import no configuration.

Data flows one way: configuration -> :class:`Scenario` -> engine -> records -> summaries ->
report. The engine, the occupancy method, the kernels and :class:`~rocsafe_dbn.simulation.agent.Agent`
read these records only; every cross-field check was made when the scenario was built, so
nothing below it can refuse the configuration after the result store was written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rocsafe_dbn.choices import CommsModel, FilterChoice, TargetMethod
from rocsafe_dbn.inference.choice import FilterKind
from rocsafe_dbn.inference.lowering import LoweredModel
from rocsafe_dbn.inference.sampling import ForwardSampler
from rocsafe_dbn.models import RandomWalk, TwoTBN
from rocsafe_dbn.models.builders import PriorShape
from rocsafe_dbn.models.cpds import BinarySensorCPD, StaticCPD, SwitchCPD
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.variables import previous
from rocsafe_dbn.simulation.scene import Scene
from rocsafe_dbn.simulation.survey_prior import SurveyPlan
from rocsafe_dbn.simulation.team import Team
from rocsafe_dbn.sprt import SPRT
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, strategy_parameters

__all__ = ["CommsSettings", "PriorSettings", "RunSettings", "Scenario", "Scene", "SearchModels"]


@dataclass(frozen=True, eq=False)
class SearchModels:
    """Both sides of a simulated search of one team, declared.

    Attributes
    ----------
    grid:
        The cells both models are on.
    world:
        The truth: forward-sampled for every run (its hypothesis variables are the targets).
    agents:
        One search model per agent (a single-agent model with a hypothesis and a layout).
    filter:
        The filter the agents' models get (:func:`~rocsafe_dbn.inference.filter_kind`).
    particles:
        Particles per agent and run, when ``filter`` is the particle filter.
    extra_evidence:
        The evidence variables beyond each agent's target reading that the world hands the
        agents (a GPS reading, say); empty on the grid fast path.

    The world's sampler and each agent's prior over its target are derived once here, not
    per block.
    """

    grid: Grid
    world: TwoTBN
    agents: tuple[TwoTBN, ...]
    filter: FilterKind
    particles: int = 1000
    extra_evidence: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "world_sampler", ForwardSampler(self.world))
        object.__setattr__(self, "target_priors", np.stack([_target_prior(m) for m in self.agents]))

    world_sampler: ForwardSampler = field(init=False, repr=False)
    target_priors: np.ndarray = field(init=False, repr=False)  # (A, n+1), each agent's prior

    @property
    def static_world(self) -> bool:
        """Whether every target of the world stays where it starts."""
        assert self.world.hypothesis is not None
        return all(isinstance(self.world.transition_cpd(t), StaticCPD)
                   for t in self.world.hypothesis.variables)

    @property
    def plain_world(self) -> bool:
        """Whether the world is the source's own: static targets, each drone exactly on the cell
        it was sent to, and a binary detector per drone reading that cell (what the compiled
        kernels restate; any other world runs on the vectorised loop)."""
        world, layout = self.world, self.world.layout
        assert layout is not None and world.hypothesis is not None
        if not self.static_world:
            return False
        n = self.grid.n_cells
        for action, location, reading in zip(layout.actions, layout.locations, layout.readings):
            if not self.drone_goes_where_sent(action, location):
                return False
            sensor = world.transition_cpd(reading)
            if not (isinstance(sensor, BinarySensorCPD) and sensor.location == location
                    and sensor.targets == world.hypothesis.variables
                    and list(sensor.match) == list(range(n))):
                return False
        readings = set(layout.readings)
        return all(cpd.deterministic for cpd in world.transition
                   if cpd.variable not in readings and cpd.variable not in world.hypothesis.variables)

    def drone_goes_where_sent(self, action: str, location: str) -> bool:
        """Whether the world's ``location`` CPD puts the drone exactly on the cell its
        ``action`` names (a switch on the action with each move's cell as a constant)."""
        n = self.grid.n_cells
        move = self.world.transition_cpd(location)
        return (isinstance(move, SwitchCPD) and move.parents == (action, previous(location))
                and all(src == -1 for src in move.sources[:n])
                and list(move.constants[:n]) == list(range(n)))

    def agent_sensors(self) -> tuple[BinarySensorCPD | None, ...]:
        """Each agent's reading CPD if it is the binary detector of its target, else None."""
        out = []
        for model in self.agents:
            assert model.layout is not None
            cpd = model.transition_cpd(model.layout.readings[0])
            out.append(cpd if isinstance(cpd, BinarySensorCPD) else None)
        return tuple(out)

    def world_sensors(self) -> tuple[object, ...]:
        """The world's reading CPD of each agent."""
        assert self.world.layout is not None
        return tuple(self.world.transition_cpd(r) for r in self.world.layout.readings)


@dataclass(frozen=True)
class PriorSettings:
    """The agents' prior over the target: ``p_present`` spread by a spatial ``shape``.

    With ``shape`` Gaussian the engine centres a discretised Gaussian of covariance
    ``variance * I`` (cell units) on each run's first true target (the experimenter's prior
    knowledge); otherwise each agent's model gives its prior.
    """

    shape: PriorShape
    p_present: float
    variance: float


@dataclass(frozen=True)
class CommsSettings:
    """How the agents' messages fare: every one arrives (``PERFECT``), or with probability
    ``min(1, 1/d)`` within ``range`` cells and never beyond (``INVERSE_DISTANCE``)."""

    model: CommsModel
    range: float


@dataclass(frozen=True)
class RunSettings:
    """``runs`` searches per team in blocks of ``block_size`` runs (the unit of randomness,
    seeded from ``seed``), each stopped undecided after ``max_steps`` readings."""

    runs: int
    seed: int
    block_size: int
    max_steps: int


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything a run of an experiment needs, built once (docs/concepts/simulation.md).

    Attributes
    ----------
    grid:
        The cells of the search.
    teams:
        The teams the experiment compares (one per listed strategy, or the declared team).
    models:
        The declared world and agents' models of each team, ``models[i]`` for ``teams[i]``.
    strategies:
        Every strategy the teams use, built once (strategies hold no per-run state).
    strategy_parameters:
        The shared strategy parameters (``epsilon``, ``radius``, ``look_cost``,
        ``travel_cost``, and the modelled ``fpr``, ``fnr``), for :meth:`strategy` of another strategy.
    prior:
        The agents' prior shape and presence.
    target_motion:
        What the agents assume of the target's motion (None: static).
    filter_choice:
        The filter the configuration asks for (``auto``: from the models' structure; the
        chosen kind is each team's ``models[i].filter``).
    sprt:
        The stopping rule.
    method:
        How several targets are searched for.
    target_limit:
        At most this many cells a search returns.
    targets:
        Targets present in every world.
    comms:
        How messages between agents fare.
    run:
        Runs, seed, block size and step limit.
    fingerprint:
        The configuration's fingerprint (the result store's key).
    settings:
        The configuration as plain values (the store's ``config.json``).
    survey:
        The survey the search starts from (``[survey]``), or None: the search starts from
        the prior.
    scene:
        The cells in metres and the drones (``[grid] spacing_m`` and ``[[drone]]``): the search
        then runs in seconds on :mod:`~rocsafe_dbn.simulation.timed`; None: in readings.

    It is picklable: blocks run in worker processes and on Dask workers.
    """

    grid: Grid
    teams: tuple[Team, ...]
    models: tuple[SearchModels, ...]
    strategies: dict[StrategyName, Strategy]
    strategy_parameters: dict[str, float]
    prior: PriorSettings
    target_motion: RandomWalk | None
    filter_choice: FilterChoice
    sprt: SPRT
    method: TargetMethod
    target_limit: int
    targets: int
    comms: CommsSettings
    run: RunSettings
    fingerprint: str
    settings: dict[str, Any] = field(repr=False)
    survey: SurveyPlan | None = None
    scene: Scene | None = None

    @property
    def n_agents(self) -> int:
        """Agents per team."""
        return self.teams[0].size

    @property
    def survey_time_s(self) -> float | None:
        """The survey plan's duration in seconds when a scene's fleet flies it before the
        search (``[survey] first = true`` with ``[[drone]]`` tables), else None."""
        return None if self.scene is None or self.survey is None else self.survey.time_s

    def team(self, label: str) -> Team:
        """The team called ``label``."""
        return self.teams[self._index(label)]

    def models_of(self, team: Team | str) -> SearchModels:
        """The declared models of ``team`` (a team of this scenario, or its label)."""
        return self.models[self._index(team if isinstance(team, str) else team.label)]

    def strategy(self, name: StrategyName | str) -> Strategy:
        """The strategy ``name`` on :attr:`grid` with the scenario's parameters: the one built
        with the scenario when a team uses it, else a new one."""
        name = StrategyName(name)
        built = self.strategies.get(name)
        if built is not None:
            return built
        params = {k: v for k, v in self.strategy_parameters.items() if k in strategy_parameters(name)}
        return make_strategy(name, self.grid, **params)

    def _index(self, label: str) -> int:
        for i, team in enumerate(self.teams):
            if team.label == label:
                return i
        raise ValueError(f"no team {label!r} in this scenario (its teams: "
                         f"{', '.join(t.label for t in self.teams)})")


def _target_prior(model: TwoTBN) -> np.ndarray:
    """The model's slice-0 marginal of its hypothesis variable."""
    compiled = LoweredModel(model)
    assert model.hypothesis is not None
    joint = compiled.prior()
    axis = compiled.axis(model.hypothesis.variables[0])
    return joint.sum(axis=tuple(i for i in range(joint.ndim) if i != axis))
