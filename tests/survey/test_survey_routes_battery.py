"""Battery-limited routes against the exact optimum; split, 2-opt and the sortie bound."""

import functools
import itertools
import math

import numpy as np
import pytest
import shapely
from reference_routes import optimum, optimum_without_recharges, recharge_instance

from rocsafe_dbn.survey.drones import DroneSpec
from rocsafe_dbn.survey.routing import Backend, Method, SurveyProblem, lower_bound, plan_routes
from rocsafe_dbn.survey.routing.bounds import min_sorties
from rocsafe_dbn.survey.routing.sortie_search import split_tour, two_opt_order

RESERVE = 0.05


def _tuples(specs):
    return [(d.speed_m_s, d.sample_time_s, d.flight_time_s, d.initial_charge, d.recharge_time_s) for d in specs]


# ------------------------------------------------------------------ the reference


def test_reference_on_hand_worked_cases():
    # Depot at the origin, waypoints at (100, 0) and (-100, 0); 5 m/s, 2 s sampling.
    # Both in one sortie: 400 m -> 80 s + 4 s = 84 s of air; one each: 200 m -> 42 s.
    xy = np.array([[100.0, 0.0], [-100.0, 0.0]])
    # A 60 s battery (57 s usable) cannot fly 84 s: two sorties and one recharge of 30 s
    # between them: 42 + 30 + 42 = 114 s.
    assert optimum(xy, [(0, 0)], [(5.0, 2.0, 60.0, 1.0, 30.0)]) == pytest.approx(114.0)
    # Starting at 50 % (27 s usable) not even one 42 s sortie fits: recharge first, 144 s.
    assert optimum(xy, [(0, 0)], [(5.0, 2.0, 60.0, 0.5, 30.0)]) == pytest.approx(144.0)
    # A 100 s battery (95 s usable) flies both at once: 84 s.
    assert optimum(xy, [(0, 0)], [(5.0, 2.0, 100.0, 1.0, 30.0)]) == pytest.approx(84.0)
    # Two drones: one waypoint each, 42 s.
    assert optimum(xy, [(0, 0)] * 2, [(5.0, 2.0, 60.0, 1.0, 30.0)] * 2) == pytest.approx(42.0)
    # Without recharges one 60 s drone cannot do both; a 100 s one can.
    assert optimum_without_recharges(xy, [(0, 0)], [(5.0, 2.0, 60.0, 1.0, 30.0)]) == math.inf
    assert optimum_without_recharges(xy, [(0, 0)], [(5.0, 2.0, 100.0, 1.0, 30.0)]) == pytest.approx(84.0)


@functools.cache
def _instance(seed: int):
    return recharge_instance(seed)


def _independent_time(problem, route):
    """Route time flown leg by leg from the rules (recharge between sorties, and before
    the first one if the initial charge would fall below the reserve), and whether the
    charge stays above the reserve."""
    spec = problem.drones[route.drone]
    depot = problem.depots[route.drone]
    t, charge, ok = 0.0, spec.initial_charge, True
    for j, sortie in enumerate(route.sorties):
        stops = np.vstack([depot, problem.xy[sortie], depot])
        air = np.linalg.norm(np.diff(stops, axis=0), axis=1).sum() / spec.speed_m_s
        air += len(sortie) * spec.sample_time_s
        if j > 0 or charge - air / spec.flight_time_s < RESERVE:
            t, charge = t + spec.recharge_time_s, 1.0
        t, charge = t + air, charge - air / spec.flight_time_s
        ok = ok and charge >= RESERVE - 1e-9
    return t, ok


@pytest.mark.parametrize("seed", range(10))  # the first 10 instances of the generator
def test_small_recharge_instances_within_one_percent_of_the_optimum(seed):
    xy, depot, specs = _instance(seed)
    problem = SurveyProblem(xy, depot, specs)
    best = optimum(xy, [depot] * len(specs), _tuples(specs))
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=10.0, seed=0)
    times = [_independent_time(problem, r) for r in plan.routes]
    assert all(ok for _, ok in times)
    assert max(t for t, _ in times) == pytest.approx(plan.longest_time_s)
    assert sorted(np.concatenate([r.waypoints for r in plan.routes]).tolist()) == list(range(problem.n))
    assert plan.longest_time_s <= 1.01 * best
    # The bound is a bound (and the optimum is no better than the optimum).
    assert plan.lower_bound_time_s <= best + 1e-6 <= plan.longest_time_s + 1e-6


