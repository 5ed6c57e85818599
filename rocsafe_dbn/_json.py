"""Strict JSON out: ``null`` where a number is undefined.

Python's :func:`json.dumps` writes ``NaN`` and ``Infinity`` by default, which no strict JSON
parser reads (``jq``, JavaScript's ``JSON.parse``, most JSON Schema tools). Every JSON document
the toolkit writes goes through :func:`dumps`, which writes ``null`` for those values (a
standard deviation of one run, a rate over no runs) and NumPy scalars and arrays as plain
numbers and lists.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["dumps", "plain"]


def plain(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` and NumPy values made plain."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):
        # NumPy scalars and arrays (checked by module so that writing JSON imports no NumPy).
        return plain(value.tolist())
    if isinstance(value, Mapping):
        return {key: plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [plain(item) for item in value]
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """:func:`json.dumps` of :func:`plain` ``(value)``, refusing any non-finite number left.

    Keyword arguments are those of :func:`json.dumps` (``indent``, ``sort_keys``, ``default``).
    """
    return json.dumps(plain(value), allow_nan=False, **kwargs)
