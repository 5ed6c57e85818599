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
from numpy.typing import ArrayLike


def reading_log_odds(readings: np.ndarray, fpr: np.ndarray, fnr: np.ndarray) -> np.ndarray:
    """The log-odds increment of each reading (module docstring): ``log((1 - fnr) / fpr)``
    for a 1, ``log(fnr / (1 - fpr))`` for a 0 (one expression, shared with the compiled
    occupancy search so that both add the same numbers)."""
    return np.where(readings, np.log1p(-fnr) - np.log(fpr), np.log(fnr) - np.log1p(-fpr))


class BatchOccupancyFilter:
    """Per-cell occupancy log-odds of ``R`` independent runs.

    Besides the per-cell read-outs, it answers the presence part of the
    :class:`~rocsafe_dbn.inference.protocol.BatchFilter` protocol for "at least one cell is
    occupied" against "every cell is free" (:meth:`log_joints`, :meth:`p_present`,
    :attr:`prior_log_odds`, :attr:`log_evidence`), so ``SPRT.decide_filter`` gives one decision
    per run. It has no belief over one target's cell (``belief`` is not defined).

    Parameters
    ----------
    p_occupied:
        ``(R, n)`` (or ``(n,)``, broadcast to one run) prior probabilities that each cell is
        occupied, strictly inside ``(0, 1)``.

    Attributes
    ----------
    logodds:
        ``(R, n)`` posterior log-odds ``log P(occupied_i | e) / P(free_i | e)``.
    cell_prior_log_odds:
        ``(R, n)`` the prior log-odds of each cell (the likelihood statistic is ``logodds -
        cell_prior_log_odds``).
    prior_log_odds:
        ``(R,)`` the prior log-odds of "some cell is occupied" (the protocol's; before this
        release this name held the per-cell ``(R, n)`` array, now :attr:`cell_prior_log_odds`).
    log_evidence:
        ``(R,)`` ``log P(e_1:t)`` of each run's readings.

    Examples
    --------
    >>> f = BatchOccupancyFilter(np.full((1, 4), 0.5))
    >>> _ = f.update(np.array([0]), np.array([2]), np.array([1]), 0.2, 0.15)
    >>> round(float(f.p_occupied[0, 2]), 4)  # 0.5*0.85 / (0.5*0.85 + 0.5*0.2)
    0.8095
    """

    def __init__(self, p_occupied: np.ndarray) -> None:
        p = np.atleast_2d(np.asarray(p_occupied, dtype=float))
        if not np.all((p > 0) & (p < 1)):
            bad = p[~((p > 0) & (p < 1))][0]
            raise ValueError(f"occupancy priors must lie strictly between 0 and 1, got {bad!r}")
        self.cell_prior_log_odds = np.log(p) - np.log1p(-p)
        self.logodds = self.cell_prior_log_odds.copy()
        self.runs = self.logodds.shape[0]
        self.log_evidence = np.zeros(self.runs)
        present, absent = self.log_joints()
        self.prior_log_odds = present - absent

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape  # type: ignore[return-value]

    def update(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        """Apply reading ``readings[i]`` at cell ``cells[i]`` of run ``rows[i]``.

        ``fpr``/``fnr`` are the modelled rates (scalars or one per reading). Repeated
        ``(row, cell)`` pairs in one call are all applied in order (additions commute).
        Returns the ``(m,)`` log predictive probabilities of the readings.
        """
        rows, cells = np.asarray(rows), np.asarray(cells)
        readings = np.asarray(readings).astype(bool)
        fpr = np.broadcast_to(np.asarray(fpr, dtype=float), rows.shape)
        fnr = np.broadcast_to(np.asarray(fnr, dtype=float), rows.shape)
        step = reading_log_odds(readings, fpr, fnr)
        if len(np.unique(rows * self.shape[1] + cells)) == len(rows):
            increment = self._log_predictive(rows, cells, readings, fpr, fnr)
            np.add.at(self.logodds, (rows, cells), step)
        else:  # a cell read twice in one call: the second reading sees the first
            increment = np.empty(len(rows))
            for i in range(len(rows)):
                increment[i] = self._log_predictive(rows[i:i + 1], cells[i:i + 1], readings[i:i + 1],
                                                    fpr[i:i + 1], fnr[i:i + 1])[0]
                self.logodds[rows[i], cells[i]] += step[i]
        np.add.at(self.log_evidence, rows, increment)
        return increment

    def _log_predictive(self, rows: np.ndarray, cells: np.ndarray, readings: np.ndarray,
                        fpr: np.ndarray, fnr: np.ndarray) -> np.ndarray:
        """``log P(r | e so far)`` = ``log(p P(r | occupied) + (1 - p) P(r | free))``."""
        lo = self.logodds[rows, cells]
        log_p, log_q = -np.logaddexp(0.0, -lo), -np.logaddexp(0.0, lo)  # log p, log(1 - p)
        occupied = np.where(readings, np.log1p(-fnr), np.log(fnr))
        free = np.where(readings, np.log(fpr), np.log1p(-fpr))
        return np.logaddexp(log_p + occupied, log_q + free)

    def exclude(self, rows: ArrayLike, cells: ArrayLike) -> None:
        """Condition runs on "cell ``cells`` is free" (its log-odds become ``-inf``)."""
        rows, cells = np.asarray(rows, dtype=np.int64), np.asarray(cells, dtype=np.int64)
        lo = self.logodds[rows, cells]
        self.log_evidence[rows] += -np.logaddexp(0.0, lo)  # log P(free)
        self.logodds[rows, cells] = -np.inf

    @property
    def p_occupied(self) -> np.ndarray:
        """``(R, n)`` posterior probabilities that each cell is occupied."""
        with np.errstate(over="ignore"):  # log-odds below -709: exp overflows, p is 0
            return 1.0 / (1.0 + np.exp(-self.logodds))

    @property
    def log_likelihood_ratio(self) -> np.ndarray:
        """``(R, n)`` ``log P(e_i | occupied_i) / P(e_i | free_i)`` of each cell's readings."""
        return self.logodds - self.cell_prior_log_odds

    # ---- the presence question of the protocol --------------------------------------------

    def _rows(self, rows: ArrayLike | None) -> np.ndarray | slice:
        return slice(None) if rows is None else np.asarray(rows, dtype=np.int64)

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(log P(e, some cell occupied), log P(e, every cell free))``, each ``(m,)``.

        The posterior is a product over cells, so ``P(all free | e) = prod_i (1 - p_i)``.
        """
        picked = self._rows(rows)
        log_free = -np.logaddexp(0.0, self.logodds[picked]).sum(axis=1)  # sum_i log(1 - p_i)
        with np.errstate(divide="ignore"):
            log_some = np.log(-np.expm1(log_free))
        evidence = self.log_evidence[picked]
        return evidence + log_some, evidence + log_free

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` posterior probability that at least one cell is occupied."""
        picked = self._rows(rows)
        return -np.expm1(-np.logaddexp(0.0, self.logodds[picked]).sum(axis=1))

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` the cell most likely occupied per run (ties: the lowest index)."""
        return np.argmax(self.logodds[self._rows(rows)], axis=1)
