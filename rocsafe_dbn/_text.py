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
