"""Which filter a declared search model gets: chosen from the model's structure, never by name."""

from __future__ import annotations

import enum

from rocsafe_dbn.inference.static_target import static_target_sensors
from rocsafe_dbn.models.network import TwoTBN


class FilterKind(enum.Enum):
    """The two implementations of filtering a search model (proven equal where both apply)."""

    STATIC_TARGET = "grid"  # O(1) per reading: one static target, known positions, binary detectors
    GRID = "grid"  # the same member under its name before this release (an alias)
    EXACT = "exact"  # the generic exact filter: any declared 2-TBN
    PARTICLE = "particle"  # the particle filter: any declared 2-TBN, chosen by configuration only


def filter_kind(model: TwoTBN) -> FilterKind:
    """:attr:`FilterKind.STATIC_TARGET` when the fast path can take ``model``, else :attr:`FilterKind.EXACT`.

    >>> from rocsafe_dbn.models import RandomWalk, search_model
    >>> filter_kind(search_model(3, 3, 0.2, 0.15)).value
    'grid'
    >>> filter_kind(search_model(3, 3, 0.2, 0.15, motion=RandomWalk(0.9))).value
    'exact'
    """
    try:
        static_target_sensors(model)
    except ValueError:
        return FilterKind.EXACT
    return FilterKind.STATIC_TARGET
