"""The one tie-breaking rule every strategy uses for "the best cell" (SPEC section 5).

With a uniform prior nearly every cell ties, and the beliefs of cells that were never read stay
bit-identical after every update (they are all multiplied by the same factor), so ties are the
rule rather than the exception. A fixed tie order (say, the lowest index) would bias the search
towards one corner; the SPEC's rule is: among the tied best cells the nearest to the agent, then
uniformly at random among those equally near.

"Tied" is defined with a relative tolerance so that values that differ only by rounding (for
example the same belief reached by multiplying the likelihood terms in another order) tie:
a candidate with score ``s`` ties with the best score ``top`` when
``s >= top - TIE_RTOL * |top|`` (for non-negative scores, ``s >= top * (1 - TIE_RTOL)``).
Distances tie when they differ by at most ``DISTANCE_ATOL`` cell units (on a lattice equal
distances are square roots of the same integer, hence bit-identical anyway).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DISTANCE_ATOL", "TIE_RTOL", "break_ties", "pick_uniform"]

TIE_RTOL = 1e-12
DISTANCE_ATOL = 1e-9


def pick_uniform(mask: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Index of a uniformly chosen ``True`` entry along the last axis, using given uniforms.

    Parameters
    ----------
    mask:
        ``(..., k)`` bool, the eligible entries.
    u:
        ``(...)`` floats in ``[0, 1)``, one uniform variate per row.

    Returns
    -------
    numpy.ndarray
        ``(...)`` int64 index into the last axis of ``mask``; ``-1`` where a row has no
        ``True`` entry.

    Examples
    --------
    >>> pick_uniform(np.array([[False, True, True, False]]), np.array([0.7])).tolist()
    [2]
    """
    mask = np.asarray(mask, dtype=bool)
    count = mask.sum(axis=-1)
    # floor(u * count) is uniform on 0..count-1; the minimum guards u * count rounding up to count.
    target = np.minimum((np.asarray(u) * count).astype(np.int64), np.maximum(count - 1, 0))
    rank = np.cumsum(mask, axis=-1) - 1
    hit = mask & (rank == target[..., None])
    if mask.shape[-1] == 0:
        return np.full(mask.shape[:-1], -1, dtype=np.int64)
    chosen = np.argmax(hit, axis=-1).astype(np.int64)
    return np.where(count > 0, chosen, -1)


def break_ties(
    scores: np.ndarray,
    distances: np.ndarray,
    rng: np.random.Generator,
    valid: np.ndarray | None = None,
) -> np.ndarray:
    """Index of the best candidate of every row: highest score, then nearest, then at random.

    Parameters
    ----------
    scores:
        ``(..., k)`` float, higher is better (a belief, or a belief per unit cost).
    distances:
        ``(..., k)`` float, the distance from the agent to each candidate (cell units).
    rng:
        Draws exactly one uniform variate per row (shape ``scores.shape[:-1]``), whatever the
        scores, so the stream consumed depends only on the shape.
    valid:
        Optional ``(..., k)`` bool mask of the candidates that may be chosen (padding of a
        neighbourhood is ``False``). ``None``: all may.

    Returns
    -------
    numpy.ndarray
        ``(...)`` int64 index into the last axis; ``-1`` for a row without a valid candidate.

    Examples
    --------
    Cells 1 and 2 tie on the belief; cell 2 is nearer, so no randomness is involved:

    >>> rng = np.random.default_rng(0)
    >>> break_ties(np.array([0.1, 0.3, 0.3]), np.array([0.0, 2.0, 1.0]), rng).tolist()
    2
    """
    scores = np.asarray(scores, dtype=float)
    u = rng.random(scores.shape[:-1])
    if scores.shape[-1] == 0:
        return np.full(scores.shape[:-1], -1, dtype=np.int64)
    if valid is None:
        valid = np.ones(scores.shape, dtype=bool)
    masked = np.where(valid, scores, -np.inf)
    top = masked.max(axis=-1, keepdims=True)
    tied = valid & (masked >= top - TIE_RTOL * np.abs(top))
    near_d = np.where(tied, distances, np.inf)
    nearest = near_d.min(axis=-1, keepdims=True)
    near = tied & (near_d <= nearest + DISTANCE_ATOL)
    return pick_uniform(near, u)
