"""The constrained values of the specification: numbers, probabilities, choices, cell pairs.

Each type checks its value and writes its bounds into the JSON Schema, so a range is stated
once. A refusal is a pydantic error whose message is what follows the key's name
(``"must be in [0, 1], got 1.5"``); :mod:`rocsafe_dbn.spec.errors` puts the key in front.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    GetCoreSchemaHandler,
    GetJsonSchemaHandler,
    Strict,
    ValidationError,
    WrapValidator,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, PydanticCustomError, core_schema

from rocsafe_dbn.strategies.names import StrategyName

__all__ = [
    "Bound",
    "Cell",
    "Cells",
    "Choice",
    "Connectivity",
    "Count",
    "Flag",
    "Integer",
    "NonNegative",
    "NonNegativeFinite",
    "NonNegativeInt",
    "Number",
    "OpenProbability",
    "Positive",
    "PositiveFinite",
    "Probability",
    "Seed",
    "Spacing",
    "Strategies",
    "Text",
    "bound",
    "none_is",
]


@dataclass(frozen=True)
class Bound:
    """The allowed values of a number: ``test`` decides, ``allowed`` says it in words (after
    "must be"), ``schema`` holds the JSON Schema keywords that state the same bound."""

    test: Callable[[Any], bool]
    allowed: str
    schema: tuple[tuple[str, Any], ...] = ()

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> CoreSchema:
        return core_schema.no_info_after_validator_function(self._check, handler(source))

    def __get_pydantic_json_schema__(self, schema: CoreSchema,
                                     handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        value = handler(schema)
        value.update(dict(self.schema))
        return value

    def _check(self, value: Any) -> Any:
        if not self.test(value):
            raise PydanticCustomError("out_of_range", "must be {allowed}, got {value}",
                                      {"allowed": self.allowed, "value": repr(value)})
        return value


def bound(test: Callable[[Any], bool], allowed: str, **schema: Any) -> Bound:
    return Bound(test, allowed, tuple(schema.items()))


# Strict: a string, a boolean or (for integers) a float is refused, not converted; an integer
# is a number (converted to float).
Integer = Annotated[int, Strict()]
Number = Annotated[float, Strict()]
Flag = Annotated[bool, Strict()]
Text = Annotated[str, Strict()]

Count = Annotated[int, Strict(), bound(lambda v: v >= 1, ">= 1", minimum=1)]
NonNegativeInt = Annotated[int, Strict(), bound(lambda v: v >= 0, ">= 0", minimum=0)]
Seed = Annotated[int, Strict(), bound(lambda v: v >= 0, "a non-negative integer", minimum=0)]
Connectivity = Annotated[int, Strict(), bound(lambda v: v in (4, 8), "4 or 8", enum=[4, 8])]
Probability = Annotated[float, Strict(), bound(lambda v: 0.0 <= v <= 1.0, "in [0, 1]",
                                               minimum=0, maximum=1)]
OpenProbability = Annotated[float, Strict(), bound(lambda v: 0.0 < v < 1.0,
                                                   "strictly between 0 and 1",
                                                   exclusiveMinimum=0, exclusiveMaximum=1)]
Positive = Annotated[float, Strict(), bound(lambda v: v > 0, "positive", exclusiveMinimum=0)]
NonNegative = Annotated[float, Strict(), bound(lambda v: v >= 0, ">= 0", minimum=0)]
PositiveFinite = Annotated[float, Strict(), bound(lambda v: 0 < v < math.inf,
                                                  "a positive finite number", exclusiveMinimum=0)]
NonNegativeFinite = Annotated[float, Strict(), bound(lambda v: 0 <= v < math.inf,
                                                     "a finite number >= 0", minimum=0)]


def _in_words(message: str) -> Callable[[Any, Callable[[Any], Any]], Any]:
    """A wrap validator that refuses any malformed value with one message (``message`` may
    name ``{value}``), so that a pair of cells is "a [row, col] pair", not "item 1 of ..."."""

    def validate(value: Any, handler: Callable[[Any], Any]) -> Any:
        try:
            return handler(value)
        except ValidationError:
            raise PydanticCustomError("malformed", message, {"value": repr(value)}) from None

    return validate


@dataclass(frozen=True)
class Choice:
    """An enum given by its value (``"uniform"``) or as a member; a refusal lists the values
    allowed. Use as ``Annotated[PriorShape, Choice()]``."""

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> CoreSchema:
        allowed = ", ".join(repr(member.value) for member in source)

        def validate(value: Any, next_: Callable[[Any], Any]) -> Any:
            try:
                return next_(value)
            except ValidationError:
                raise PydanticCustomError("choice", "= {value} is not allowed; allowed: {allowed}",
                                          {"value": repr(value), "allowed": allowed}) from None

        return core_schema.no_info_wrap_validator_function(validate, handler(source))


@dataclass(frozen=True)
class _OneOrMany:
    """A list that may be written as its one item: ``"random"`` means ``["random"]``."""

    message: str

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler) -> CoreSchema:
        inner = handler(source)

        def validate(value: Any, next_: Callable[[Any], Any]) -> Any:
            if isinstance(value, (str, enum.Enum)):
                value = [value]
            if not isinstance(value, (list, tuple)) or not value:
                raise PydanticCustomError("malformed", self.message, {"value": repr(value)})
            return next_(value)

        return core_schema.no_info_wrap_validator_function(validate, inner)

    def __get_pydantic_json_schema__(self, schema: CoreSchema,
                                     handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        many = handler(schema)
        many["minItems"] = 1
        return {"anyOf": [many["items"], many]}


def _once_each(values: tuple[Any, ...]) -> tuple[Any, ...]:
    for i, value in enumerate(values):
        if value in values[:i]:
            shown = value.value if isinstance(value, enum.Enum) else value
            raise PydanticCustomError("duplicate", "lists {value} twice; give each {item} once",
                                      {"value": repr(shown), "item": "strategy"})
    return values


def _cells_apart(cells: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int], ...]:
    if any(r < 0 or c < 0 for r, c in cells):
        raise PydanticCustomError("out_of_range", "must hold non-negative [row, col] pairs")
    if len(set(cells)) != len(cells):
        raise PydanticCustomError("duplicate", "lists a cell twice")
    return cells


def none_is(value: Any) -> BeforeValidator:
    """JSON's ``null`` standing for ``value`` (JSON has no infinity)."""
    return BeforeValidator(lambda given: value if given is None else given)


Cell = Annotated[tuple[Integer, Integer],
                 WrapValidator(_in_words("must be a [row, col] pair of integers, got {value}"))]
Cells = Annotated[tuple[tuple[Integer, Integer], ...], Field(min_length=1),
                  WrapValidator(_in_words("must be a non-empty list of [row, col] integer pairs")),
                  AfterValidator(_cells_apart)]
# Metres between cell centres: one number, or [north_south, east_west].
Spacing = Annotated[PositiveFinite | tuple[PositiveFinite, PositiveFinite],
                    WrapValidator(_in_words("must be a positive number of metres or a pair "
                                            "[north_south, east_west] of them, got {value}"))]
# A strategy, or a non-empty list of different ones.
Strategies = Annotated[tuple[Annotated[StrategyName, Choice()], ...],
                       _OneOrMany("must be a strategy name or a non-empty list of names"),
                       AfterValidator(_once_each)]
