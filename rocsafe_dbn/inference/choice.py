"""Which filter a declared search model gets: chosen from the model's structure, never by name."""

from __future__ import annotations

import enum

from rocsafe_dbn.inference.grid import grid_sensors
from rocsafe_dbn.models.network import TwoTBN


class FilterKind(enum.Enum):
    """The two implementations of filtering a search model (proven equal where both apply)."""

    GRID = "grid"  # O(1) per reading: a static single target, known agent position, binary sensors
    EXACT = "exact"  # the generic exact filter: any declared 2-TBN
    PARTICLE = "particle"  # the particle filter: any declared 2-TBN, chosen by configuration only


def filter_kind(model: TwoTBN) -> FilterKind:
    """:attr:`FilterKind.GRID` when the fast path can take ``model``, else :attr:`FilterKind.EXACT`.

    >>> from rocsafe_dbn.models import RandomWalk, search_model
    >>> filter_kind(search_model(3, 3, 0.2, 0.15)).value
    'grid'
    >>> filter_kind(search_model(3, 3, 0.2, 0.15, motion=RandomWalk(0.9))).value
    'exact'
    """
    try:
        grid_sensors(model)
    except ValueError:
        return FilterKind.EXACT
    return FilterKind.GRID
