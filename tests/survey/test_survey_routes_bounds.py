"""Lower bounds on the longest route, derived by hand on tiny instances."""

import math

import numpy as np
import pytest

from rocsafe_dbn.survey.drones import DroneSpec
from rocsafe_dbn.survey.routing import bounds
from rocsafe_dbn.survey.routing.bounds import euclidean_mst_length, lower_bound
from rocsafe_dbn.survey.routing.plan import SurveyProblem


def _lattice(rows, cols, dy=1.0, dx=1.0):
    r, c = np.divmod(np.arange(rows * cols), cols)
    return np.column_stack([c * dx, r * dy]).astype(float)


def test_2x3_lattice_one_drone_depot_on_corner():
    # Unit lattice, depot on waypoint 0, speed 1, no sampling. Every leg between distinct
    # waypoints is >= 1 and the first leg (to waypoint 0) is >= 0: six waypoints give at
    # least five unit legs, so T >= 5 (spacing bound: m <= (T - c) / r with r = 1, c = -1).
    # The MST of the six distinct points is 5 as well. The farthest waypoint (2, 1) is
    # sqrt(5) away: 2 sqrt(5) = 4.47. The bound is 5 (the best tour is 6: it must come back).
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, sample_time_s=0.0)
    b = lower_bound(SurveyProblem(_lattice(2, 3), (0.0, 0.0), (drone,)))
    assert b.min_spacing_m == 1.0 and b.mst_m == pytest.approx(5.0)
    assert b.farthest_s == pytest.approx(2 * math.sqrt(5))
    assert b.spanning_tree_s == pytest.approx(5.0, rel=1e-6)
    assert b.spacing_s == pytest.approx(5.0, rel=1e-6)
    assert b.time_s == pytest.approx(5.0, rel=1e-6)


def test_2x2_lattice_two_drones_depot_off_grid():
    # Unit 2 x 2 lattice, depot (-1, 0), two drones, speed 1 m/s, sample 0.5 s.
    # Spacing bound: delta = 1, d0 = 1, r = 1 + 0.5 = 1.5, c = (2 - 1) / 1 = 1; four
    # waypoints over two drones need floor((T - 1) / 1.5) >= 2 each: T >= 4.
    # Spanning tree: MST = 1 + 3 = 4 m; (4 / 1 + 4 * 0.5) / 2 = 3 s.
    # Farthest: (1, 1) at sqrt(5): 2 sqrt(5) + 0.5 = 4.972 s, the bound.
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, sample_time_s=0.5)
    b = lower_bound(SurveyProblem(_lattice(2, 2), (-1.0, 0.0), (drone, drone)))
    assert b.mst_m == pytest.approx(4.0)
    assert b.spanning_tree_s == pytest.approx(3.0, rel=1e-6)
    assert b.spacing_s == pytest.approx(4.0, rel=1e-6)
    assert b.farthest_s == pytest.approx(2 * math.sqrt(5) + 0.5)
    assert b.time_s == pytest.approx(2 * math.sqrt(5) + 0.5)


def test_battery_adds_recharge_time_to_the_bound():
    # One drone, speed 1, no sampling, battery 100 s (95 s usable), recharge 50 s; points
    # at +-40 m: 160 m of flight > 95 s of charge, so at least one recharge:
    # A(T) = max_r min(T - 50 r, 95 + 95 r) >= 160 needs r = 1 and T >= 210.
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, sample_time_s=0.0, flight_time_s=100.0, recharge_time_s=50.0)
    b = lower_bound(SurveyProblem(np.array([[40.0, 0.0], [-40.0, 0.0]]), (0.0, 0.0), (drone,)))
    assert b.mst_m == pytest.approx(80.0)
    # The spanning tree bound only knows 80 m (it cannot see that both ends need a
    # return): 80 s <= 95 s, no recharge. The spacing bound: delta = 80, d0 = 40,
    # c = (80 - 80) = 0, r = 80: m <= T / 80 so T >= 160 -> 160 > 95, needs a recharge: 210.
    assert b.spanning_tree_s == pytest.approx(80.0, rel=1e-6)
    assert b.spacing_s == pytest.approx(210.0, rel=1e-6)


def test_heterogeneous_speeds_use_the_lp():
    # Two drones, no sampling, speeds 1 and 3: total length >= MST = 4 (points at 1..4 on
    # a line from the depot); l1 / 1 <= T, l2 / 3 <= T, l1 + l2 >= 4  ->  T >= 1.
    slow, fast = DroneSpec(altitude_m=0.0, speed_m_s=1.0, sample_time_s=0.0), DroneSpec(altitude_m=0.0, speed_m_s=3.0, sample_time_s=0.0)
    xy = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    b = lower_bound(SurveyProblem(xy, (0.0, 0.0), (slow, fast)))
    assert b.spanning_tree_s == pytest.approx(1.0, rel=1e-6)
    # Farthest: 8 m round trip, the fast drone does it in 8 / 3 s.
    assert b.farthest_s == pytest.approx(8 / 3)


@pytest.mark.parametrize("lattice", [False, True])
def test_mst_dense_and_delaunay_agree(monkeypatch, lattice):
    # The Delaunay path (used beyond 2500 points) against the complete graph, on random
    # points and on a lattice (cocircular, degenerate triangulation).
    pts = np.random.default_rng(0).uniform(0, 1000, size=(400, 2)) if lattice is False else _lattice(15, 20, 23.0, 25.0)
    dense = euclidean_mst_length(pts)
    monkeypatch.setattr(bounds, "_DENSE_MST_MAX", 10)
    assert euclidean_mst_length(pts) == pytest.approx(dense, rel=1e-12)
    if lattice:
        # 20 columns of 14 vertical 23 m edges + 19 horizontal 25 m edges.
        assert dense == pytest.approx(20 * 14 * 23.0 + 19 * 25.0)


def test_mst_merges_duplicates():
    assert euclidean_mst_length(np.array([[0.0, 0.0], [0.0, 0.0], [3.0, 4.0]])) == pytest.approx(5.0)


def test_unreachable_waypoint_is_reported():
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, flight_time_s=10.0)
    with pytest.raises(ValueError, match="waypoint 0 is 100.0 m"):
        lower_bound(SurveyProblem(np.array([[100.0, 0.0]]), (0.0, 0.0), (drone,)))
