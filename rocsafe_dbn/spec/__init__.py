"""The typed specification of every input file and request body: one schema, one TOML loader.

- :class:`ExperimentSpec`: a search experiment (``rocsafe-dbn simulate``'s configuration file);
- :class:`~rocsafe_dbn.spec.study.Study`: a study file (an experiment plus a ``[sweep]``);
- :class:`~rocsafe_dbn.spec.drones.DroneSpec` and :class:`~rocsafe_dbn.spec.drones.DroneFile`:
  a drone file's ``[[drone]]`` tables.

Each is read with ``X.load(path)`` or ``X.from_dict(data)`` and written back with
``x.to_dict()``. A refusal is a ``ValueError`` naming the key (``search.agents``) and what is
allowed; :func:`json_schema` gives the JSON Schema of each kind of file
(``rocsafe-dbn schema``).
"""

from __future__ import annotations

from rocsafe_dbn.spec.drones import DroneFile, DroneSpec, DroneTable
from rocsafe_dbn.spec.errors import load_toml, parse_toml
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
    SurveyConfig,
    WorldConfig,
)
from rocsafe_dbn.spec.schema import KINDS, json_schema
from rocsafe_dbn.spec.study import Study, StudyPoint

__all__ = [
    "KINDS",
    "MODEL_BUILDER_KEYS",
    "RANDOM_STREAMS_VERSION",
    "SECTIONS",
    "AgentConfig",
    "CommsConfig",
    "DroneFile",
    "DroneSpec",
    "DroneTable",
    "ExperimentSpec",
    "GridConfig",
    "ModelConfig",
    "RadiationConfig",
    "RunConfig",
    "SPRTConfig",
    "SearchConfig",
    "SensorConfig",
    "Study",
    "StudyPoint",
    "SurveyConfig",
    "WorldConfig",
    "json_schema",
    "load_toml",
    "parse_toml",
]
