"""The searching team of an experiment: per-agent strategy, start, and the sensors the
configuration declares (modelled and true); :func:`~rocsafe_dbn.simulation.scenario.build_scenario`
makes the teams and turns them into the declared models the engine reads.

This module imports no configuration: the engine and the kernels read a :class:`Team`.
"""

from __future__ import annotations

import importlib
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from rocsafe_dbn.models.sensors import BinarySensor
from rocsafe_dbn.strategies import StrategyName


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


# Functions that read the configuration moved to the scenario builder; the old names here
# keep working for one release. They are looked up when first used, so that this module, which
# the engine imports, never imports the builder (nor, through it, the configuration).
_MOVED = ("teams", "config_grid", "modelled_rates", "radiation_sensor", "build_strategy")


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        warnings.warn(f"rocsafe_dbn.simulation.team.{name} moved to "
                      f"rocsafe_dbn.simulation.scenario.{name}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module("rocsafe_dbn.simulation.scenario"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
