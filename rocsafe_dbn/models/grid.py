"""The set of cells a search runs over: a full ``rows x cols`` lattice or an explicit list of cells.

Cells are numbered ``0 .. n-1``; on a lattice the numbering is row-major
(``index = row * cols + col``). Coordinates are in cell units, ``(row, col)``,
so Euclidean distances between cells are in cell units too (docs/concepts/strategies.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Grid:
    """Cells of a search area.

    Attributes
    ----------
    coordinates:
        ``(n, 2)`` float array, ``(row, col)`` of every cell in cell units.
    rows, cols:
        Lattice shape. For an explicit cell list these are the bounding extents
        (``max row + 1``, ``max col + 1``), and not every lattice position is a cell.
    """

    coordinates: np.ndarray
    rows: int
    cols: int
    _lookup: dict[tuple[int, int], int] = field(repr=False)

    @classmethod
    def lattice(cls, rows: int, cols: int) -> Grid:
        """A full ``rows x cols`` lattice, cells numbered row-major."""
        for name, value in (("rows", rows), ("cols", cols)):
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"grid {name} must be a positive integer, got {value!r}")
        r, c = np.divmod(np.arange(rows * cols), cols)
        return cls.from_cells(list(zip(r.tolist(), c.tolist())))

    @classmethod
    def from_cells(cls, cells: Sequence[tuple[int, int]]) -> Grid:
        """An explicit list of ``(row, col)`` cells (for example the waypoints of a polygon)."""
        if len(cells) == 0:
            raise ValueError("a grid needs at least one cell, got an empty cell list")
        coords = np.asarray(cells, dtype=np.int64)
        if coords.ndim != 2 or coords.shape[1] != 2:
            raise ValueError(f"cells must be (row, col) pairs, got an array of shape {coords.shape}")
        if (coords < 0).any():
            bad = coords[(coords < 0).any(axis=1)][0]
            raise ValueError(f"cell indices must be non-negative, got {tuple(bad.tolist())}")
        lookup: dict[tuple[int, int], int] = {}
        for i, (r, c) in enumerate(coords.tolist()):
            if (r, c) in lookup:
                raise ValueError(f"cell {(r, c)} is listed twice")
            lookup[(r, c)] = i
        coords.setflags(write=False)
        return cls(
            coordinates=coords.astype(float),
            rows=int(coords[:, 0].max()) + 1,
            cols=int(coords[:, 1].max()) + 1,
            _lookup=lookup,
        )

    @property
    def n_cells(self) -> int:
        return len(self.coordinates)

    @property
    def is_full_lattice(self) -> bool:
        return self.n_cells == self.rows * self.cols

    def cell_label(self, i: int) -> str:
        r, c = self.coordinates[i]
        return f"cell_{int(r)}_{int(c)}"

    def index(self, cell: int | tuple[int, int] | Sequence[int]) -> int:
        """Flat index of ``cell``, given as a flat index or a ``(row, col)`` pair."""
        if isinstance(cell, (int, np.integer)):
            if not 0 <= cell < self.n_cells:
                raise ValueError(f"cell index {cell} is outside 0..{self.n_cells - 1}")
            return int(cell)
        try:
            r, c = cell
            key = (int(r), int(c))
        except (TypeError, ValueError):
            raise ValueError(f"a cell is a flat index or a (row, col) pair, got {cell!r}") from None
        if key not in self._lookup:
            raise ValueError(f"cell {key} is not in this {self.rows} x {self.cols} grid")
        return self._lookup[key]

    def distances(self, origins: np.ndarray) -> np.ndarray:
        """Euclidean distances (cell units) from each origin cell to every cell.

        ``origins`` is an int array of any shape ``S``; the result has shape ``S + (n,)``.
        """
        origin_xy = self.coordinates[np.asarray(origins)]
        diff = origin_xy[..., None, :] - self.coordinates
        return np.sqrt((diff**2).sum(axis=-1))

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Elementwise Euclidean distance (cell units) between cell arrays ``a`` and ``b``."""
        a, b, c = np.asarray(a), np.asarray(b), self.coordinates
        return np.hypot(c[a, 0] - c[b, 0], c[a, 1] - c[b, 1])

    def neighbours(self, cell: int, connectivity: int = 4) -> np.ndarray:
        """The 4- or 8-neighbours of ``cell`` that are cells of this grid."""
        if connectivity not in (4, 8):
            raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
        steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
        if connectivity == 8:
            steps += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
        r, c = (int(v) for v in self.coordinates[cell])
        found = [self._lookup[(r + dr, c + dc)] for dr, dc in steps if (r + dr, c + dc) in self._lookup]
        return np.array(sorted(found), dtype=np.int64)
