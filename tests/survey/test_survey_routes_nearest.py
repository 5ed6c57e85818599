"""Nearest-neighbour round robin and its kd-tree index, against hand examples and a brute scan."""

import numpy as np
import pytest

from rocsafe_dbn.survey.drones import DroneSpec
from rocsafe_dbn.survey.routing.nearest import (
    UnvisitedIndex,
    nearest_neighbour_path,
    round_robin_routes,
    round_robin_sorties,
    split_into_sorties,
)
from rocsafe_dbn.survey.routing.plan import SurveyProblem, evaluate_route


def _brute_round_robin(xy, depot, k):
    """Reference: O(n^2) scan, ties to the lowest index."""
    here = [np.asarray(depot, float)] * k
    left = set(range(len(xy)))
    routes = [[] for _ in range(k)]
    turn = 0
    while left:
        d = {i: np.linalg.norm(xy[i] - here[turn]) for i in left}
        best = min(d.values())
        w = min(i for i in left if d[i] <= best * (1 + 1e-12) + 1e-12)
        left.remove(w)
        routes[turn].append(w)
        here[turn] = xy[w]
        turn = (turn + 1) % k
    return routes


def test_hand_example_two_drones():
    # Depot (0,0); points A=(1,0) #0, B=(0,2) #1, C=(3,0) #2, D=(0,3) #3, E=(4,0) #4.
    # Turn 1, drone 0 at depot: nearest A (1). Drone 1 at depot: B (2) vs C (3) -> B.
    # Drone 0 at A: C (2) vs D (3.16) vs E (3) -> C. Drone 1 at B: D (1) -> D.
    # Drone 0 at C: E.
    xy = np.array([[1, 0], [0, 2], [3, 0], [0, 3], [4, 0]], float)
    assert [r.tolist() for r in round_robin_routes(xy, (0, 0), 2)] == [[0, 2, 4], [1, 3]]


def test_ties_go_to_lowest_index():
    # Four points at distance 1 from the depot: one drone takes 0 first (tie), then the
    # nearest from (1,0): (0,1) #1 and (0,-1) #3 both at sqrt2 -> 1; then 2, then 3.
    xy = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], float)
    assert round_robin_routes(xy, (0, 0), 1)[0].tolist() == [0, 1, 2, 3]


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_matches_brute_force_on_random_and_lattice_points(k):
    rng = np.random.default_rng(k)
    random_xy = rng.uniform(0, 100, size=(150, 2))
    r, c = np.divmod(np.arange(12 * 9), 9)
    lattice = np.column_stack([c * 25.0, r * 23.0])
    for xy, depot in ((random_xy, (50.0, -5.0)), (lattice, (0.0, 0.0))):
        got = [x.tolist() for x in round_robin_routes(xy, depot, k)]
        assert got == _brute_round_robin(xy, depot, k)


def test_index_removal_and_exhaustion():
    idx = UnvisitedIndex(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))
    assert idx.pop_nearest((0.1, 0.0)) == (0, pytest.approx(0.1))
    assert idx.pop_nearest((0.1, 0.0))[0] == 1
    assert idx.pop_nearest((0.1, 0.0))[0] == 2
    with pytest.raises(ValueError, match="no unvisited"):
        idx.nearest((0.0, 0.0))
    with pytest.raises(ValueError, match="already visited"):
        idx.remove(1)


def test_nearest_neighbour_path_is_permutation():
    xy = np.random.default_rng(1).uniform(size=(500, 2))
    order = nearest_neighbour_path(xy, 7)
    assert order[0] == 7 and sorted(order.tolist()) == list(range(500))


def test_battery_round_robin_recharges_and_respects_reserve():
    # Speed 1 m/s, no sampling, battery 100 s, so 95 s usable above the 5 % reserve.
    # Waypoints 40 m east (#0) and 40 m west (#1), tied: #0 first (40 s used). Then #1
    # needs 80 s to reach plus 40 s home = 120 s > 55 s left: home, recharge, then #1.
    xy = np.array([[40.0, 0.0], [-40.0, 0.0]])
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, sample_time_s=0.0, flight_time_s=100.0, recharge_time_s=50.0)
    problem = SurveyProblem(xy, (0.0, 0.0), (drone,))
    assert round_robin_sorties(problem) == [[[0], [1]]]
    assert split_into_sorties(problem, 0, [0, 1]) == [[0], [1]]
    route = evaluate_route(problem, 0, [[0], [1]])
    # Two 80 m round trips plus one 50 s recharge; the charge on landing is 1 - 0.8 = 0.2.
    assert (route.length_m, route.time_s, route.recharges) == (160.0, 210.0, 1)
    assert route.min_charge == pytest.approx(0.2) and route.battery_ok


def test_low_initial_charge_recharges_first():
    # 17.5% of 100 s leaves 12.5 s usable: the 2 x 10 m round trip (20 s) needs a recharge.
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, sample_time_s=0.0, flight_time_s=100.0, initial_charge=0.175)
    problem = SurveyProblem(np.array([[10.0, 0.0]]), (0.0, 0.0), (drone,))
    assert round_robin_sorties(problem) == [[[0]]]


def test_out_of_range_waypoint_is_refused():
    drone = DroneSpec(altitude_m=0.0, speed_m_s=1.0, flight_time_s=100.0)
    problem = SurveyProblem(np.array([[10.0, 0.0], [60.0, 0.0]]), (0.0, 0.0), (drone,))
    with pytest.raises(ValueError, match="waypoint 1 is 60.0 m"):
        round_robin_sorties(problem)


def test_earliest_first_gives_work_to_the_free_drone():
    # Drone 0 is slow (0.1 m/s): after its first waypoint its clock is far ahead, so in
    # earliest-first mode the fast drone takes every other waypoint.
    xy = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    slow, fast = DroneSpec(altitude_m=0.0, speed_m_s=0.1, sample_time_s=0.0), DroneSpec(altitude_m=0.0, speed_m_s=10.0, sample_time_s=0.0)
    problem = SurveyProblem(xy, (0.0, 0.0), (slow, fast))
    assert round_robin_sorties(problem, earliest_first=True) == [[[0]], [[1, 2, 3]]]
    assert round_robin_sorties(problem) == [[[0, 2]], [[1, 3]]]
