"""The two filter protocols: what every single-run and every batched filter answers
(docs/concepts/filters.md has the table of which filter has what).

A *single-run* filter (:class:`Filter`) holds one belief; a *batched* filter
(:class:`BatchFilter`) holds ``R`` independent beliefs (Monte Carlo runs) and every read-out
takes ``rows``, the runs asked about (``None``: all of them, in order). The names and their
kind (property or method) are the same on every filter:

- the SPRT reads ``log_joints()`` and ``prior_log_odds`` (so
  ``SPRT(0.1, 0.15).decide_filter(f)`` works on any of them, one decision per run for a batched
  filter);
- the strategies choose from ``predicted_belief()`` (the target one step ahead), the agent loop
  and the engine update with a reading, test, and on accepting H1 record
  ``most_probable_cell(s)`` and ``exclude`` it (the sequential method).

Shapes: ``n`` cells; a belief has ``n + 1`` entries, ``absent`` last; batched read-outs have
the run axis first, ``(m,)`` or ``(m, n + 1)`` for ``m = len(rows)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["BatchFilter", "Filter"]


@runtime_checkable
class Filter(Protocol):
    """One belief over a search model's target: :class:`~rocsafe_dbn.inference.ExactFilter`,
    :class:`~rocsafe_dbn.inference.StaticTargetFilter` and
    :class:`~rocsafe_dbn.inference.ParticleFilter`.

    Attributes
    ----------
    prior_log_odds:
        ``log(P(present) / P(absent))`` before any reading (float).
    """

    prior_log_odds: float

    @property
    def belief(self) -> np.ndarray:
        """``(n + 1,)`` filtered belief over the target, ``absent`` last."""
        ...

    @property
    def p_present(self) -> float:
        """``P(target present | e_1:t)``."""
        ...

    @property
    def log_evidence(self) -> float:
        """``log P(e_1:t | u_1:t)`` (an unbiased estimate's log for the particle filter)."""
        ...

    @property
    def log_joint_present(self) -> float:
        """``log P(e_1:t, target present | u_1:t)``."""
        ...

    @property
    def log_joint_absent(self) -> float:
        """``log P(e_1:t, no target | u_1:t)``."""
        ...

    @property
    def most_probable_cell(self) -> int:
        """The most probable target state other than ``absent``."""
        ...

    @property
    def known(self) -> dict[str, int]:
        """States of the hidden variables known exactly (the agents' positions)."""
        ...

    @property
    def steps(self) -> int:
        """Slices (readings) applied so far."""
        ...

    def log_joints(self) -> tuple[float, float]:
        """``(log_joint_present, log_joint_absent)``: what the SPRT reads."""
        ...

    def predicted_belief(self) -> np.ndarray:
        """``(n + 1,)`` ``P(target_{t+1} | e_1:t)``: what a strategy chooses the next cell from."""
        ...

    def marginal(self, name: str) -> np.ndarray:
        """Filtered marginal of any hidden variable."""
        ...

    def step(self, controls: Mapping[str, int | str],
             evidence: Mapping[str, int | str] | None = None) -> float:
        """Advance one slice; returns ``log P(e_t | e_1:t-1, u_1:t)``."""
        ...

    def update(self, cell: int | tuple[int, int], reading: int, agent: int = 0) -> float:
        """Agent ``agent`` moves to ``cell`` and reads ``reading`` (one :meth:`step`)."""
        ...

    def exclude(self, state: int) -> None:
        """Condition on "no target in ``state``" (the sequential search's restart)."""
        ...


@runtime_checkable
class BatchFilter(Protocol):
    """``R`` independent beliefs: :class:`~rocsafe_dbn.inference.BatchExactFilter`,
    :class:`~rocsafe_dbn.inference.BatchStaticTargetFilter`,
    :class:`~rocsafe_dbn.inference.BatchParticleFilter` (and the simulator's team beliefs).
    :class:`~rocsafe_dbn.inference.BatchOccupancyFilter` (the independent-cell map) has no
    belief over one target's cell and answers the presence part only (see the table in
    docs/concepts/filters.md).

    Attributes
    ----------
    runs:
        ``R``.
    prior_log_odds:
        ``(R,)`` prior log-odds of presence.
    """

    runs: int
    prior_log_odds: np.ndarray

    @property
    def log_evidence(self) -> np.ndarray:
        """``(R,)`` ``log P(e_1:t | u_1:t)`` per run."""
        ...

    def log_joints(self, rows: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(log P(e, present), log P(e, absent))``, each ``(m,)``: what the SPRT reads."""
        ...

    def p_present(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` posterior probability of presence."""
        ...

    def belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, n + 1)`` filtered beliefs, ``absent`` last."""
        ...

    def predicted_belief(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m, n + 1)`` beliefs one step ahead: what the strategies choose from."""
        ...

    def most_probable_cells(self, rows: ArrayLike | None = None) -> np.ndarray:
        """``(m,)`` most probable target state other than ``absent`` per run."""
        ...

    def known(self, rows: ArrayLike | None = None) -> dict[str, np.ndarray]:
        """States of the hidden variables known exactly, ``(m,)`` each."""
        ...

    def step(self, rows: ArrayLike, controls: Mapping[str, ArrayLike],
             evidence: Mapping[str, ArrayLike]) -> np.ndarray:
        """Advance runs ``rows`` one slice of the model with per-run controls and evidence;
        returns the ``(m,)`` log normalisers ``log P(e_t | e_1:t-1, u_1:t)``."""
        ...

    def update(self, rows: ArrayLike, cells: ArrayLike, readings: ArrayLike,
               fpr: float | np.ndarray, fnr: float | np.ndarray) -> np.ndarray:
        """Condition runs ``rows`` on a binary reading at target states ``cells`` of this slice
        (no transition) by a detector of rates ``fpr``/``fnr`` (scalars or one per row);
        returns the ``(m,)`` log normalisers."""
        ...

    def exclude(self, rows: ArrayLike, cells: ArrayLike) -> None:
        """Condition runs ``rows`` on "no target at ``cells``"."""
        ...
