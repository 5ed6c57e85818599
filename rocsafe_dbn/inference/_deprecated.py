"""Old names of the inference package, kept for one release (each use warns)."""

from __future__ import annotations

import importlib
import warnings
from typing import Any


def moved(old: str, names: dict[str, tuple[str, str]], name: str) -> Any:
    """``names[name] = (new module, new name)``: warn that ``old.name`` moved, return it."""
    if name not in names:
        raise AttributeError(f"module {old!r} has no attribute {name!r}")
    target, new = names[name]
    warnings.warn(f"{old}.{name} is deprecated; use {target}.{new}", DeprecationWarning,
                  stacklevel=3)
    return getattr(importlib.import_module(target), new)
