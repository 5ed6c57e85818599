"""Coverage order for the sweep strategy: boustrophedon on lattices, nearest neighbour otherwise."""

import numpy as np
import pytest

from rocsafe_dbn.survey.coverage import coverage_path, lattice_indices
from rocsafe_dbn.survey.routing.nearest import nearest_neighbour_path


def _lattice_xy(rows, cols, dy=1.0, dx=1.0):
    """Row-major lattice as (x, y): index = row * cols + col, x = col * dx, y = row * dy."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    return np.column_stack([c * dx, r * dy]).astype(float)


def _is_permutation(order, n):
    return sorted(order.tolist()) == list(range(n))


def test_2x3_lattice_row_by_row():
    # Row 0 is 0 1 2 left to right, row 1 is 3 4 5; the snake turns at 2 -> 5.
    assert coverage_path(_lattice_xy(2, 3)).tolist() == [0, 1, 2, 5, 4, 3]


def test_3x3_lattice_snake():
    assert coverage_path(_lattice_xy(3, 3)).tolist() == [0, 1, 2, 5, 4, 3, 6, 7, 8]


def test_row_col_input_numbered_row_major():
    # Grid.coordinates style: (row, col) columns; numbering is still row-major, so the
    # sweep follows the numbering: same answer as the (x, y) case.
    xy = _lattice_xy(2, 3)[:, ::-1]
    assert coverage_path(xy).tolist() == [0, 1, 2, 5, 4, 3]


def test_sweep_along_smaller_spacing():
    # 3 rows x 2 cols with dy = 1, dx = 10: sweeping columns costs 2*2*1 + 1*10 = 14 m,
    # rows would cost 3*1*10 + 2*1 = 32 m. Column 0 is 0 2 4 (up), column 1 is 5 3 1 (down).
    xy = _lattice_xy(3, 2, dy=1.0, dx=10.0)
    assert coverage_path(xy).tolist() == [0, 2, 4, 5, 3, 1]


def test_start_at_other_corner():
    # 2 x 3 from index 5 (top right): row 1 right to left, then row 0 left to right.
    assert coverage_path(_lattice_xy(2, 3), start=5).tolist() == [5, 4, 3, 0, 1, 2]


def test_non_corner_start_falls_back_to_nearest_neighbour():
    xy = _lattice_xy(3, 3)
    assert coverage_path(xy, start=4).tolist() == nearest_neighbour_path(xy, 4).tolist()


def test_single_row_and_single_point():
    assert coverage_path(np.array([[2.0, 0.0], [0.0, 0.0], [1.0, 0.0]])).tolist() == [0, 2, 1]
    assert coverage_path(np.array([[3.0, 4.0]])).tolist() == [0]
    assert coverage_path(np.zeros((0, 2))).tolist() == []


def test_shuffled_lattice_is_still_detected():
    rng = np.random.default_rng(3)
    xy = _lattice_xy(4, 5, dy=23.0, dx=25.0)
    perm = rng.permutation(len(xy))
    order = coverage_path(xy[perm])
    assert _is_permutation(order, len(xy))
    legs = np.linalg.norm(np.diff(xy[perm][order], axis=0), axis=1)
    # Optimal: 4 lines of 4 legs of 23 m? No: dy = 23 < dx = 25 so sweep columns:
    # 5 columns x 3 legs x 23 m + 4 column changes x 25 m = 345 + 100 = 445 m.
    assert legs.sum() == pytest.approx(445.0)


def test_partial_lattice_uses_nearest_neighbour():
    xy = _lattice_xy(3, 3)[:-1]  # one corner missing
    assert lattice_indices(xy) is None
    # From 0 the nearest-neighbour walk (ties to the lowest index) is
    # 0 -> 1 -> 2 -> 5 (only unit neighbour of 2 left) -> 4 -> 3 -> 6 -> 7.
    assert coverage_path(xy).tolist() == [0, 1, 2, 5, 4, 3, 6, 7]


def test_uneven_levels_are_not_a_lattice():
    xy = np.array([[0, 0], [1, 0], [3, 0], [0, 1], [1, 1], [3, 1]], dtype=float)
    assert lattice_indices(xy) is None
    assert _is_permutation(coverage_path(xy), 6)


def test_deterministic_and_permutation_on_random_points():
    xy = np.random.default_rng(0).uniform(0, 100, size=(300, 2))
    a, b = coverage_path(xy), coverage_path(xy)
    assert np.array_equal(a, b) and _is_permutation(a, 300) and a[0] == 0


def test_bad_input():
    with pytest.raises(ValueError, match="shape"):
        coverage_path(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="start"):
        coverage_path(_lattice_xy(2, 2), start=7)
    with pytest.raises(ValueError, match="finite"):
        coverage_path(np.array([[0.0, np.nan]]))
