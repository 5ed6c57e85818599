"""Experiment configuration: TOML files, validated, with the defaults of the default experiment (docs/concepts/simulation.md).

Every section is a frozen dataclass. An unknown section or key, or a bad value, is a
``ValueError`` that names it and says what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rocsafe_dbn.choices import CommsModel, FilterChoice, Motion, SensorKind, TargetMethod
from rocsafe_dbn.models.builders import PriorShape
from rocsafe_dbn.sprt import Statistic
from rocsafe_dbn.strategies import StrategyName

# Version 2: the random strategy draws uniforms (the compiled kernel replays it).
# Version 3: each run's truth is forward-sampled from the declared world model.
RANDOM_STREAMS_VERSION = 3


@dataclass(frozen=True)
class GridConfig:
    """The search grid: a ``rows x cols`` lattice, or explicit ``cells`` (``[row, col]`` pairs,
    for example a surveyed polygon's waypoints), which then replace the lattice."""

    rows: int = 10
    cols: int = 10
    cells: tuple[tuple[int, int], ...] | None = None


@dataclass(frozen=True)
class WorldConfig:
    """The truth of the simulated runs: by default a static target read with ``[sensor]``'s
    rates; ``file`` is any declared world model saved with ``TwoTBN.save``."""

    motion: Motion = Motion.STATIC
    stay: float = 0.9
    connectivity: int = 4
    file: str | None = None


@dataclass(frozen=True)
class SensorConfig:
    """The true sensor of the simulated world (``fpr``/``fnr`` apply to the binary kind)."""

    kind: SensorKind = SensorKind.BINARY
    fpr: float = 0.2
    fnr: float = 0.15


@dataclass(frozen=True)
class RadiationConfig:
    """The radiation point-source sensor of :mod:`rocsafe_dbn.models.radiation`
    (used when ``[sensor] kind = "radiation"``); defaults are its ``default_sensor()``."""

    strength: float = 0.05
    background: float = 3e-5
    altitude_m: float = 10.0
    cell_size_m: float = 10.0
    integration_s: float = 1.0
    counts_per_usv: float = 9000.0
    threshold: float = 3e-4


@dataclass(frozen=True)
class ModelConfig:
    """The agents' belief: their sensor model and prior."""

    fpr: float = 0.2
    fnr: float = 0.15
    calibrated: bool = False  # true: fpr/fnr are those the true sensor implies (calibration)
    prior: PriorShape = PriorShape.UNIFORM
    prior_variance: float = 3.0
    p_present: float = 0.5
    motion: Motion = Motion.STATIC  # what the agents assume of the target's motion
    stay: float = 0.9
    connectivity: int = 4
    file: str | None = None  # a declared search model (TwoTBN.save) instead of the keys above
    filter: FilterChoice = FilterChoice.AUTO
    particles: int = 1000  # per agent and run, with filter = "particle"


@dataclass(frozen=True)
class SPRTConfig:
    alpha: float = 0.1
    beta: float = 0.15
    statistic: Statistic = Statistic.POSTERIOR


@dataclass(frozen=True)
class SearchConfig:
    strategy: tuple[StrategyName, ...] = (StrategyName.RANDOM,)
    epsilon: float = 0.2
    radius: float = 4.0
    look_cost: float = 1.0
    travel_cost: float = 0.1
    agents: int = 1
    targets: int = 1
    max_targets: int | None = None  # defaults to ``targets``
    method: TargetMethod = TargetMethod.SEQUENTIAL

    @property
    def target_limit(self) -> int:
        """How many cells a search may return: ``max_targets``, by default the number of targets
        present (at least 1, so a run with no target can still raise a false alarm)."""
        return max(1, self.targets) if self.max_targets is None else self.max_targets


@dataclass(frozen=True)
class AgentConfig:
    """One agent of a heterogeneous team; unset values fall back to the shared sections."""

    strategy: StrategyName | None = None
    fpr: float | None = None  # modelled
    fnr: float | None = None
    true_fpr: float | None = None
    true_fnr: float | None = None
    start: tuple[int, int] | None = None


@dataclass(frozen=True)
class CommsConfig:
    model: CommsModel = CommsModel.PERFECT
    range: float = float("inf")


@dataclass(frozen=True)
class RunConfig:
    runs: int = 5000
    seed: int = 0
    block_size: int = 1000  # runs per random stream: results depend on it, never on batching
    max_steps: int = 20000


@dataclass(frozen=True)
class ExperimentConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    radiation: RadiationConfig = field(default_factory=RadiationConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    sprt: SPRTConfig = field(default_factory=SPRTConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    agent: tuple[AgentConfig, ...] = ()
    comms: CommsConfig = field(default_factory=CommsConfig)
    run: RunConfig = field(default_factory=RunConfig)

    @property
    def n_agents(self) -> int:
        return len(self.agent) if self.agent else self.search.agents

    def to_dict(self) -> dict[str, Any]:
        """Plain TOML/JSON-ready values (enums as their strings); a section whose model comes
        from a ``file`` lists no builder keys, so the dictionary reads back as it is."""
        data = _plain(dataclasses.asdict(self))
        for section, keys in MODEL_BUILDER_KEYS.items():
            if data[section].get("file") is not None:
                for key in keys:
                    data[section].pop(key, None)
        return data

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
        # Bumped whenever the engine draws its random numbers differently, so that a store
        # written by an older version is never mixed with new blocks.
        data["random_streams"] = RANDOM_STREAMS_VERSION
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def replace_run(self, **changes: Any) -> ExperimentConfig:
        return dataclasses.replace(self, run=dataclasses.replace(self.run, **changes))

    def with_strategies(self, names: list[str]) -> ExperimentConfig:
        data = self.to_dict()
        data["search"]["strategy"] = names
        return config_from_dict(data)


SECTIONS: dict[str, type] = {
    "grid": GridConfig, "world": WorldConfig, "sensor": SensorConfig, "radiation": RadiationConfig,
    "model": ModelConfig, "sprt": SPRTConfig,
    "search": SearchConfig, "comms": CommsConfig, "run": RunConfig,
}


def _plain(value: Any) -> Any:
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a TOML configuration file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"configuration file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: not valid TOML ({error})") from None
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not UTF-8 text (byte 0x{error.object[error.start]:02x} at "
                         f"position {error.start}); a configuration file is TOML") from None
    try:
        return config_from_dict(data, base=path.parent)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None


def default_config() -> ExperimentConfig:
    """The default experiment of the default experiment (docs/concepts/simulation.md)."""
    return ExperimentConfig()


# Keys that build a model; a section with ``file`` takes none of them.
MODEL_BUILDER_KEYS = {
    "world": ("motion", "stay", "connectivity"),
    "model": ("fpr", "fnr", "calibrated", "prior", "prior_variance", "p_present", "motion", "stay",
              "connectivity"),
}


def config_from_dict(data: Mapping[str, Any], base: str | Path | None = None) -> ExperimentConfig:
    """Validate a configuration given as nested dictionaries (as TOML reads it).

    Relative model ``file`` paths are taken from ``base`` (the configuration file's folder;
    default: the working directory).
    """
    data = copy.deepcopy(dict(data))
    for name, builder_keys in MODEL_BUILDER_KEYS.items():
        section = data.get(name)
        if isinstance(section, dict) and section.get("file") is not None:
            given = [k for k in builder_keys if k in section]
            if given:
                raise ValueError(f"[{name}] file = {section['file']!r} declares the whole model; "
                                 f"remove {', '.join(repr(k) for k in given)} (or the file)")
            if not isinstance(section["file"], str):
                raise ValueError(f"{name}.file must be a path (a string), got {section['file']!r}")
            path = Path(base or ".") / section["file"]
            if not path.is_file():
                raise ValueError(f"{name}.file: no model file {str(path)!r}")
            section["file"] = str(path.resolve())
    allowed = sorted([*SECTIONS, "agent"])
    for key in data:
        if key not in SECTIONS and key != "agent":
            raise ValueError(f"unknown section [{key}]; allowed sections: {', '.join(allowed)}")
    sections: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        section = data.get(name, {})
        if not isinstance(section, dict):
            raise ValueError(f"[{name}] must be a table, got {section!r}")
        sections[name] = _build_section(name, cls, section)
    agents_raw = data.get("agent", [])
    if not isinstance(agents_raw, list):
        raise ValueError("agents are given as [[agent]] tables")
    for i, table in enumerate(agents_raw):
        if not isinstance(table, dict):
            raise ValueError(f"[agent {i + 1}] must be a table (agents are given as [[agent]] "
                             f"tables), got {table!r}")
    agents = tuple(_build_section(f"agent {i + 1}", AgentConfig, a) for i, a in enumerate(agents_raw))
    config = ExperimentConfig(agent=agents, **sections)
    _check(config)
    return config


def _build_section(name: str, cls: type, values: Mapping[str, Any]) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    converted: dict[str, Any] = {}
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f"unknown key {key!r} in [{name}]; allowed keys: {', '.join(fields)}")
        converted[key] = _convert(f"{name}.{key}", fields[key].type, value)
    return cls(**converted)


def _convert(where: str, annotation: Any, value: Any) -> Any:
    text = str(annotation)
    enums = {"SensorKind": SensorKind, "PriorShape": PriorShape, "Statistic": Statistic, "StrategyName": StrategyName,
             "TargetMethod": TargetMethod, "CommsModel": CommsModel, "Motion": Motion,
             "FilterChoice": FilterChoice}
    if "tuple[tuple[int, int]" in text:
        pairs = isinstance(value, list) and value and all(
            isinstance(v, list) and len(v) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in v) for v in value)
        if not pairs:
            raise ValueError(f"{where} must be a non-empty list of [row, col] integer pairs")
        return tuple((v[0], v[1]) for v in value)
    if text.startswith("str"):
        if not isinstance(value, str):
            raise ValueError(f"{where} must be a string, got {value!r}")
        return value
    if "tuple[StrategyName" in text:
        names = [value] if isinstance(value, str) else value
        if not isinstance(names, list) or not names:
            raise ValueError(f"{where} must be a strategy name or a non-empty list of names")
        return tuple(_enum(where, StrategyName, v) for v in names)
    for enum_name, enum_type in enums.items():
        if text.startswith(enum_name):
            return None if value is None else _enum(where, enum_type, value)
    if "tuple[int, int]" in text:
        integers = isinstance(value, list) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value)
        if not (integers and len(value) == 2):
            raise ValueError(f"{where} must be a [row, col] pair of integers, got {value!r}")
        return (value[0], value[1])
    if text.startswith("bool"):
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false, got {value!r}")
        return value
    if text.startswith("int"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be an integer, got {value!r}")
        return value
    if text.startswith("float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} must be a number, got {value!r}")
        return float(value)
    return value


def _enum(where: str, enum_type: type[enum.Enum], value: Any) -> Any:
    try:
        return enum_type(value)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in enum_type)
        raise ValueError(f"{where} = {value!r} is not allowed; allowed: {allowed}") from None


