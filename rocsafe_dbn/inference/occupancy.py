"""Fast path of the independent-cell occupancy map (docs/concepts/several.md), batched over runs.

The declared model (:func:`~rocsafe_dbn.models.occupancy_model`) has one binary
``Occupied_i`` per cell, independent a priori and static, and a reading that depends only on
the sampled cell's variable. The posterior therefore stays a product over cells, and a
reading ``r`` at cell ``a`` changes cell ``a``'s log-odds only:

    logodds[a] += log P(r | occupied) / P(r | free)
                = log((1 - fnr) / fpr)        if r = 1,
                  log(fnr / (1 - fpr))        if r = 0.

So one reading costs O(1), against O(2^n) for the generic filter on the same model
(proven equal in ``tests/inference/test_inference_occupancy.py``).
"""

from __future__ import annotations

import numpy as np


class BatchOccupancyFilter:
    """Per-cell occupancy log-odds of ``R`` independent runs.

    Parameters
    ----------
    p_occupied:
        ``(R, n)`` (or ``(n,)``, broadcast to one run) prior probabilities that each cell is
        occupied, strictly inside ``(0, 1)``.

    Attributes
    ----------
    logodds:
        ``(R, n)`` posterior log-odds ``log P(occupied_i | e) / P(free_i | e)``.
    prior_log_odds:
        ``(R, n)`` the prior log-odds (the likelihood statistic is ``logodds - prior_log_odds``).

    Examples
    --------
    >>> f = BatchOccupancyFilter(np.full((1, 4), 0.5))
    >>> f.update(np.array([0]), np.array([2]), np.array([1]), 0.2, 0.15)
    >>> round(float(f.p_occupied[0, 2]), 4)  # 0.5*0.85 / (0.5*0.85 + 0.5*0.2)
    0.8095
    """

    def __init__(self, p_occupied: np.ndarray) -> None:
        p = np.atleast_2d(np.asarray(p_occupied, dtype=float))
        if not np.all((p > 0) & (p < 1)):
            bad = p[~((p > 0) & (p < 1))][0]
            raise ValueError(f"occupancy priors must lie strictly between 0 and 1, got {bad!r}")
        self.prior_log_odds = np.log(p) - np.log1p(-p)
        self.logodds = self.prior_log_odds.copy()

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape  # type: ignore[return-value]

    def update(self, rows: np.ndarray, cells: np.ndarray, readings: np.ndarray,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> None:
        """Apply reading ``readings[i]`` at cell ``cells[i]`` of run ``rows[i]``.

        ``fpr``/``fnr`` are the modelled rates (scalars or one per reading). Repeated
        ``(row, cell)`` pairs in one call are all applied (additions commute).
        """
        rows, cells = np.asarray(rows), np.asarray(cells)
        readings = np.asarray(readings).astype(bool)
        fpr = np.broadcast_to(np.asarray(fpr, dtype=float), rows.shape)
        fnr = np.broadcast_to(np.asarray(fnr, dtype=float), rows.shape)
        step = np.where(readings, np.log1p(-fnr) - np.log(fpr), np.log(fnr) - np.log1p(-fpr))
        np.add.at(self.logodds, (rows, cells), step)

    @property
    def p_occupied(self) -> np.ndarray:
        """``(R, n)`` posterior probabilities that each cell is occupied."""
        with np.errstate(over="ignore"):  # log-odds below -709: exp overflows, p is 0
            return 1.0 / (1.0 + np.exp(-self.logodds))

    @property
    def log_likelihood_ratio(self) -> np.ndarray:
        """``(R, n)`` ``log P(e_i | occupied_i) / P(e_i | free_i)`` of each cell's readings."""
        return self.logodds - self.prior_log_odds