def test_the_plan_flies_the_sortie_fitting_the_initial_charge_first():
    # Depot at the origin, A = (-20, 0) and B = (150, 0); 5 m/s, no sampling; a 70 s
    # battery (66.5 s usable) at 30 % (17.5 s usable), 10 s to recharge. A alone: 40 m,
    # 8 s; B alone: 300 m, 60 s; both: 340 m, 68 s > 66.5 s, so two sorties. A first (it
    # fits the initial charge): 8 + 10 + 60 = 78 s; B first would need a recharge before
    # it too: 10 + 60 + 10 + 8 = 88 s.
    xy = np.array([[-20.0, 0.0], [150.0, 0.0]])
    spec = DroneSpec(altitude_m=0.0, speed_m_s=5.0, sample_time_s=0.0, flight_time_s=70.0, initial_charge=0.3, recharge_time_s=10.0)
    problem = SurveyProblem(xy, (0.0, 0.0), (spec,))
    assert optimum(xy, [(0, 0)], _tuples((spec,))) == pytest.approx(78.0)
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=2.0, backend=Backend.SORTIES)
    assert plan.longest_time_s == pytest.approx(78.0)
    assert [s.tolist() for s in plan.routes[0].sorties] == [[0], [1]]


# ------------------------------------------------------------------------- split


def _brute_split(problem, tour):
    """Least longest route over every cut of ``tour`` into consecutive sorties and every
    labelling of those sorties with drones in which each drone's sorties are consecutive."""
    n, K = len(tour), problem.k
    best = math.inf
    for cuts in itertools.product([False, True], repeat=n - 1):
        sorties, run = [], [tour[0]]
        for w, cut in zip(tour[1:], cuts):
            if cut:
                sorties.append(run)
                run = []
            run.append(w)
        sorties.append(run)
        for labels in itertools.product(range(K), repeat=len(sorties)):
            blocks = [label for label, _ in itertools.groupby(labels)]
            if len(blocks) != len(set(blocks)):
                continue
            routes = [[s for s, lab in zip(sorties, labels) if lab == k] for k in range(K)]
            longest = 0.0
            for k, rs in enumerate(routes):
                spec = problem.drones[k]
                u, u0 = spec.usable_s(1.0), spec.usable_s(spec.initial_charge)
                airs = []
                for s in rs:
                    stops = np.vstack([problem.depots[k], problem.xy[s], problem.depots[k]])
                    airs.append(np.linalg.norm(np.diff(stops, axis=0), axis=1).sum() / spec.speed_m_s
                                + len(s) * spec.sample_time_s)
                if any(a > u for a in airs):
                    longest = math.inf
                    break
                if airs:
                    t = sum(airs) + spec.recharge_time_s * (len(airs) - 1 + (not any(a <= u0 for a in airs)))
                    longest = max(longest, t)
            best = min(best, longest)
    return best


@pytest.mark.parametrize("seed", range(3))
def test_split_is_optimal_for_its_tour(seed):
    # The split tries both directions of the tour and every drone order: the brute force
    # over one direction gives an upper bound, the better direction the value.
    xy, depot, specs = _instance(100 + seed)
    xy, specs = xy[:7], specs[:2]
    problem = SurveyProblem(xy, depot, specs)
    tour = list(range(7))
    value, routes = split_tour(problem, tour, 1e9)
    assert sorted(w for r in routes for s in r for w in s) == tour
    expected = min(_brute_split(problem, tour), _brute_split(problem, tour[::-1]))
    assert value == pytest.approx(expected, rel=1.1e-3)  # bisected to 1e-3
    assert value >= expected - 1e-9


