"""From pydantic's validation errors to the project's one-line ``ValueError`` messages.

A spec names the key (``search.agents``) and says what is allowed. Pydantic collects every
error of a value; the one reported is the first by kind (an unknown section or key, then a
wrong type, then a value out of range, then a contradiction between keys), in file order.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic_core import ErrorDetails, PydanticCustomError

__all__ = ["contradiction", "first_error", "load_toml", "parse_toml", "type_message"]

# Pydantic's type errors, in the words "<key> must be ...".
_TYPE_WORDS = {
    "int_type": "an integer", "int_parsing": "an integer", "int_from_float": "an integer",
    "float_type": "a number", "float_parsing": "a number",
    "bool_type": "true or false", "bool_parsing": "true or false",
    "string_type": "a string",
}
UNKNOWN = ("unexpected_keyword_argument", "extra_forbidden")
TABLE = ("dataclass_type", "model_type", "dict_type", "tuple_type", "list_type",
         "dataclass_exact_type", "model_attributes_type")
# Raised by the spec's own types (rocsafe_dbn.spec.types): the message follows the key.
OWN = ("out_of_range", "choice", "malformed", "duplicate")


def contradiction(message: str) -> PydanticCustomError:
    """A cross-key refusal: ``message`` names every key involved."""
    return PydanticCustomError("contradiction", message)


def _rank(error: ErrorDetails) -> int:
    kind = error["type"]
    if kind in UNKNOWN:
        return 0 if len(error["loc"]) == 1 else 1
    if kind == "contradiction":
        return 3
    return 2 if kind in ("out_of_range", "duplicate") else 1


def first_error(errors: Sequence[ErrorDetails]) -> ErrorDetails:
    """The error reported (stable: pydantic lists them in field order)."""
    return sorted(errors, key=_rank)[0]


def type_message(error: ErrorDetails, where: str) -> str | None:
    """``<where> must be ..., got ...`` for the spec's own refusals and pydantic's type errors;
    ``None`` for other kinds (left to the caller: unknown keys, tables)."""
    kind = error["type"]
    if kind == "contradiction":
        return error["msg"]
    if kind in OWN:
        return f"{where} {error['msg']}"
    words = _TYPE_WORDS.get(kind)
    if words is not None:
        return f"{where} must be {words}, got {error['input']!r}"
    return None


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """The tables of TOML ``text``; ``source`` names it in the error."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{source}: not valid TOML ({error})") from None


def load_toml(path: str | Path, kind: str) -> dict[str, Any]:
    """The tables of the TOML file at ``path``; ``kind`` (``"configuration"``, ``"study"``,
    ``"drone"``) names the file in the errors.

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    ValueError
        The file is not UTF-8 text, or not TOML; the message names the file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{kind} file {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path} is not UTF-8 text (byte 0x{error.object[error.start]:02x} at "
                         f"position {error.start}); a {kind} file is TOML") from None
    return parse_toml(text, str(path))
