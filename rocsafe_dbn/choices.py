"""The named choices that configuration files make and the code they configure reads.

They live here, apart from the configuration schema, so that the engine, the kernels and the
models can name a choice without importing the configuration.
"""

from __future__ import annotations

import enum


class TargetMethod(enum.Enum):
    """How several targets are searched for (docs/concepts/several.md)."""

    SEQUENTIAL = "sequential"
    OCCUPANCY = "occupancy"  # independent-cell map with a per-cell SPRT (simulation.occupancy_engine)


class SensorKind(enum.Enum):
    """What the simulated world reads with (docs/concepts/world-model.md)."""

    BINARY = "binary"  # readings are 1 with probability 1 - fnr at a target, fpr elsewhere
    RADIATION = "radiation"  # Poisson counts of a point source against a threshold ([radiation])


class Motion(enum.Enum):
    """How the target moves between readings."""

    STATIC = "static"  # it stays where it is
    RANDOM_WALK = "random_walk"  # a lazy random walk: stay with probability `stay`, else a neighbour


class FilterChoice(enum.Enum):
    """Which filter the agents run."""

    AUTO = "auto"  # chosen from the model's structure: the grid fast path where it applies
    EXACT = "exact"  # the generic exact filter, even where the fast path applies
    PARTICLE = "particle"  # the particle filter ([model] particles per agent and run)


class CommsModel(enum.Enum):
    """How messages between agents fare (docs/concepts/several.md)."""

    PERFECT = "perfect"  # every message arrives
    INVERSE_DISTANCE = "inverse_distance"  # P(arrive) = min(1, 1/d) within range, 0 beyond
