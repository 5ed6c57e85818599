"""Deprecated: the O(1) filter is :mod:`rocsafe_dbn.inference.static_target` now
(``GridFilter`` is ``StaticTargetFilter``, ``BatchGridFilter`` is ``BatchStaticTargetFilter``);
"grid" means the cell lattice (:class:`rocsafe_dbn.models.Grid`)."""

from __future__ import annotations

from typing import Any

from rocsafe_dbn.inference._deprecated import moved

_NEW = "rocsafe_dbn.inference.static_target"
_NAMES = {"GridFilter": (_NEW, "StaticTargetFilter"),
          "BatchGridFilter": (_NEW, "BatchStaticTargetFilter"),
          "grid_sensors": (_NEW, "static_target_sensors"),
          **{n: (_NEW, n) for n in ("check_open_rates", "reading_log_terms", "EPS",
                                    "RECOMPUTE_TOLERANCE", "REBASE_GAP", "TINY_TOTAL")}}


def __getattr__(name: str) -> Any:
    return moved(__name__, _NAMES, name)
