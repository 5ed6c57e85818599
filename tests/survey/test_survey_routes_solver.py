"""Planners: coverage exactly once, batteries simulated independently, solver not worse than NN."""

import itertools

import numpy as np
import pytest

from rocsafe_dbn.survey.drones import DroneSpec
from rocsafe_dbn.survey.routing import Backend, Method, SurveyProblem, plan_routes

RESERVE = 0.05


def _lattice(rows, cols, dy=23.0, dx=25.0):
    r, c = np.divmod(np.arange(rows * cols), cols)
    return np.column_stack([c * dx, r * dy]).astype(float)


def _simulate(problem, route):
    """Fly the route leg by leg; returns (time, lowest charge seen away from the depot)."""
    spec = problem.drones[route.drone]
    charge, t, lowest = spec.initial_charge, 0.0, 1.0
    recharges_left = route.recharges
    # A recharge before the first sortie happens when the plan counts one per sortie.
    first_recharge = route.recharges == len(route.sorties) and route.sorties
    for j, sortie in enumerate(route.sorties):
        if j > 0 or first_recharge:
            charge, t = 1.0, t + spec.recharge_time_s
            recharges_left -= 1
        stops = [problem.depot, *problem.xy[sortie], problem.depot]
        for a, b in itertools.pairwise(stops):
            leg = np.linalg.norm(b - a) / spec.speed_m_s
            t += leg
            charge -= leg / spec.flight_time_s
            lowest = min(lowest, charge)
        t += len(sortie) * spec.sample_time_s
        charge -= len(sortie) * spec.sample_time_s / spec.flight_time_s
        lowest = min(lowest, charge)
    assert recharges_left == 0
    return t, lowest


def _check(problem, plan):
    visits = np.concatenate([r.waypoints for r in plan.routes])
    assert sorted(visits.tolist()) == list(range(problem.n))
    for route in plan.routes:
        t, lowest = _simulate(problem, route)
        assert route.time_s == pytest.approx(t)
        assert lowest >= RESERVE - 1e-9
    assert plan.longest_time_s >= plan.lower_bound_time_s - 1e-9


@pytest.mark.parametrize("k", [1, 2, 3])
def test_pyvrp_not_worse_than_nearest_on_a_lattice(k):
    problem = SurveyProblem(_lattice(6, 7), (0.0, 0.0), (DroneSpec(altitude_m=0.0),) * k)
    nn = plan_routes(problem, Method.NEAREST)
    solved = plan_routes(problem, Method.SOLVER, time_limit_s=2.0, backend=Backend.PYVRP)
    _check(problem, nn)
    _check(problem, solved)
    assert solved.longest_time_s <= nn.longest_time_s + 1e-9


def test_ortools_with_batteries_and_recharges():
    # Three drones as in the source's battery case (1200 s, 1200 s, 2400 s; 17.5 %, 33.3 %, 100 %;
    # 600 s recharge) on a 6 x 8 lattice from a corner depot.
    drones = (
        DroneSpec(altitude_m=0.0, flight_time_s=1200.0, initial_charge=0.175, recharge_time_s=600.0),
        DroneSpec(altitude_m=0.0, flight_time_s=1200.0, initial_charge=0.333, recharge_time_s=600.0),
        DroneSpec(altitude_m=0.0, flight_time_s=2400.0, initial_charge=1.0, recharge_time_s=600.0),
    )
    problem = SurveyProblem(_lattice(6, 8), (0.0, 0.0), drones)
    nn = plan_routes(problem, Method.NEAREST)
    solved = plan_routes(problem, Method.SOLVER, time_limit_s=3.0)
    _check(problem, nn)
    _check(problem, solved)
    assert solved.longest_time_s <= nn.longest_time_s + 1e-9


def test_ortools_forced_recharges_are_feasible():
    # 30 waypoints 25 m apart: two drones need >= 30 * (23 / 5 + 2) = 198 s of air time
    # between them, and 95 s usable per charge covers at most 2 x 95 s: more sorties.
    drone = DroneSpec(altitude_m=0.0, speed_m_s=5.0, sample_time_s=2.0, flight_time_s=100.0, recharge_time_s=100.0)
    problem = SurveyProblem(_lattice(5, 6), (-10.0, -10.0), (drone, drone))
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=3.0, backend=Backend.ORTOOLS)
    _check(problem, plan)
    assert sum(len(r.sorties) for r in plan.routes) > 2