# ------------------------------------------------------------------- 2-opt clean


def _crossings(points):
    """Pairs of non-adjacent legs of a closed path that cross properly."""
    legs = [shapely.LineString([points[i], points[i + 1]]) for i in range(len(points) - 1)]
    out = []
    for i, j in itertools.combinations(range(len(legs)), 2):
        if j - i >= 2 and legs[i].crosses(legs[j]):
            out.append((i, j))
    return out


def test_two_opt_removes_a_crossing():
    # Depot (0, 0), square corners visited in the crossing order (0,10) -> (10,0) -> (10,10)
    # -> ... : 2-opt must give the perimeter order, 40 m.
    xy = np.array([[0.0, 10.0], [10.0, 0.0], [10.0, 10.0]])
    order = two_opt_order(xy, np.zeros(2), [0, 1, 2])
    path = np.vstack([[0, 0], xy[order], [0, 0]])
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(40.0)


@pytest.mark.parametrize("battery", [True, False])
def test_returned_sorties_do_not_cross_themselves(battery):
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 300, size=(60, 2))
    spec = DroneSpec(altitude_m=0.0, flight_time_s=300.0, recharge_time_s=60.0) if battery else DroneSpec(altitude_m=0.0)
    problem = SurveyProblem(xy, (0.0, 0.0), (spec,) * 2)
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=3.0)
    for route in plan.routes:
        for sortie in route.sorties:
            points = np.vstack([[0, 0], xy[sortie], [0, 0]])
            assert _crossings(points) == []


# --------------------------------------------------------------- the sortie bound


def test_sortie_count_by_hand():
    # Ten waypoints 100 m east of the depot, 1 m apart (x = 100..109), one drone at 5 m/s
    # with no sampling and a 100 s battery (95 s usable). A sortie reaching rho = 100 m with
    # m waypoints flies >= 200 + (m - 1) m: (200 + m - 1) / 5 <= 95 -> m <= 276: one sortie.
    xy = np.column_stack([100.0 + np.arange(10), np.zeros(10)])
    spec = DroneSpec(altitude_m=0.0, speed_m_s=5.0, sample_time_s=0.0, flight_time_s=100.0)
    assert min_sorties(SurveyProblem(xy, (0, 0), (spec,)), 1.0)[0] == 1
    # With 20 s sampling: 40 + 20 m + (m - 1) / 5 <= 95 -> m <= 2.7, so 2 per sortie and
    # ceil(10 / 2) = 5 sorties (at rho = 100 m; farther layers need fewer).
    spec = DroneSpec(altitude_m=0.0, speed_m_s=5.0, sample_time_s=20.0, flight_time_s=100.0, recharge_time_s=50.0)
    problem = SurveyProblem(xy, (0, 0), (spec,))
    assert min_sorties(problem, 1.0)[0] == 5
    # Five sorties, four recharges (200 s), 10 x 20 s of sampling. Flown length: MST +
    # sigma(5) = 109 + (100 + 101 + 102 + 103 + 104) = 619 m, or twice the integral of
    # N(rho): on (0, 100] all 10 waypoints are out, c(0) = floor((95 + 0.2) / 20.2) = 4, so
    # N = 3 (300 m); on (100 + j - 1, 100 + j] for j = 1..9 the 10 - j waypoints beyond need
    # ceil((10 - j) / 2) sorties (c = 2 there): 5 + 4 + 4 + 3 + 3 + 2 + 2 + 1 + 1 = 25 m;
    # twice 325 = 650 m. So T - 4 x 50 >= 650 / 5 + 200: T >= 530 s (six sorties would
    # need T - 250 >= (619 + 105) / 5 + 200, T >= 594.8 s).
    bound = lower_bound(problem)
    assert bound.min_sorties == 5
    assert bound.sorties_s == pytest.approx(530.0, rel=1e-6)
    # And the optimum (exact for 10 waypoints) is no lower.
    assert bound.time_s <= optimum(xy, [(0, 0)], _tuples((spec,))) + 1e-6
