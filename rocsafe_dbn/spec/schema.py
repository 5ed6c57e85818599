"""The JSON Schema of each kind of input file (``rocsafe-dbn schema KIND``).

A TOML file read into JSON-like values (``tomllib``) is an instance of its schema, so an
editor with a TOML language server (Taplo, VS Code's "Even Better TOML") validates and
completes the file from it. The schema states types, allowed values and ranges of each key;
contradictions between keys (``model.fpr + model.fnr < 1``) are checked when the file is read.
"""

from __future__ import annotations

import copy
import math
from typing import Any

from pydantic import TypeAdapter

__all__ = ["KINDS", "json_schema"]

DIALECT = "https://json-schema.org/draft/2020-12/schema"
KINDS = ("simulate", "study", "drones")


def json_schema(kind: str) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a ``kind`` of file: ``"simulate"`` (an experiment
    configuration), ``"study"`` (a configuration plus ``[sweep]``) or ``"drones"`` (a drone
    file's ``[[drone]]`` tables).

    Raises
    ------
    ValueError
        An unknown ``kind``.
    """
    from rocsafe_dbn.spec.drones import _DroneFileTables
    from rocsafe_dbn.spec.experiment import ExperimentSpec

    if kind == "simulate":
        schema = ExperimentSpec.model_json_schema()
    elif kind == "study":
        schema = _study_schema(ExperimentSpec.model_json_schema())
    elif kind == "drones":
        schema = TypeAdapter(_DroneFileTables).json_schema()
    else:
        raise ValueError(f"unknown schema {kind!r}; allowed: {', '.join(KINDS)}")
    return {"$schema": DIALECT, **_finite_defaults(schema)}


def _study_schema(experiment: dict[str, Any]) -> dict[str, Any]:
    schema = copy.deepcopy(experiment)
    schema["title"] = "rocsafe-dbn study file"
    values = {"type": "array", "minItems": 1}
    # "model.p_present" = [...] or, as TOML dotted keys, [sweep.model] p_present = [...].
    schema["properties"]["sweep"] = {
        "description": "dotted section.key paths of the configuration, each with its list of "
                       "values; the study is their Cartesian product",
        "type": "object",
        "minProperties": 1,
        "patternProperties": {r"^[a-z_]+\.[a-z_]+$": values},
        "additionalProperties": {"type": "object", "additionalProperties": values,
                                 "minProperties": 1},
    }
    schema["required"] = ["sweep"]
    return schema


def _finite_defaults(value: Any) -> Any:
    """JSON has no infinity: an infinite default (no limit) is written as the string "inf",
    as TOML writes it."""
    if isinstance(value, float) and not math.isfinite(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, dict):
        return {k: _finite_defaults(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_defaults(v) for v in value]
    return value
