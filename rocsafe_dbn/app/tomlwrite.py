"""A small TOML writer for the app's exports (drone files and search configurations).

``tomllib`` only reads. The documents written here are plain: tables of scalars, arrays
and nested tables, and arrays of tables (``[[drone]]``, ``[[agent]]``). ``None`` values
are left out (TOML has no null: a missing key means the default).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["dumps"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _string(text: str) -> str:
    # A JSON string is a TOML basic string (same escapes), if characters beyond the BMP
    # stay literal (JSON's surrogate-pair escapes are not valid TOML) and DEL, which
    # JSON leaves alone but TOML forbids, is escaped.
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(name: str) -> str:
    return name if _BARE_KEY.match(name) else _string(name)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # round-trips exactly
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, Mapping):
        items = ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items() if v is not None)
        return "{" + items + "}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise ValueError(f"cannot write {type(value).__name__} {value!r} as TOML")


def _is_table_array(value: Any) -> bool:
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


def _table(prefix: str, table: Mapping[str, Any], lines: list[str], header: str | None) -> None:
    if header is not None:
        if lines:
            lines.append("")
        lines.append(header)
    nested = []
    for key, value in table.items():
        if value is None:
            continue
        if isinstance(value, Mapping) or _is_table_array(value):
            nested.append((key, value))
        else:
            lines.append(f"{_key(key)} = {_value(value)}")
    for key, value in nested:
        name = f"{prefix}{_key(key)}"
        if isinstance(value, Mapping):
            _table(f"{name}.", value, lines, f"[{name}]")
        else:
            for item in value:
                _table(f"{name}.", item, lines, f"[[{name}]]")


def dumps(document: Mapping[str, Any]) -> str:
    """``document`` as TOML text (``tomllib.loads`` reads it back equal, ``None`` values dropped).

    Examples
    --------
    >>> print(dumps({"run": {"runs": 10, "seed": 0}, "drone": [{"speed_m_s": 4.0}]}), end="")
    [run]
    runs = 10
    seed = 0
    <BLANKLINE>
    [[drone]]
    speed_m_s = 4.0
    """
    lines: list[str] = []
    _table("", document, lines, None)
    return "\n".join(lines) + "\n"
