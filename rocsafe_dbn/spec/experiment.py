"""The experiment (``simulate``) specification: the sections of a search configuration file.

Every section is a frozen pydantic dataclass and :class:`ExperimentSpec` holds them; the types
of :mod:`rocsafe_dbn.spec.types` check each value, :meth:`ExperimentSpec._agree` the
contradictions between keys. An unknown section or key, a wrong type or a bad value is a
``ValueError`` naming it (``search.agents must be >= 1, got 0``) and what is allowed. The
defaults are those of the default experiment (docs/concepts/simulation.md).

To add a key, add one line to its section (a name, a type of :mod:`rocsafe_dbn.spec.types`
and a default): the checks, the error messages, the JSON Schema and the docs' key table
follow from it.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import field
from pathlib import Path
from typing import Annotated, Any, ClassVar, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    ValidationError,
    ValidationInfo,
    WithJsonSchema,
    model_validator,
)
from pydantic.dataclasses import dataclass
from pydantic_core import ErrorDetails

from rocsafe_dbn._text import counted
from rocsafe_dbn.choices import CommsModel, FilterChoice, Motion, SensorKind, TargetMethod
from rocsafe_dbn.models.builders import PriorShape
from rocsafe_dbn.spec.drones import DroneSpec
from rocsafe_dbn.spec.errors import (
    TABLE,
    UNKNOWN,
    contradiction,
    first_error,
    load_toml,
    type_message,
)
from rocsafe_dbn.spec.types import (
    Cell,
    Cells,
    Choice,
    Connectivity,
    Count,
    Flag,
    NonNegativeFinite,
    NonNegativeInt,
    OpenProbability,
    Positive,
    PositiveFinite,
    Probability,
    Seed,
    Spacing,
    Strategies,
    Text,
)
from rocsafe_dbn.sprt import Statistic
from rocsafe_dbn.strategies import StrategyName

__all__ = [
    "MODEL_BUILDER_KEYS",
    "RANDOM_STREAMS_VERSION",
    "SECTIONS",
    "AgentConfig",
    "CommsConfig",
    "ExperimentSpec",
    "GridConfig",
    "ModelConfig",
    "RadiationConfig",
    "RunConfig",
    "SPRTConfig",
    "SearchConfig",
    "SearchDrone",
    "SensorConfig",
    "SurveyConfig",
    "WorldConfig",
    "error_message",
]

# Version 2: the random strategy draws uniforms (the compiled kernel replays it).
# Version 3: each run's truth is forward-sampled from the declared world model.
RANDOM_STREAMS_VERSION = 3
# A target moving by the [world] or [model] keys: version 4 since the compiled kernel runs it,
# drawing the target's steps in its own order (equal in distribution to version 3, not draw
# for draw). Static searches keep version 3 and their stores.
MOVING_TARGET_STREAMS_VERSION = 4

# Unknown keys are refused; attribute docstrings become the JSON Schema's descriptions.
SECTION = ConfigDict(extra="forbid", use_attribute_docstrings=True)


@dataclass(frozen=True, config=SECTION)
class GridConfig:
    """The search grid: a ``rows x cols`` lattice, or explicit ``cells`` (``[row, col]`` pairs,
    for example a surveyed polygon's waypoints), which then replace the lattice."""

    rows: Count = 10
    """Rows of the lattice."""
    cols: Count = 10
    """Columns of the lattice."""
    cells: Cells | None = None
    """The search cells as [row, col] pairs (replace the lattice)."""
    spacing_m: Spacing | None = None
    """Metres between neighbouring cell centres: one number, or [north_south, east_west] (rows
    run north-south); with [[drone]] tables the search runs in seconds."""
    points: Text | None = None
    """A surveyed points file (what `rocsafe-dbn grid -o` writes), relative to this file: its
    waypoints are the cells, its spacing the spacing_m; [[drone]] depots may then be [lat, lon]."""

    @property
    def spacing(self) -> tuple[float, float] | None:
        """``spacing_m`` as ``(north_south, east_west)`` metres (None: no scene)."""
        if self.spacing_m is None:
            return None
        if isinstance(self.spacing_m, tuple):
            return self.spacing_m
        return (self.spacing_m, self.spacing_m)


@dataclass(frozen=True, config=SECTION)
class WorldConfig:
    """The truth of the simulated runs: by default a static target read with ``[sensor]``'s
    rates; ``file`` is any declared world model saved with ``TwoTBN.save``."""

    motion: Annotated[Motion, Choice()] = Motion.STATIC
    """How the true target moves."""
    stay: Probability = 0.9
    """Random walk: probability that the target stays put in a step."""
    connectivity: Connectivity = 4
    """Random walk: 4 or 8 neighbours."""
    file: Text | None = None
    """A declared world model (TwoTBN.save), relative to this file; replaces the keys above."""


@dataclass(frozen=True, config=SECTION)
class SensorConfig:
    """The true sensor of the simulated world (``fpr``/``fnr`` apply to the binary kind)."""

    kind: Annotated[SensorKind, Choice()] = SensorKind.BINARY
    """The simulated detector."""
    fpr: Probability = 0.2
    """True false-positive rate."""
    fnr: Probability = 0.15
    """True false-negative rate."""


@dataclass(frozen=True, config=SECTION)
class RadiationConfig:
    """The radiation point-source sensor of :mod:`rocsafe_dbn.models.radiation`
    (used when ``[sensor] kind = "radiation"``); defaults are its ``default_sensor()``."""

    strength: NonNegativeFinite = 0.05
    """Source strength, uSv/s at 1 m."""
    background: NonNegativeFinite = 3e-5
    """Background rate, uSv/s."""
    altitude_m: PositiveFinite = 10.0
    """Detector height above the ground, metres."""
    cell_size_m: PositiveFinite = 10.0
    """Side of a cell, metres."""
    integration_s: PositiveFinite = 1.0
    """Counting time of a reading, seconds."""
    counts_per_usv: PositiveFinite = 9000.0
    """Detector counts per uSv."""
    threshold: NonNegativeFinite = 3e-4
    """Measured rate (uSv/s) at or above which the reading is 1."""


@dataclass(frozen=True, config=SECTION)
class ModelConfig:
    """The agents' belief: their sensor model and prior."""

    fpr: OpenProbability = 0.2
    """Modelled false-positive rate."""
    fnr: OpenProbability = 0.15
    """Modelled false-negative rate."""
    calibrated: Flag = False
    """True: fpr/fnr are those the true sensor implies (calibration)."""
    prior: Annotated[PriorShape, Choice()] = PriorShape.UNIFORM
    """Spatial shape of the prior over the cells."""
    prior_variance: Positive = 3.0
    """Gaussian prior: variance in cell units (covariance = variance * I)."""
    p_present: OpenProbability = 0.5
    """Prior probability that a target is present."""
    motion: Annotated[Motion, Choice()] = Motion.STATIC
    """What the agents assume of the target's motion."""
    stay: Probability = 0.9
    """Random walk: modelled probability of staying put."""
    connectivity: Connectivity = 4
    """Random walk: 4 or 8 neighbours."""
    file: Text | None = None
    """A declared search model (TwoTBN.save) instead of the keys above."""
    filter: Annotated[FilterChoice, Choice()] = FilterChoice.AUTO
    """The agents' filter."""
    particles: Count = 1000
    """Particles per agent and run, with filter = "particle"."""


@dataclass(frozen=True, config=SECTION)
class SPRTConfig:
    """Wald's sequential test: error bounds and the statistic tested."""

    alpha: OpenProbability = 0.1
    """Type-I error bound."""
    beta: OpenProbability = 0.15
    """Type-II error bound."""
    statistic: Annotated[Statistic, Choice()] = Statistic.POSTERIOR
    """posterior: odds of presence; likelihood: Wald's likelihood ratio."""


@dataclass(frozen=True, config=SECTION)
class SearchConfig:
    """The team, the targets and the move-selection strategies compared."""

    strategy: Strategies = (StrategyName.RANDOM,)
    """A strategy, or a list of them (each is run and reported)."""
    epsilon: Probability = 0.2
    """epsilon_greedy: probability of a random neighbour."""
    radius: Positive = 4.0
    """epsilon_greedy: neighbourhood radius, cells."""
    look_cost: PositiveFinite = 1.0
    """cost_weighted, information_rate: cost of a reading (a scene counts seconds instead)."""
    travel_cost: NonNegativeFinite = 0.1
    """cost_weighted, information_rate: cost per cell travelled (a scene counts seconds instead)."""
    agents: Count = 1
    """Agents in the team."""
    targets: NonNegativeInt = 1
    """Targets present in each run."""
    max_targets: Count | None = None
    """Most cells a search returns (default: targets)."""
    method: Annotated[TargetMethod, Choice()] = TargetMethod.SEQUENTIAL
    """How several targets are searched for."""

    @property
    def target_limit(self) -> int:
        """How many cells a search may return: ``max_targets``, by default the number of targets
        present (at least 1, so a run with no target can still raise a false alarm)."""
        return max(1, self.targets) if self.max_targets is None else self.max_targets


@dataclass(frozen=True, config=SECTION)
class AgentConfig:
    """One agent of a heterogeneous team; unset values fall back to the shared sections."""

    strategy: Annotated[StrategyName, Choice()] | None = None
    """This agent's strategy (default: the first of [search] strategy)."""
    fpr: OpenProbability | None = None
    """Modelled false-positive rate (default: [model])."""
    fnr: OpenProbability | None = None
    """Modelled false-negative rate (default: [model])."""
    true_fpr: Probability | None = None
    """True false-positive rate (default: [sensor])."""
    true_fnr: Probability | None = None
    """True false-negative rate (default: [sensor])."""
    start: Cell | None = None
    """Start cell [row, col] (default: random)."""


@dataclass(frozen=True, config=SECTION)
class CommsConfig:
    """How the agents' messages fare."""

    model: Annotated[CommsModel, Choice()] = CommsModel.PERFECT
    """perfect, or inverse_distance: P(arrive) = min(1, 1/d) within range."""
    range: Positive = float("inf")
    """Distance beyond which no message arrives, cells."""


# A depot as the file may give it: [lat, lon] is turned into the nearest waypoint's cell
# before the table is validated (see ExperimentSpec._points_file).
_DEPOT_SCHEMA = {"anyOf": [{"type": "integer", "minimum": 0},
                           {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}]}


class SearchDrone(DroneSpec):
    """A ``[[drone]]`` table of a search: the survey's drone keys (:class:`DroneSpec`) and the
    cell the drone takes off from, recharges and lands at."""

    depot: Annotated[NonNegativeInt, WithJsonSchema(_DEPOT_SCHEMA)] = 0
    """The drone's depot: a cell index (row-major on a lattice, the order of [grid] cells
    otherwise), or [lat, lon] degrees with [grid] points (the nearest waypoint); it starts
    there on the ground."""

    def flight(self) -> DroneSpec:
        """The drone's flight parameters (without the depot)."""
        return DroneSpec(**self.model_dump(exclude={"depot"}))


@dataclass(frozen=True, config=SECTION)
class RunConfig:
    """The Monte Carlo runs."""

    runs: Count = 5000
    """Runs per strategy."""
    seed: Seed = 0
    """Seed of the random streams."""
    block_size: Count = 1000
    """Runs per random stream: results depend on it, never on batching."""
    max_steps: Count = 20000
    """Readings after which a run is cut short (truncated)."""


@dataclass(frozen=True, config=SECTION)
class SurveyConfig:
    """The survey's readings as the search's prior: flown in each run before the search
    (``first``), or read from a real flight's CSV file (``readings``); one of the two."""

    first: Flag = False
    """True: each run first reads every cell once on the survey route; the search starts
    from the posterior of those readings."""
    readings: Text | None = None
    """A CSV file of a survey's readings (cell,reading or lat,lon,reading rows), relative to
    this file: their posterior is every run's prior."""


SECTIONS: dict[str, type] = {
    "grid": GridConfig, "world": WorldConfig, "sensor": SensorConfig, "radiation": RadiationConfig,
    "model": ModelConfig, "sprt": SPRTConfig,
    "search": SearchConfig, "comms": CommsConfig, "run": RunConfig, "survey": SurveyConfig,
}

# Keys that build a model; a section with ``file`` takes none of them.
MODEL_BUILDER_KEYS = {
    "world": ("motion", "stay", "connectivity"),
    "model": ("fpr", "fnr", "calibrated", "prior", "prior_variance", "p_present", "motion", "stay",
              "connectivity"),
}


class ExperimentSpec(BaseModel):
    """A validated search experiment: the sections of a ``simulate`` configuration file.

    Immutable and hashable. Read one with :meth:`load` (a TOML file) or :meth:`from_dict`
    (nested dictionaries, as TOML or JSON reads them); :meth:`to_dict` gives them back.

    Examples
    --------
    >>> spec = ExperimentSpec.from_dict({"search": {"agents": 2}, "grid": {"rows": 4}})
    >>> spec.n_agents, spec.grid.rows, spec.grid.cols
    (2, 4, 10)
    >>> ExperimentSpec.from_dict({"search": {"agents": 0}})
    Traceback (most recent call last):
    ...
    ValueError: search.agents must be >= 1, got 0
    """

    model_config = ConfigDict(extra="forbid", frozen=True, title="rocsafe-dbn simulate configuration")

    grid: GridConfig = field(default_factory=GridConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    radiation: RadiationConfig = field(default_factory=RadiationConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    sprt: SPRTConfig = field(default_factory=SPRTConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    agent: tuple[AgentConfig, ...] = ()
    drone: tuple[SearchDrone, ...] = ()
    comms: CommsConfig = field(default_factory=CommsConfig)
    run: RunConfig = field(default_factory=RunConfig)
    survey: SurveyConfig = field(default_factory=SurveyConfig)

    KIND: ClassVar[str] = "configuration"

    # -- reading and writing -------------------------------------------------------------

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """Read and validate a TOML configuration file; relative model ``file`` paths are
        taken from the file's folder.

        Raises
        ------
        FileNotFoundError
            No file at ``path``.
        ValueError
            Not UTF-8, not TOML, or not a valid configuration; the message starts with the path.
        """
        path = Path(path)
        data = load_toml(path, cls.KIND)
        try:
            return cls.from_dict(data, base=path.parent)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: str | Path | None = None) -> Self:
        """Validate a configuration given as nested dictionaries (as TOML reads it).

        Relative model ``file`` paths are taken from ``base`` (the configuration file's folder;
        default: the working directory).
        """
        try:
            return cls.model_validate(data, context={"base": base})
        except ValidationError as error:
            raise ValueError(error_message(error.errors())) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain TOML/JSON-ready values (enums as their strings); a section whose model comes
        from a ``file`` lists no builder keys, so the dictionary reads back as it is."""
        data = _plain({name: _asdict(getattr(self, name)) for name in type(self).model_fields})
        if not data["drone"]:  # no scene: the dictionary (and the store key) of before
            del data["drone"]
        if data["grid"].get("points") is not None:  # the file gives the cells: they read back
            for key in ("cells", "rows", "cols"):
                del data["grid"][key]
        for section, keys in MODEL_BUILDER_KEYS.items():
            if data[section].get("file") is not None:
                for key in keys:
                    data[section].pop(key, None)
        if not data["survey"]["first"] and "readings" not in data["survey"]:
            del data["survey"]  # no survey: the plain form (and the store key) of before [survey]
        return data

    # -- derived values -------------------------------------------------------------------

    @property
    def n_agents(self) -> int:
        return len(self.agent) if self.agent else self.search.agents

    @property
    def has_scene(self) -> bool:
        """Whether the search runs in seconds (``[grid] spacing_m`` and ``[[drone]]`` tables)."""
        return bool(self.drone)

    def fingerprint(self) -> str:
        """A short hash of everything that determines one block's results (the result store's
        key). The number of runs and the strategy list are left out: blocks are stored per
        strategy and index, so more runs or another strategy reuse what is there. The version
        of the engine's random streams is put in."""
        data = self.to_dict()
        del data["run"]["runs"]
        del data["search"]["strategy"]
        for section in ("world", "model"):  # a model file counts by its content, not its path
            if data[section].get("file"):
                content = Path(data[section]["file"]).read_bytes()
                data[section]["file"] = hashlib.sha256(content).hexdigest()
        if data["grid"].get("points"):  # a points file counts by its content
            data["grid"]["points"] = hashlib.sha256(Path(data["grid"]["points"]).read_bytes()).hexdigest()
        if data.get("survey", {}).get("readings"):  # a survey file counts by its content
            survey = data["survey"]
            survey["readings"] = hashlib.sha256(Path(survey["readings"]).read_bytes()).hexdigest()
        # Bumped whenever the engine draws its random numbers differently, so that a store
        # written by an older version is never mixed with new blocks.
        moving = Motion.RANDOM_WALK in (self.world.motion, self.model.motion)
        data["random_streams"] = MOVING_TARGET_STREAMS_VERSION if moving else RANDOM_STREAMS_VERSION
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def replace_run(self, **changes: Any) -> Self:
        """The same experiment with ``[run]`` keys changed (validated)."""
        try:
            run = dataclasses.replace(self.run, **changes)
        except ValidationError as error:
            raise ValueError(describe(first_error(error.errors()), ("run",))) from None
        except TypeError as error:  # an unknown key
            raise ValueError(f"[run]: {error}") from None
        return self.model_copy(update={"run": run})

    def with_strategies(self, names: list[str]) -> Self:
        """The same experiment comparing the strategies ``names``."""
        data = self.to_dict()
        data["search"]["strategy"] = names
        return type(self).from_dict(data)

    # -- validation -----------------------------------------------------------------------

    @model_validator(mode="before")
    @classmethod
    def _model_files(cls, data: Any, info: ValidationInfo) -> Any:
        """A ``[world]``/``[model]`` ``file`` is resolved against the configuration's folder
        (``base`` in the context) and must exist; it replaces the section's builder keys. So
        is ``[survey] readings``."""
        if not isinstance(data, Mapping):
            return data
        base = (info.context or {}).get("base")
        data = dict(data)
        for name, builder_keys in MODEL_BUILDER_KEYS.items():
            section = data.get(name)
            if not isinstance(section, Mapping) or section.get("file") is None:
                continue
            given = [k for k in builder_keys if k in section]
            if given:
                raise contradiction(f"[{name}] file = {section['file']!r} declares the whole "
                                    f"model; remove {', '.join(repr(k) for k in given)} (or the "
                                    f"file)")
            if not isinstance(section["file"], str):
                raise contradiction(f"{name}.file must be a path (a string), got "
                                    f"{section['file']!r}")
            path = Path(base or ".") / section["file"]
            if not path.is_file():
                raise contradiction(f"{name}.file: no model file {str(path)!r}")
            data[name] = {**section, "file": str(path.resolve())}
        survey = data.get("survey")
        if isinstance(survey, Mapping) and isinstance(survey.get("readings"), str):
            path = Path(base or ".") / survey["readings"]
            if not path.is_file():
                raise contradiction(f"survey.readings: no file {str(path)!r}")
            data["survey"] = {**survey, "readings": str(path.resolve())}
        return data

    @model_validator(mode="before")
    @classmethod
    def _points_file(cls, data: Any, info: ValidationInfo) -> Any:
        """``[grid] points``, a surveyed points file resolved against the configuration's
        folder, gives the cells (and, with ``[[drone]]`` tables, the spacing); a ``[lat, lon]``
        depot becomes the nearest waypoint's cell, as the app does with a points request."""
        if not isinstance(data, Mapping):
            return data
        grid, drones = data.get("grid"), data.get("drone")
        drones = list(drones) if isinstance(drones, (list, tuple)) else []
        points = grid.get("points") if isinstance(grid, Mapping) else None
        if points is None:
            for i, drone in enumerate(drones):
                if isinstance(drone, Mapping) and isinstance(drone.get("depot"), (list, tuple)):
                    raise contradiction(f"drone {i + 1}.depot = {list(drone['depot'])!r} is a "
                                        f"[lat, lon], which needs grid.points (a surveyed "
                                        f"points file); otherwise a depot is a cell index")
            return data
        assert isinstance(grid, Mapping)
        if not isinstance(points, str):
            raise contradiction(f"grid.points must be a path (a string), got {points!r}")
        for key in ("cells", "rows", "cols"):
            if key in grid:
                raise contradiction(f"grid.points = {points!r} gives the cells; remove "
                                    f"grid.{key} (or grid.points)")
        path = Path((info.context or {}).get("base") or ".") / points
        if not path.is_file():
            raise contradiction(f"grid.points: no file {str(path)!r}")
        from rocsafe_dbn.survey.grid import DEPOT_MAX_M, nearest_waypoint
        from rocsafe_dbn.survey.points_io import read_points_geojson

        try:
            surveyed = read_points_geojson(path)
        except ValueError as error:
            raise contradiction(f"grid.points: {error}") from None
        table: dict[str, Any] = {**grid, "points": str(path.resolve()),
                                 "cells": surveyed.cells.tolist()}
        given = grid.get("spacing_m")
        if given is not None:
            pair = list(given) if isinstance(given, (list, tuple)) else [given, given]
            agree = len(pair) == 2 and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isclose(v, w)
                for v, w in zip(pair, surveyed.spacing))
            if not agree:
                raise contradiction(f"grid.spacing_m = {given!r} but grid.points = {points!r} "
                                    f"is spaced {list(surveyed.spacing)} m (north_south, "
                                    f"east_west); remove grid.spacing_m (or make them agree)")
        if drones:
            table["spacing_m"] = list(surveyed.spacing)
        tables = []
        for i, drone in enumerate(drones):
            depot = drone.get("depot") if isinstance(drone, Mapping) else None
            if isinstance(depot, (list, tuple)):
                name = f"drone {i + 1}.depot"
                if len(depot) != 2 or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                              and math.isfinite(v) for v in depot):
                    raise contradiction(f"{name} must be a cell index or [lat, lon] degrees, got "
                                        f"{list(depot)!r}")
                try:
                    k, far, _ = nearest_waypoint(surveyed, float(depot[0]), float(depot[1]))
                except ValueError as error:
                    raise contradiction(f"{name} {error}") from None
                if far > DEPOT_MAX_M:
                    raise contradiction(f"{name} = {list(depot)!r} is {far / 1000:.0f} km from the "
                                        f"nearest waypoint of grid.points (more than "
                                        f"{DEPOT_MAX_M / 1000:.0f} km): give [lat, lon], latitude "
                                        f"first")
                drone = {**drone, "depot": k}
            tables.append(drone)
        return {**data, "grid": table, **({"drone": tables} if drones else {})}

    @model_validator(mode="before")
    @classmethod
    def _agents_are_drones(cls, data: Any) -> Any:
        """``[search] agents`` is the number of ``[[drone]]`` tables: taken from them when not
        given, a contradiction naming both when it differs."""
        if not isinstance(data, Mapping):
            return data
        drones, search = data.get("drone"), data.get("search", {})
        if not isinstance(drones, (list, tuple)) or not drones or not isinstance(search, Mapping):
            return data
        if "agents" in search:
            if search["agents"] != len(drones):
                raise contradiction(f"search.agents = {search['agents']!r} but "
                                    f"{counted(len(drones), '[[drone]] table')} (one agent per drone; remove "
                                    f"search.agents or make them agree)")
            return data
        return {**data, "search": {**search, "agents": len(drones)}}

    @model_validator(mode="after")
    def _agree(self) -> Self:
        """The contradictions between keys (each key was checked on its own already)."""
        model, sprt, search, grid = self.model, self.sprt, self.search, self.grid
        # The agents' model must be informative for the fast path.
        if model.fpr + model.fnr >= 1:
            raise contradiction(f"model.fpr + model.fnr must be < 1 (an informative sensor), got "
                                f"{model.fpr} + {model.fnr}")
        if sprt.alpha + sprt.beta >= 1:
            raise contradiction(f"sprt.alpha + sprt.beta must be < 1, got {sprt.alpha} + "
                                f"{sprt.beta}")
        if model.prior is PriorShape.GAUSSIAN and search.targets == 0:
            raise contradiction("model.prior = 'gaussian' is centred on the true target, but "
                                "search.targets = 0; use prior = 'uniform' for runs without a "
                                "target")
        n = len(grid.cells) if grid.cells is not None else grid.rows * grid.cols
        if search.targets > n:
            raise contradiction(f"search.targets = {search.targets} exceeds the {n} cells of "
                                f"the grid")
        if self.agent and search.agents not in (1, len(self.agent)):
            raise contradiction(f"search.agents = {search.agents} but {len(self.agent)} "
                                f"[[agent]] tables")
        if self.survey.first and self.survey.readings is not None:
            raise contradiction(f"survey.first = true flies the survey in every run and "
                                f"survey.readings = {self.survey.readings!r} gives its readings "
                                f"from a file; give one of the two")
        cells = set(grid.cells) if grid.cells is not None else None
        for i, agent in enumerate(self.agent):
            if agent.start is None:
                continue
            row, col = agent.start
            inside = (agent.start in cells if cells is not None
                      else 0 <= row < grid.rows and 0 <= col < grid.cols)
            if not inside:
                raise contradiction(f"agent {i + 1}.start {list(agent.start)} is outside the grid")
        self._scene_agrees(n)
        return self

    def _scene_agrees(self, n: int) -> None:
        """The scene's keys: ``[grid] spacing_m`` and ``[[drone]]`` come together, each depot is
        a cell, the drones are the agents and start at their depots."""
        spacing, drones = self.grid.spacing_m, self.drone
        if spacing is not None and not drones:
            raise contradiction("grid.spacing_m is set but there are no [[drone]] tables (the "
                                "search in seconds needs both; add the drones or remove "
                                "spacing_m)")
        if drones and spacing is None:
            raise contradiction(f"{counted(len(drones), '[[drone]] table')} but no grid.spacing_m (the "
                                f"search in seconds needs the metres between cells)")
        for i, drone in enumerate(drones):
            if drone.depot >= n:
                raise contradiction(f"drone {i + 1}.depot = {drone.depot} is outside the grid's "
                                    f"{n} cells (0..{n - 1})")
        if drones and self.agent:
            if len(self.agent) != len(drones):
                raise contradiction(f"{counted(len(self.agent), '[[agent]] table')} but "
                                    f"{counted(len(drones), '[[drone]] table')} (one agent per drone)")
            for i, agent in enumerate(self.agent):
                if agent.start is not None:
                    raise contradiction(f"agent {i + 1}.start is set, but each drone starts at "
                                        f"its depot (drone {i + 1}.depot); remove the start")


