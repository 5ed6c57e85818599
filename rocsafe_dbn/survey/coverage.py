"""Single-drone coverage order of a set of waypoints (used by the search's ``sweep`` strategy).

On a full rectangular lattice the boustrophedon ("lawn-mower") order is optimal: an open
path through ``n`` points has ``n - 1`` legs, each at least the smaller lattice spacing,
and sweeping along the axis with the smaller spacing uses it for all but the
``lines - 1`` line changes, which must cross to another line anyway; the path length is
``lines * (per_line - 1) * small + (lines - 1) * large``, the minimum. For any other point
set the order is the nearest-neighbour path (:func:`~rocsafe_dbn.survey.routing.nearest.nearest_neighbour_path`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["coverage_path", "lattice_indices"]

# Coordinates within this fraction of the lattice spacing count as equal.
_LATTICE_RTOL = 1e-6


def _levels(values: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Integer level of each value if the distinct values are evenly spaced, else ``None``.

    Returns the levels ``(n,)`` and the spacing (``0.0`` for a single level).
    """
    order = np.argsort(values, kind="stable")
    sorted_vals = values[order]
    span = float(sorted_vals[-1] - sorted_vals[0])
    if span == 0.0:
        return np.zeros(len(values), dtype=np.int64), 0.0
    gaps = np.diff(sorted_vals)
    breaks = gaps > _LATTICE_RTOL * span
    # With m distinct levels the smallest gap between levels is at most span / (m - 1);
    # a gap under the tolerance is the same level.
    level_sorted = np.concatenate([[0], np.cumsum(breaks)])
    count = int(level_sorted[-1]) + 1
    spacing = span / (count - 1)
    step_gaps = gaps[breaks]
    if np.any(np.abs(step_gaps - spacing) > _LATTICE_RTOL * max(spacing, span)):
        return None
    levels = np.empty(len(values), dtype=np.int64)
    levels[order] = level_sorted
    return levels, spacing


def lattice_indices(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """Lattice positions of the points if they form a full evenly spaced rectangular lattice.

    Parameters
    ----------
    xy:
        ``(n, 2)`` planar coordinates.

    Returns
    -------
    tuple or None
        ``(i0, i1, spacing0, spacing1)``: the integer level of every point along the first
        and the second coordinate and the spacings (``0.0`` along an axis with one level),
        or ``None`` if some lattice position is missing, doubled, or the levels are uneven.
    """
    points = np.asarray(xy, dtype=float)
    if len(points) == 0:
        return None
    axis0 = _levels(points[:, 0])
    axis1 = _levels(points[:, 1])
    if axis0 is None or axis1 is None:
        return None
    (i0, s0), (i1, s1) = axis0, axis1
    n0, n1 = int(i0.max()) + 1, int(i1.max()) + 1
    if n0 * n1 != len(points):
        return None
    occupied = np.zeros((n0, n1), dtype=np.int64)
    np.add.at(occupied, (i0, i1), 1)
    if not (occupied == 1).all():
        return None
    return i0, i1, s0, s1


def _fast_axis(i0: np.ndarray, i1: np.ndarray) -> int:
    """Which lattice axis the input numbering runs along fastest.

    Returns 1 if consecutive indices step along the second coordinate (numbering sorted by
    ``(i0, i1)``), 0 if along the first (sorted by ``(i1, i0)``), and 0 otherwise, so that
    lines of constant second coordinate (constant ``y`` for ``(x, y)`` input) are swept.
    """
    n = len(i0)
    if np.array_equal(np.lexsort((i1, i0)), np.arange(n)):
        return 1
    return 0


def coverage_path(xy: np.ndarray, start: int | None = None) -> np.ndarray:
    """A single-drone order visiting every waypoint once.

    Parameters
    ----------
    xy:
        ``(n, 2)`` planar coordinates (metres, or cell units: any Euclidean frame).
    start:
        Waypoint to begin at. ``None``: on a lattice the lowest-numbered corner, otherwise
        waypoint 0.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` int64 permutation of ``0 .. n-1``.

    Notes
    -----
    *Lattice* (every position of an evenly spaced ``a x b`` lattice present exactly once):
    boustrophedon order starting at the chosen corner, sweeping lines along the axis with
    the smaller spacing; on equal spacings, along the axis the input numbering runs along
    fastest (for row-major numbering, row by row). If ``start`` is not a lattice corner the
    nearest-neighbour path from ``start`` is used. *Other point sets*: the
    nearest-neighbour path from ``start`` (ties to the lowest index). Deterministic.

    Examples
    --------
    A 2 x 3 lattice numbered row-major, given as ``(x, y)``:

    >>> xy = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]], dtype=float)
    >>> coverage_path(xy).tolist()
    [0, 1, 2, 5, 4, 3]
    """
    points = np.asarray(xy, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"xy must be an (n, 2) array, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise ValueError("xy must contain finite coordinates only")
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if start is not None and not (isinstance(start, (int, np.integer)) and 0 <= start < n):
        raise ValueError(f"start must be a waypoint index in 0..{n - 1}, got {start!r}")

    # The nearest-neighbour path (scipy.spatial) is imported only off a lattice's corners:
    # a search's sweep, which starts on one, loads no scipy.
    lattice = lattice_indices(points)
    if lattice is None:
        from rocsafe_dbn.survey.routing.nearest import nearest_neighbour_path

        return nearest_neighbour_path(points, 0 if start is None else int(start))
    i0, i1, s0, s1 = lattice
    n0, n1 = int(i0.max()) + 1, int(i1.max()) + 1
    grid = np.empty((n0, n1), dtype=np.int64)
    grid[i0, i1] = np.arange(n)
    corners = sorted({int(grid[a, b]) for a in (0, n0 - 1) for b in (0, n1 - 1)})
    if start is None:
        start = corners[0]
    elif int(start) not in corners:
        from rocsafe_dbn.survey.routing.nearest import nearest_neighbour_path

        return nearest_neighbour_path(points, int(start))

    # Sweep along axis 1 means lines of constant i0, each line traversed along i1.
    if n0 == 1 or n1 == 1:
        along = 1 if n0 == 1 else 0
    elif s0 != s1 and not np.isclose(s0, s1, rtol=_LATTICE_RTOL, atol=0.0):
        along = 1 if s1 < s0 else 0
    else:
        along = _fast_axis(i0, i1)
    lines = grid if along == 1 else grid.T
    a, b = np.argwhere(lines == start)[0]
    if a != 0:
        lines = lines[::-1]
    if b != 0:
        lines = lines[:, ::-1]
    snake = lines.copy()
    snake[1::2] = snake[1::2, ::-1]
    return snake.reshape(-1).astype(np.int64)
