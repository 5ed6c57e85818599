"""Deprecated: the model lowered to arrays is :mod:`rocsafe_dbn.inference.lowering` now
(``CompiledModel`` is ``LoweredModel``); "compiled" means the simulator's numba kernels only."""

from __future__ import annotations

from typing import Any

from rocsafe_dbn.inference._deprecated import moved

_NEW = "rocsafe_dbn.inference.lowering"
_NAMES = {"CompiledModel": (_NEW, "LoweredModel"), "TransitionOperator": (_NEW, "TransitionOperator"),
          "check_exact_size": (_NEW, "check_exact_size"), "apply_along_axis": (_NEW, "apply_along_axis"),
          "MAX_EXACT_ENTRIES": (_NEW, "MAX_EXACT_ENTRIES")}


def __getattr__(name: str) -> Any:
    return moved(__name__, _NAMES, name)
