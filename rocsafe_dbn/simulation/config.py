"""Experiment configuration: the names under which code and notebooks have read it.

The configuration is the experiment specification of :mod:`rocsafe_dbn.spec`
(:class:`~rocsafe_dbn.spec.ExperimentSpec`, its sections and its loaders); this module
re-exports it under the older names.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rocsafe_dbn.choices import CommsModel, FilterChoice, Motion, SensorKind, TargetMethod
from rocsafe_dbn.spec.experiment import (
    MODEL_BUILDER_KEYS,
    RANDOM_STREAMS_VERSION,
    SECTIONS,
    AgentConfig,
    CommsConfig,
    ExperimentSpec,
    GridConfig,
    ModelConfig,
    RadiationConfig,
    RunConfig,
    SearchConfig,
    SensorConfig,
    SPRTConfig,
    WorldConfig,
)

ExperimentConfig = ExperimentSpec

__all__ = [
    "MODEL_BUILDER_KEYS",
    "RANDOM_STREAMS_VERSION",
    "SECTIONS",
    "AgentConfig",
    "CommsConfig",
    "CommsModel",
    "ExperimentConfig",
    "FilterChoice",
    "GridConfig",
    "ModelConfig",
    "Motion",
    "RadiationConfig",
    "RunConfig",
    "SPRTConfig",
    "SearchConfig",
    "SensorConfig",
    "SensorKind",
    "TargetMethod",
    "WorldConfig",
    "config_from_dict",
    "default_config",
    "load_config",
]


def load_config(path: str | Path) -> ExperimentSpec:
    """Read and validate a TOML configuration file (:meth:`ExperimentSpec.load`)."""
    return ExperimentSpec.load(path)


def config_from_dict(data: Mapping[str, Any], base: str | Path | None = None) -> ExperimentSpec:
    """Validate a configuration given as nested dictionaries (:meth:`ExperimentSpec.from_dict`)."""
    return ExperimentSpec.from_dict(data, base=base)


def default_config() -> ExperimentSpec:
    """The default experiment (docs/concepts/simulation.md)."""
    return ExperimentSpec()