def _check(config: ExperimentConfig) -> None:
    def positive_int(where: str, value: int, minimum: int = 1) -> None:
        if value < minimum:
            raise ValueError(f"{where} must be >= {minimum}, got {value!r}")

    def probability(where: str, value: float | None, open_interval: bool = False) -> None:
        if value is None:
            return
        ok = 0.0 < value < 1.0 if open_interval else 0.0 <= value <= 1.0
        if not ok:
            bounds = "strictly between 0 and 1" if open_interval else "in [0, 1]"
            raise ValueError(f"{where} must be {bounds}, got {value!r}")

    positive_int("grid.rows", config.grid.rows)
    positive_int("grid.cols", config.grid.cols)
    if config.grid.cells is not None:
        cells = config.grid.cells
        if any(r < 0 or c < 0 for r, c in cells):
            raise ValueError("grid.cells must hold non-negative [row, col] pairs")
        if len(set(cells)) != len(cells):
            raise ValueError("grid.cells lists a cell twice")
    n = len(config.grid.cells) if config.grid.cells is not None else config.grid.rows * config.grid.cols
    for section in (config.world, config.model):
        name = "world" if section is config.world else "model"
        probability(f"{name}.stay", section.stay)
        if section.connectivity not in (4, 8):
            raise ValueError(f"{name}.connectivity must be 4 or 8, got {section.connectivity!r}")
    probability("sensor.fpr", config.sensor.fpr)
    probability("sensor.fnr", config.sensor.fnr)
    # The agents' model must be informative and strictly inside (0, 1) for the fast path.
    probability("model.fpr", config.model.fpr, open_interval=True)
    probability("model.fnr", config.model.fnr, open_interval=True)
    if config.model.fpr + config.model.fnr >= 1:
        raise ValueError(f"model.fpr + model.fnr must be < 1 (an informative sensor), got "
                         f"{config.model.fpr} + {config.model.fnr}")
    probability("model.p_present", config.model.p_present, open_interval=True)
    positive_int("model.particles", config.model.particles)
    if not config.model.prior_variance > 0:
        raise ValueError(f"model.prior_variance must be positive, got {config.model.prior_variance!r}")
    probability("sprt.alpha", config.sprt.alpha, open_interval=True)
    probability("sprt.beta", config.sprt.beta, open_interval=True)
    if config.sprt.alpha + config.sprt.beta >= 1:
        raise ValueError(f"sprt.alpha + sprt.beta must be < 1, got {config.sprt.alpha} + "
                         f"{config.sprt.beta}")
    if config.model.prior is PriorShape.GAUSSIAN and config.search.targets == 0:
        raise ValueError("model.prior = 'gaussian' is centred on the true target, but "
                         "search.targets = 0; use prior = 'uniform' for runs without a target")
    # Every key is checked whether or not the chosen strategies read it: a bad value is a
    # mistake even where it happens to be ignored (and would surface in the next study).
    names = [s.value for s in config.search.strategy]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ValueError(f"search.strategy lists {name!r} twice; give each strategy once")
    probability("search.epsilon", config.search.epsilon)
    if not config.search.radius > 0:
        raise ValueError(f"search.radius must be positive, got {config.search.radius!r}")
    if not 0 < config.search.look_cost < math.inf:
        raise ValueError(f"search.look_cost must be a positive finite number, got "
                         f"{config.search.look_cost!r}")
    if not 0 <= config.search.travel_cost < math.inf:
        raise ValueError(f"search.travel_cost must be a finite number >= 0, got "
                         f"{config.search.travel_cost!r}")
    positive_int("search.agents", config.search.agents)
    positive_int("search.targets", config.search.targets, minimum=0)
    if config.search.targets > n:
        raise ValueError(f"search.targets = {config.search.targets} exceeds the {n} cells of the grid")
    positive_int("search.max_targets", config.search.target_limit)
    if config.agent and config.search.agents not in (1, len(config.agent)):
        raise ValueError(f"search.agents = {config.search.agents} but {len(config.agent)} [[agent]] tables")
    for i, agent in enumerate(config.agent):
        for key in ("fpr", "fnr"):
            probability(f"agent {i + 1}.{key}", getattr(agent, key), open_interval=True)
        for key in ("true_fpr", "true_fnr"):
            probability(f"agent {i + 1}.{key}", getattr(agent, key))
        inside = (agent.start in set(config.grid.cells) if config.grid.cells is not None
                  else agent.start is not None and 0 <= agent.start[0] < config.grid.rows
                  and 0 <= agent.start[1] < config.grid.cols)
        if agent.start is not None and not inside:
            raise ValueError(f"agent {i + 1}.start {list(agent.start)} is outside the grid")
    if not config.comms.range > 0:
        raise ValueError(f"comms.range must be positive, got {config.comms.range!r}")
    from rocsafe_dbn.models.radiation import RadiationSensor

    try:  # validated even when the binary sensor is used
        RadiationSensor(**dataclasses.asdict(config.radiation))  # names the field
    except ValueError as error:
        raise ValueError(f"[radiation] {error}") from None
    positive_int("run.runs", config.run.runs)
    positive_int("run.block_size", config.run.block_size)
    positive_int("run.max_steps", config.run.max_steps)
    if config.run.seed < 0:
        raise ValueError(f"run.seed must be a non-negative integer, got {config.run.seed!r}")
