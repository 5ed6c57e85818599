"""How values appear in error messages: as the user wrote them."""

from __future__ import annotations

import numpy as np


def shown(value: object) -> str:
    """``repr`` with numpy scalars as plain numbers: ``1.1``, never ``np.float64(1.1)``."""
    if isinstance(value, np.generic):
        return repr(value.item())
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return repr(value.item())
    return repr(value)


def counted(n: int, noun: str) -> str:
    """``1 [[drone]] table``, ``2 [[drone]] tables``: a count with its noun in agreement."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"