def test_heterogeneous_drones_pyvrp():
    drones = (DroneSpec(altitude_m=0.0, speed_m_s=3.0, sample_time_s=1.0), DroneSpec(altitude_m=0.0, speed_m_s=8.0, sample_time_s=3.0))
    xy = np.random.default_rng(2).uniform(0, 300, size=(40, 2))
    problem = SurveyProblem(xy, (150.0, 0.0), drones)
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=2.0)
    _check(problem, plan)
    assert plan.backend in {"pyvrp", "nearest"}


def test_plan_dict_has_the_cli_keys():
    problem = SurveyProblem(_lattice(2, 3), (0.0, 0.0), (DroneSpec(altitude_m=0.0),) * 2)
    d = plan_routes(problem, Method.NEAREST).to_dict()
    assert {"routes", "longest_time_s", "lower_bound_time_s"} <= set(d)
    assert {"drone", "waypoints", "length_m", "time_s", "sorties"} <= set(d["routes"][0])


def test_bad_arguments():
    problem = SurveyProblem(_lattice(2, 2), (0.0, 0.0), (DroneSpec(altitude_m=0.0, flight_time_s=1000.0),))
    with pytest.raises(ValueError, match="time_limit_s"):
        plan_routes(problem, time_limit_s=0)
    with pytest.raises(ValueError, match="PyVRP"):
        plan_routes(problem, backend=Backend.PYVRP)
    with pytest.raises(ValueError, match="shape"):
        SurveyProblem(np.zeros((3, 3)), (0.0, 0.0), (DroneSpec(altitude_m=0.0),))
    with pytest.raises(ValueError, match="depot"):
        SurveyProblem(np.zeros((3, 2)), (0.0,), (DroneSpec(altitude_m=0.0),))


def test_pyvrp_cap_search_finds_the_brute_force_min_max():
    from itertools import permutations

    from rocsafe_dbn.survey.routing import lower_bound, make_plan
    from rocsafe_dbn.survey.routing.pyvrp_backend import cap_search

    # Seven scattered waypoints, a slow drone that samples fast and a fast one that samples
    # slowly (two PyVRP vehicle types). Reference: every split of the waypoints between
    # the two drones, each part flown in its best order (all permutations), no solver.
    xy = np.random.default_rng(5).uniform(0, 200, size=(7, 2))
    depot = np.array([100.0, -20.0])
    drones = (
        DroneSpec(altitude_m=0.0, speed_m_s=3.0, sample_time_s=1.0),
        DroneSpec(altitude_m=0.0, speed_m_s=8.0, sample_time_s=6.0),
    )
    problem = SurveyProblem(xy, depot, drones)

    def shortest_loop(part):
        if not part:
            return 0.0
        best = np.inf
        for order in permutations(part):
            stops = np.vstack([depot, xy[list(order)], depot])
            best = min(best, np.linalg.norm(np.diff(stops, axis=0), axis=1).sum())
        return best

    def route_time(k, part):
        return shortest_loop(part) / drones[k].speed_m_s + len(part) * drones[k].sample_time_s

    optimum = np.inf
    for mask in range(2 ** 7):
        mine = [i for i in range(7) if mask >> i & 1]
        theirs = [i for i in range(7) if not mask >> i & 1]
        optimum = min(optimum, max(route_time(0, mine), route_time(1, theirs)))

    bound = lower_bound(problem).time_s
    routes = cap_search(problem, [list(range(7)), []], bound, 3.0)
    sorties = [[r] if r else [] for r in routes]
    plan = make_plan(problem, sorties, Method.SOLVER, "pyvrp", bound, 0.0)
    assert sorted(w for r in routes for w in r) == list(range(7))
    # Centisecond leg times inside PyVRP: a plan within 8 legs x 0.005 s of the optimum
    # may look as good as the optimum to it.
    assert optimum - 1e-9 <= plan.longest_time_s <= optimum + 0.04
