"""The searching team of an experiment: per-agent strategy, sensor model and true sensor."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.simulation.config import ExperimentConfig, SensorKind
from rocsafe_dbn.simulation.radiation import RadiationSensor, calibrate
from rocsafe_dbn.strategies import Strategy, StrategyName, make_strategy, strategy_parameters


@dataclass(frozen=True, eq=False)
class Team:
    """Resolved per-agent settings (arrays of length ``A``).

    ``model_fpr``/``model_fnr`` are what each agent believes of its sensor; ``true_fpr``/
    ``true_fnr`` are what the simulated world uses. ``starts[a]`` is a fixed start cell or -1
    (a uniformly random cell per run).
    """

    label: str
    strategies: tuple[StrategyName, ...]
    model_fpr: np.ndarray
    model_fnr: np.ndarray
    true_fpr: np.ndarray
    true_fnr: np.ndarray
    starts: np.ndarray

    @property
    def size(self) -> int:
        return len(self.strategies)

    def groups(self) -> list[tuple[StrategyName, np.ndarray]]:
        """Agents grouped by strategy (each group is one batched strategy call)."""
        names = sorted(set(self.strategies), key=list(StrategyName).index)
        return [(s, np.array([a for a, t in enumerate(self.strategies) if t is s])) for s in names]


def modelled_rates(config: ExperimentConfig) -> tuple[float, float]:
    """The agents' shared sensor model ``(fpr, fnr)``: ``[model]``, or with
    ``calibrated = true`` what the true sensor implies (for the radiation sensor, the
    grid-average rates of :func:`~rocsafe_dbn.simulation.radiation.calibrate`)."""
    if not config.model.calibrated:
        return config.model.fpr, config.model.fnr
    if config.sensor.kind is SensorKind.BINARY:
        return config.sensor.fpr, config.sensor.fnr
    rates = calibrate(radiation_sensor(config), Grid.lattice(config.grid.rows, config.grid.cols))
    # Keep the fast path's rates strictly inside (0, 1).
    clip = lambda p: float(min(max(p, 1e-9), 1.0 - 1e-9))  # noqa: E731
    return clip(rates.fpr_mean), clip(rates.fnr)


def radiation_sensor(config: ExperimentConfig) -> RadiationSensor:
    return RadiationSensor(**dataclasses.asdict(config.radiation))


def teams(config: ExperimentConfig) -> list[Team]:
    """The teams an experiment compares: one per listed strategy, or the one declared team."""
    grid_cols = config.grid.cols
    model_fpr, model_fnr = modelled_rates(config)
    if config.agent:
        strategies = tuple(a.strategy or config.search.strategy[0] for a in config.agent)
        label = strategies[0].value if len(set(strategies)) == 1 else "mixed(" + "+".join(
            s.value for s in strategies) + ")"

        def pick(values: list, default: float) -> np.ndarray:
            return np.array([default if v is None else v for v in values], dtype=float)

        return [Team(
            label=label,
            strategies=strategies,
            model_fpr=pick([a.fpr for a in config.agent], model_fpr),
            model_fnr=pick([a.fnr for a in config.agent], model_fnr),
            true_fpr=pick([a.true_fpr for a in config.agent], config.sensor.fpr),
            true_fnr=pick([a.true_fnr for a in config.agent], config.sensor.fnr),
            starts=np.array([-1 if a.start is None else a.start[0] * grid_cols + a.start[1]
                             for a in config.agent], dtype=np.int64),
        )]
    k = config.search.agents
    return [Team(
        label=s.value,
        strategies=(s,) * k,
        model_fpr=np.full(k, model_fpr),
        model_fnr=np.full(k, model_fnr),
        true_fpr=np.full(k, config.sensor.fpr),
        true_fnr=np.full(k, config.sensor.fnr),
        starts=np.full(k, -1, dtype=np.int64),
    ) for s in config.search.strategy]


def build_strategy(name: StrategyName, grid: Grid, config: ExperimentConfig) -> Strategy:
    """The strategy ``name`` with its parameters taken from the ``[search]`` section."""
    shared = {"epsilon": config.search.epsilon, "radius": config.search.radius,
              "look_cost": config.search.look_cost, "travel_cost": config.search.travel_cost}
    params = {k: v for k, v in shared.items() if k in strategy_parameters(name)}
    return make_strategy(name, grid, **params)
