"""The one tie-breaking rule every strategy uses for "the best cell" (docs/concepts/strategies.md).

With a uniform prior nearly every cell ties, and the beliefs of cells that were never read stay
bit-identical after every update (they are all multiplied by the same factor), so ties are the
rule rather than the exception. A fixed tie order (say, the lowest index) would bias the search
towards one corner; the rule (docs/concepts/strategies.md) is: among the tied best cells the nearest to the agent, then
uniformly at random among those equally near.

"Tied" is defined with a relative tolerance so that values that differ only by rounding (for
example the same belief reached by multiplying the likelihood terms in another order) tie:
a candidate with score ``s`` ties with the best score ``top`` when
``s >= top - TIE_RTOL * |top|`` (for non-negative scores, ``s >= top * (1 - TIE_RTOL)``).
Distances tie when they differ by at most ``DISTANCE_ATOL`` cell units (on a lattice equal
distances are square roots of the same integer, hence bit-identical anyway).

Implementation: a :class:`CandidateTable` lists, for every cell an agent may be in, the cells it
may choose, sorted nearest first and grouped into *shells* of equal distance. Then the nearest
tied candidate is simply the first tied one in that order, and the equally near ties all lie in
its shell, a short window; no per-call distance computation or full-width scan is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The tolerance is the filters' too (their most probable cell).
from rocsafe_dbn.inference.ties import TIE_RTOL

__all__ = ["DISTANCE_ATOL", "TIE_RTOL", "CandidateTable", "pick_uniform"]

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
    if mask.shape[-1] == 0:
        return np.full(mask.shape[:-1], -1, dtype=np.int64)
    count = np.count_nonzero(mask, axis=-1)
    # floor(u * count) is uniform on 0..count-1; the minimum guards u * count rounding up to count.
    target = np.minimum((np.asarray(u) * count).astype(np.int64), np.maximum(count - 1, 0))
    rank = np.cumsum(mask, axis=-1, dtype=np.int32) - 1
    hit = mask & (rank == target[..., None])
    chosen = np.argmax(hit, axis=-1).astype(np.int64)
    return np.where(count > 0, chosen, -1)


@dataclass(frozen=True, eq=False)
class CandidateTable:
    """For every origin cell, the cells an agent there may move to, nearest first.

    Attributes
    ----------
    cells:
        ``(n, k)`` int64; row ``c`` lists the candidates of an agent in cell ``c`` by
        non-decreasing distance (then by index), padded at the end with ``c`` itself.
    counts:
        ``(n,)`` int64, the number of real (non-padding) candidates of each row.
    rank:
        ``(n, n)`` int16 or int32; ``rank[c, i]`` is the position of cell ``i`` in row ``c``
        of ``cells``, or ``k`` if ``i`` is not a candidate from ``c``.
    shell_end:
        ``(n, k)`` int64, for each position the last position of the row at the same
        distance (its shell).
    max_shell:
        The largest number of real candidates in one shell (at least 1).
    """

    cells: np.ndarray
    counts: np.ndarray
    rank: np.ndarray
    shell_end: np.ndarray
    max_shell: int

    @classmethod
    def build(cls, distances: np.ndarray, allowed: np.ndarray) -> CandidateTable:
        """The table of the ``allowed`` ``(origin, cell)`` pairs, given ``(n, n)`` distances.

        Examples
        --------
        On a 1 x 3 row of cells, from the middle cell both ends are at distance 1 (one shell):

        >>> d = np.abs(np.subtract.outer(np.arange(3.0), np.arange(3.0)))
        >>> t = CandidateTable.build(d, np.ones((3, 3), dtype=bool))
        >>> t.cells[1].tolist(), t.shell_end[1].tolist()
        ([1, 0, 2], [0, 2, 2])
        """
        d = np.asarray(distances, dtype=float)
        allowed = np.asarray(allowed, dtype=bool)
        n = len(d)
        counts = allowed.sum(axis=1).astype(np.int64)
        k = int(counts.max()) if n else 0
        index = np.broadcast_to(np.arange(n), (n, n))
        # Sort keys, last is primary: real candidates first, then by distance, then by index.
        full_order = np.lexsort((index, d, ~allowed), axis=-1)
        order = full_order[:, :k]
        real = np.take_along_axis(allowed, order, axis=1)
        cells = np.where(real, order, np.arange(n)[:, None]).astype(np.int64)
        rank = np.empty((n, n), dtype=np.int16 if n < 2**15 - 1 else np.int32)
        np.put_along_axis(rank, full_order, np.arange(n, dtype=rank.dtype)[None, :], axis=1)
        rank[~allowed] = k
        if k == 0:
            shell_end = np.zeros((n, 0), dtype=np.int64)
            max_shell = 1
        else:
            dist = np.where(real, np.take_along_axis(d, order, axis=1), np.inf)
            with np.errstate(invalid="ignore"):  # inf - inf between padding entries
                same_as_next = (np.abs(np.diff(dist, axis=1)) <= DISTANCE_ATOL) & real[:, 1:]
            is_end = np.concatenate([~same_as_next, np.ones((n, 1), dtype=bool)], axis=1)
            position = np.where(is_end, np.arange(k), k)
            shell_end = np.minimum.accumulate(position[:, ::-1], axis=1)[:, ::-1].astype(np.int64)
            size = np.where(real, shell_end - np.arange(k) + 1, 0)
            max_shell = max(int(size.max()), 1)
        for a in (cells, counts, rank, shell_end):
            a.setflags(write=False)
        return cls(cells, counts, rank, shell_end, max_shell)

    @property
    def width(self) -> int:
        """``k``, the largest number of candidates of any origin."""
        return self.cells.shape[1]

    def choose(
        self, scores: np.ndarray, origins: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """The best candidate cell of each row: highest score, then nearest, then at random.

        Parameters
        ----------
        scores:
            ``(..., n)`` float score of every cell (higher is better), indexed by cell. The
            best score is taken over all cells, so a strategy that restricts the candidates
            must give the other cells a score below every candidate's (e.g. ``-inf``).
        origins:
            ``(...)`` int, the cell each row's agent is in.
        rng:
            Draws exactly one uniform variate per row (shape ``origins.shape``), whatever the
            scores, so the stream consumed depends only on the shape.

        Returns
        -------
        numpy.ndarray
            ``(...)`` int64 cells; ``-1`` for a row none of whose candidates has the best
            score (in particular a row whose origin has no candidates).
        """
        origins = np.asarray(origins)
        u = rng.random(origins.shape)
        k = self.width
        if k == 0:
            return np.full(origins.shape, -1, dtype=np.int64)
        top = scores.max(axis=-1, keepdims=True)
        tied = scores >= top - TIE_RTOL * np.abs(top)
        # The nearest tied candidate is the tied one of lowest rank (the order is nearest first).
        key = np.where(tied, self.rank[origins], self.rank.dtype.type(k))
        first = key.min(axis=-1).astype(np.int64)
        none = first >= k
        first = np.where(none, 0, first)
        if self.max_shell == 1:
            best = self.cells[origins, first]
        else:
            end = self.shell_end[origins, first]
            window = first[..., None] + np.arange(self.max_shell)
            in_shell = window <= end[..., None]
            window_cells = self.cells[origins[..., None], np.minimum(window, k - 1)]
            near = np.take_along_axis(tied, window_cells, axis=-1) & in_shell
            best = self.cells[origins, first + pick_uniform(near, u)]
        return np.where(none, -1, best).astype(np.int64)
