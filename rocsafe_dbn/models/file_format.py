"""The shape of a model file (``"format": "rocsafe-dbn/2tbn"``), checked before anything is built.

:meth:`~rocsafe_dbn.models.TwoTBN.from_dict` reads a file in three passes, each naming the JSON
path of the first bad value (``variables[2].states``, ``transition[3].values[0][1]``,
``layout.cells``):

1. the file's shape (:class:`ModelFile`, a pydantic model): the keys, their JSON types;
2. every CPD's parameters: numbers where numbers belong, then the CPD's own checks (a table's
   columns sum to 1 within ``1e-9``, a rate is a probability, ...);
3. the model's structure (the declaration's own validation, whose errors carry the path): CPD
   shapes against the variables' cardinalities, the layout against the location variables.

An agent's model (the default) also needs sensor rates an agent can search with, as the
configuration's ``[model]`` keys: ``fpr`` and ``fnr`` strictly inside (0, 1), ``fpr + fnr < 1``.
A simulated world's detector may be any pair of probabilities.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictInt, StrictStr, ValidationError

from rocsafe_dbn._text import shown
from rocsafe_dbn.models.network import MODEL_FORMAT


class _Entry(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class VariableEntry(_Entry):
    """One variable: a name, a role and its states' names (at least one)."""

    name: StrictStr
    role: Literal["hidden", "control", "evidence"]
    states: list[StrictStr] = Field(min_length=1)


class CPDEntry(BaseModel):
    """One CPD: its kind, variable and parents; its parameters depend on the kind."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)

    kind: StrictStr
    variable: StrictStr
    parents: list[StrictStr] = []


class HypothesisEntry(_Entry):
    """The presence question: H0 is every variable in state ``absent``."""

    variables: list[StrictStr] = Field(min_length=1)
    absent: StrictInt


class LayoutEntry(_Entry):
    """The agents' layout: the cells as ``[row, col]`` pairs and each agent's variables."""

    cells: list[Annotated[list[StrictInt], Field(min_length=2, max_length=2)]] = Field(
        min_length=1)
    actions: list[StrictStr] = Field(min_length=1)
    locations: list[StrictStr] = Field(min_length=1)
    readings: list[StrictStr] = Field(min_length=1)


class ModelFile(_Entry):
    """A whole model file (what :meth:`~rocsafe_dbn.models.TwoTBN.to_dict` writes)."""

    format: Literal["rocsafe-dbn/2tbn"]
    version: StrictInt
    name: StrictStr = "model"
    variables: list[VariableEntry] = Field(min_length=1)
    initial: list[CPDEntry]
    transition: list[CPDEntry]
    hypothesis: HypothesisEntry | None = None
    layout: LayoutEntry | None = None


def json_path(location: Sequence[str | int]) -> str:
    """``("variables", 2, "states") -> "variables[2].states"``."""
    out = ""
    for part in location:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_model_file(data: object) -> ModelFile:
    """The file's shape checked, or a ValueError naming the JSON path of the first bad value."""
    if not isinstance(data, Mapping):
        raise ValueError(f"a model file holds one JSON object ({{\"format\": "
                         f"\"{MODEL_FORMAT}\", ...}}), got {_json_type(data)}")
    try:
        return ModelFile.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        where = json_path(first["loc"]) or "the top level"
        got = "" if first["type"] == "missing" else f", got {_brief(first.get('input'))}"
        message = first["msg"].split(" or instance of ")[0]  # the class name means nothing in JSON
        raise ValueError(f"{where}: {message[:1].lower()}{message[1:]}{got}") from None


def check_numbers(value: Any, path: str) -> None:
    """Raise a ValueError naming the first leaf of ``value`` (nested lists) that is not a
    finite number (a string, null, a boolean, an object)."""
    stack: list[tuple[Any, str]] = [(value, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, list):
            stack.extend((child, f"{where}[{i}]") for i, child in reversed(list(enumerate(item))))
        elif isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
            raise ValueError(f"{where}: expected a number, got {_brief(item)}")


def check_agent_rates(kind: str, parameters: Mapping[str, Any], path: str) -> None:
    """An agent's detector as the ``[model]`` keys check it: ``0 < fpr, fnr < 1`` and
    ``fpr + fnr < 1`` (else a reading is no evidence of the target, or evidence against it)."""
    if "fpr" not in parameters or "fnr" not in parameters or kind == "radiation_sensor":
        return
    fprs, fnrs = parameters["fpr"], parameters["fnr"]
    pairs = (list(enumerate(zip(fprs, fnrs))) if isinstance(fprs, list)
             else [(None, (fprs, fnrs))])
    for i, (fpr, fnr) in pairs:
        index = "" if i is None else f"[{i}]"
        for name, value in (("fpr", fpr), ("fnr", fnr)):
            if not 0.0 < value < 1.0:
                raise ValueError(f"{path}.{name}{index}: an agent's sensor rate must be strictly "
                                 f"between 0 and 1 (as model.{name}), got {shown(value)}")
        if fpr + fnr >= 1.0:
            raise ValueError(f"{path}.fpr{index} + {path}.fnr{index}: an agent's sensor must be "
                             f"informative, fpr + fnr < 1 (as model.fpr + model.fnr), got "
                             f"{shown(fpr)} + {shown(fnr)}")


def _json_type(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, list):
        return "a list"
    return f"{type(value).__name__} {_brief(value)}"


def _brief(value: object, limit: int = 60) -> str:
    """``shown(value)``, cut to ``limit`` characters (a bad value may be a whole table)."""
    text = shown(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."