def _asdict(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_asdict(v) for v in value]
    if isinstance(value, BaseModel):
        return value.model_dump()
    return dataclasses.asdict(value)


def _plain(value: Any) -> Any:
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


# -- error messages ----------------------------------------------------------------------------


def where(loc: tuple[int | str, ...]) -> str:
    """A location as the key's name: ``search.agents``, ``agent 2.fpr`` (list items of a key,
    such as one strategy of a list, are named by the key)."""
    parts: list[str] = []
    for i, part in enumerate(loc):
        if isinstance(part, int):
            if i == 1 and loc[0] in ("agent", "drone"):
                parts[-1] = f"{loc[0]} {part + 1}"
            continue
        parts.append(str(part))
    return ".".join(parts)


def _section_keys(loc: tuple[int | str, ...]) -> str:
    if loc[0] == "drone":
        return ", ".join(SearchDrone.model_fields)
    cls = AgentConfig if loc[0] == "agent" else SECTIONS[str(loc[0])]
    return ", ".join(f.name for f in dataclasses.fields(cls))


def describe(error: ErrorDetails, prefix: tuple[int | str, ...] = ()) -> str:
    """The one-line message of a validation error of an experiment (``prefix``: the location
    of the validated value inside the experiment, e.g. ``("run",)``)."""
    loc = (*prefix, *error["loc"])
    name = where(loc)
    if error["type"] == "drone_range":  # a drone's value out of range, as DroneSpec names it
        context = error.get("ctx") or {}
        return f"{name}.{context.get('key')} {context.get('allowed')}"
    message = type_message(error, name)
    if message is not None:
        return message
    kind = error["type"]
    if kind in UNKNOWN:
        if len(loc) == 1:
            allowed = ", ".join(sorted([*SECTIONS, "agent", "drone"]))
            return f"unknown section [{loc[0]}]; allowed sections: {allowed}"
        return (f"unknown key {loc[-1]!r} in [{where(loc[:-1])}]; allowed keys: "
                f"{_section_keys(loc)}")
    if kind in TABLE:
        if loc in (("agent",), ("drone",)):
            return f"{loc[0]}s are given as [[{loc[0]}]] tables"
        if len(loc) == 2 and loc[0] in ("agent", "drone"):
            return (f"[{name}] must be a table ({loc[0]}s are given as [[{loc[0]}]] tables), "
                    f"got {error['input']!r}")
        if len(loc) == 1:
            return f"[{name}] must be a table, got {error['input']!r}"
    return f"{name}: {error['msg']}" if name else error["msg"]



def error_message(errors: Sequence[ErrorDetails]) -> str:
    """The one-line message of an experiment's validation errors (the first by kind)."""
    return describe(first_error(errors))
