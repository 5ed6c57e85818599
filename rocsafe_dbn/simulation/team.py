"""The searching team of an experiment: per-agent strategy, start, and the sensors the
configuration declares (modelled and true); :mod:`~rocsafe_dbn.simulation.scenario` turns them
into the declared models the engine reads."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.sensors import BinarySensor, SensorRates
from rocsafe_dbn.simulation.config import ExperimentConfig, SensorKind
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, strategy_parameters


@dataclass(frozen=True, eq=False)
class Team:
    """Resolved per-agent settings (``A`` agents).

    ``sensors[a]`` is what agent ``a`` believes of its detector (the rates of its model);
    ``true_sensors[a]`` is what the simulated world uses (a
    :class:`~rocsafe_dbn.models.sensors.SensorRates` or a
    :class:`~rocsafe_dbn.models.radiation.RadiationSensor`). ``starts[a]`` is a fixed start cell
    or -1 (a uniformly random cell per run).
    """

    label: str
    strategies: tuple[StrategyName, ...]
    sensors: tuple[BinarySensor, ...]
    true_sensors: tuple[Any, ...]
    starts: np.ndarray

    @property
    def size(self) -> int:
        return len(self.strategies)

    def groups(self) -> list[tuple[StrategyName, np.ndarray]]:
        """Agents grouped by strategy (each group is one batched strategy call)."""
        names = sorted(set(self.strategies), key=list(StrategyName).index)
        return [(s, np.array([a for a, t in enumerate(self.strategies) if t is s])) for s in names]


def config_grid(config: ExperimentConfig) -> Grid:
    """The grid ``[grid]`` declares: its explicit cells, or the ``rows x cols`` lattice."""
    if config.grid.cells is not None:
        return Grid.from_cells(list(config.grid.cells))
    return Grid.lattice(config.grid.rows, config.grid.cols)


def modelled_rates(config: ExperimentConfig) -> tuple[float, float]:
    """The agents' shared sensor model ``(fpr, fnr)``: ``[model]``, or with
    ``calibrated = true`` what the true sensor implies (for the radiation sensor, the
    grid-average rates of :func:`~rocsafe_dbn.models.radiation.calibrate`)."""
    if not config.model.calibrated:
        return config.model.fpr, config.model.fnr
    if config.sensor.kind is SensorKind.BINARY:
        return config.sensor.fpr, config.sensor.fnr
    from rocsafe_dbn.models.radiation import calibrate

    rates = calibrate(radiation_sensor(config), config_grid(config))
    # Keep the fast path's rates strictly inside (0, 1).
    clip = lambda p: float(min(max(p, 1e-9), 1.0 - 1e-9))  # noqa: E731
    return clip(rates.fpr_mean), clip(rates.fnr)


def radiation_sensor(config: ExperimentConfig) -> Any:
    from rocsafe_dbn.models.radiation import RadiationSensor

    return RadiationSensor(**dataclasses.asdict(config.radiation))


def teams(config: ExperimentConfig) -> list[Team]:
    """The teams an experiment compares: one per listed strategy, or the one declared team."""
    grid = config_grid(config)
    model_fpr, model_fnr = modelled_rates(config)
    radiation = radiation_sensor(config) if config.sensor.kind is SensorKind.RADIATION else None

    def true_sensor(fpr: float | None, fnr: float | None) -> Any:
        if radiation is not None:
            return radiation
        return SensorRates(config.sensor.fpr if fpr is None else fpr,
                           config.sensor.fnr if fnr is None else fnr)

    if config.agent:
        strategies = tuple(a.strategy or config.search.strategy[0] for a in config.agent)
        label = strategies[0].value if len(set(strategies)) == 1 else "mixed(" + "+".join(
            s.value for s in strategies) + ")"
        return [Team(
            label=label,
            strategies=strategies,
            sensors=tuple(BinarySensor(model_fpr if a.fpr is None else a.fpr,
                                       model_fnr if a.fnr is None else a.fnr) for a in config.agent),
            true_sensors=tuple(true_sensor(a.true_fpr, a.true_fnr) for a in config.agent),
            starts=np.array([-1 if a.start is None else grid.index(a.start) for a in config.agent],
                            dtype=np.int64),
        )]
    k = config.search.agents
    return [Team(
        label=s.value,
        strategies=(s,) * k,
        sensors=(BinarySensor(model_fpr, model_fnr),) * k,
        true_sensors=(true_sensor(None, None),) * k,
        starts=np.full(k, -1, dtype=np.int64),
    ) for s in config.search.strategy]


def build_strategy(name: StrategyName, grid: Grid, config: ExperimentConfig) -> Strategy:
    """The strategy ``name`` with its parameters taken from the ``[search]`` section."""
    shared = {"epsilon": config.search.epsilon, "radius": config.search.radius,
              "look_cost": config.search.look_cost, "travel_cost": config.search.travel_cost}
    params = {k: v for k, v in shared.items() if k in strategy_parameters(name)}
    return make_strategy(name, grid, **params)
