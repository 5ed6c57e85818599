"""From configuration to declared models: the world (the truth) and each agent's model.

This is the one place where the configuration's sections become models; everything after it
(the engine, the reference loop, the result records) reads the models, never the sections:
a sensor's rates are those of its CPD, the target's motion that of its transition CPD.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rocsafe_dbn.inference.choice import FilterKind, filter_kind
from rocsafe_dbn.inference.lowering import LoweredModel
from rocsafe_dbn.inference.sampling import ForwardSampler
from rocsafe_dbn.models import RandomWalk, TwoTBN, grid_search_model, world_model
from rocsafe_dbn.models.cpds import BinarySensorCPD, StaticCPD, SwitchCPD
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.variables import previous
from rocsafe_dbn.simulation.config import (
    ExperimentConfig,
    FilterChoice,
    ModelConfig,
    Motion,
    WorldConfig,
)
from rocsafe_dbn.simulation.team import Team, config_grid


@dataclass(frozen=True, eq=False)
class SearchModels:
    """Both sides of a simulated search, declared.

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

    The world's sampler and each agent's prior over its target are derived once here, not
    per block.
    """

    grid: Grid
    world: TwoTBN
    agents: tuple[TwoTBN, ...]
    filter: FilterKind
    particles: int = 1000  # per agent and run, when ``filter`` is the particle filter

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
            move = world.transition_cpd(location)
            if not (isinstance(move, SwitchCPD) and move.parents == (action, previous(location))
                    and all(src == -1 for src in move.sources[:n])
                    and list(move.constants[:n]) == list(range(n))):
                return False
            sensor = world.transition_cpd(reading)
            if not (isinstance(sensor, BinarySensorCPD) and sensor.location == location
                    and sensor.targets == world.hypothesis.variables
                    and list(sensor.match) == list(range(n))):
                return False
        readings = set(layout.readings)
        return all(cpd.deterministic for cpd in world.transition
                   if cpd.variable not in readings and cpd.variable not in world.hypothesis.variables)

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


_CACHE: dict[tuple[ExperimentConfig, str, tuple[float, ...]], SearchModels] = {}


def search_models(config: ExperimentConfig, team: Team) -> SearchModels:
    """The declared world and agent models of ``config`` for ``team`` (built once per process,
    and again whenever a model file the configuration names has changed on disk)."""
    files = tuple(Path(f).stat().st_mtime_ns for f in (config.world.file, config.model.file) if f)
    key = (config, team.label, files)
    if key not in _CACHE:
        if len(_CACHE) > 16:
            _CACHE.clear()
        _CACHE[key] = _build(config, team)
    return _CACHE[key]


def target_motion(section: WorldConfig | ModelConfig) -> RandomWalk | None:
    """The target's motion a ``[world]`` or ``[model]`` section declares (None: static)."""
    if section.motion is Motion.STATIC:
        return None
    return RandomWalk(section.stay, section.connectivity)


def _build(config: ExperimentConfig, team: Team) -> SearchModels:
    if config.model.file is not None:
        loaded = _load_search_model("model", config.model.file, agents=1)
        if any(a.fpr is not None or a.fnr is not None for a in config.agent):
            raise ValueError("[model] file declares the agents' sensor; remove fpr/fnr from the "
                             "[[agent]] tables")
        agents = (loaded,) * team.size
        assert loaded.layout is not None
        grid = loaded.layout.grid
    else:
        grid = config_grid(config)
        built: dict[object, TwoTBN] = {}
        for sensor in team.sensors:
            if sensor not in built:
                # The prior's spatial shape is applied per run by the engine (a Gaussian is
                # centred on each run's target); the model carries p_present over a uniform shape.
                built[sensor] = grid_search_model(grid, [sensor], config.model.p_present,
                                                  motion=target_motion(config.model))
        agents = tuple(built[s] for s in team.sensors)
    if config.world.file is not None:
        world = _load_search_model("world", config.world.file, agents=team.size)
    else:
        world = world_model(grid, team.true_sensors, config.search.targets,
                            motion=target_motion(config.world))
    assert world.layout is not None
    if not _same_cells(world.layout.grid, grid):
        raise ValueError(f"[world] and [model] are on different grids ({world.layout.grid.n_cells} "
                         f"and {grid.n_cells} cells, or the cells differ)")
    kinds = {filter_kind(m) for m in agents}
    if len(kinds) != 1:
        raise ValueError("the agents' models need the same structure (one filter for all)")
    chosen = {FilterChoice.EXACT: FilterKind.EXACT, FilterChoice.PARTICLE: FilterKind.PARTICLE}
    kind = chosen.get(config.model.filter) or kinds.pop()
    return SearchModels(grid, world, agents, kind, config.model.particles)


def _target_prior(model: TwoTBN) -> np.ndarray:
    """The model's slice-0 marginal of its hypothesis variable."""
    compiled = LoweredModel(model)
    assert model.hypothesis is not None
    joint = compiled.prior()
    axis = compiled.axis(model.hypothesis.variables[0])
    return joint.sum(axis=tuple(i for i in range(joint.ndim) if i != axis))


def _load_search_model(section: str, path: str, agents: int) -> TwoTBN:
    try:
        model = TwoTBN.load(path, world=section == "world")
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{section}.file: {path!r} is not a model file ({error})") from None
    if model.hypothesis is None or model.layout is None:
        raise ValueError(f"{section}.file: {path!r} is not a search model (it declares no "
                         "hypothesis or no agent layout)")
    if len(model.layout.actions) != agents:
        raise ValueError(f"{section}.file: {path!r} declares {len(model.layout.actions)} agent(s), "
                         f"the team has {agents}")
    if section == "model" and len(model.hypothesis.variables) != 1:
        raise ValueError(f"model.file: {path!r} must ask about one target variable "
                         f"(the hypothesis names {list(model.hypothesis.variables)})")
    return model


def _same_cells(a: Grid, b: Grid) -> bool:
    return a.n_cells == b.n_cells and bool(np.array_equal(a.coordinates, b.coordinates))
