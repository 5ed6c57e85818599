"""When two beliefs are equal: the toolkit's one tolerance for ties.

Beliefs that are equal in exact arithmetic can differ in their last bits, for example the same
readings applied to two cells in another order, or a belief held as log-weights by one
implementation and as linear weights by another. Two values tie when they differ by at most
``TIE_RTOL`` relative: ``s >= top * (1 - TIE_RTOL)`` for non-negative values, and
``log s >= log top + log(1 - TIE_RTOL)`` for their logarithms. The strategies break ties by
distance, then at random (:mod:`rocsafe_dbn.strategies.ties`); the most probable cell a filter
reports is the lowest-numbered of the cells tied with the best (:func:`first_best`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LOG_TIE", "TIE_RTOL", "first_best"]

TIE_RTOL = 1e-12
LOG_TIE = math.log1p(-TIE_RTOL)  # the same bound on a logarithm


def first_best(scores: np.ndarray, log: bool = False) -> np.ndarray:
    """``(m,)`` per row of ``scores`` ``(m, k)``, the lowest index among the entries tied with
    the row's best (non-negative values, or their logarithms if ``log``; ``-inf`` never ties
    with a finite best).

    Examples
    --------
    >>> first_best(np.array([[0.2, 0.3 * (1 - 1e-15), 0.3, 0.1]])).tolist()
    [1]
    """
    scores = np.asarray(scores, dtype=float)
    top = scores.max(axis=1, keepdims=True)
    bound = top + LOG_TIE if log else top * (1.0 - TIE_RTOL)
    return np.argmax(scores >= bound, axis=1)
