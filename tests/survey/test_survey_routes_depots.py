"""Per-drone depots: planners, lower bound, exports and the drone file."""

import json

import numpy as np
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey.drones import DroneSpec, parse_drone_file
from rocsafe_dbn.survey.grid import waypoint_grid
from rocsafe_dbn.survey.points_io import write_points_geojson
from rocsafe_dbn.survey.polygon import SurveyPolygon
from rocsafe_dbn.survey.route_export import routes_to_geojson, write_qgc_plans, write_routes_csv
from rocsafe_dbn.survey.routing import Backend, Method, SurveyProblem, lower_bound, plan_routes
from rocsafe_dbn.survey.routing.bounds import euclidean_mst_length, rooted_mst_length
from rocsafe_dbn.survey.routing.nearest import round_robin_routes, round_robin_sorties
from rocsafe_dbn.survey.routing.plan import Method as M
from rocsafe_dbn.survey.routing.plan import make_plan

# Six waypoints at x = 1..6 on a line; drone 0 lives at x = 0, drone 1 at x = 7.
LINE = np.column_stack([np.arange(1.0, 7.0), np.zeros(6)])
ENDS = [(0.0, 0.0), (7.0, 0.0)]


def _line_problem(spec=None):
    spec = spec if spec is not None else DroneSpec(altitude_m=0.0)
    return SurveyProblem(LINE, (0.0, 0.0), (spec, spec), depots=ENDS)


def _exactly_once(problem, plan):
    visits = np.concatenate([r.waypoints for r in plan.routes])
    assert sorted(visits.tolist()) == list(range(problem.n))


def test_depots_default_to_the_shared_depot_and_are_validated():
    p = SurveyProblem(LINE, (0.0, 0.0), (DroneSpec(altitude_m=0.0),) * 3)
    assert p.depots.shape == (3, 2) and (p.depots == 0).all() and p.shared_depot
    q = SurveyProblem(LINE, (0.0, 0.0), (DroneSpec(altitude_m=0.0),) * 2, depots=[None, (7.0, 0.0)])
    assert q.depots.tolist() == [[0.0, 0.0], [7.0, 0.0]] and not q.shared_depot
    # Drone 1's depot is 1 m from waypoint 5 (x = 6) and 6 m from waypoint 0 (x = 1).
    assert q.home_distance[1, 5] == 1.0 and q.home_distance[1, 0] == 6.0
    with pytest.raises(ValueError, match="one entry per drone"):
        SurveyProblem(LINE, (0.0, 0.0), (DroneSpec(altitude_m=0.0),) * 2, depots=[(0.0, 0.0)])
    with pytest.raises(ValueError, match="depot of drone 1"):
        SurveyProblem(LINE, (0.0, 0.0), (DroneSpec(altitude_m=0.0),) * 2, depots=[(0.0, 0.0), (np.nan, 0.0)])


def test_round_robin_from_opposite_ends_takes_halves():
    # Turns: drone 0 (at 0) takes x=1, drone 1 (at 7) takes x=6, then x=2, x=5, x=3, x=4.
    routes = round_robin_routes(LINE, np.array(ENDS), 2)
    assert [r.tolist() for r in routes] == [[0, 1, 2], [5, 4, 3]]
    assert round_robin_sorties(_line_problem()) == [[[0, 1, 2]], [[5, 4, 3]]]


@pytest.mark.parametrize("method, backend", [
    (Method.NEAREST, Backend.AUTO), (Method.SOLVER, Backend.ORTOOLS), (Method.SOLVER, Backend.PYVRP),
])
def test_two_drones_at_opposite_ends_each_take_their_half(method, backend):
    problem = _line_problem()
    plan = plan_routes(problem, method, time_limit_s=1.0, backend=backend)
    _exactly_once(problem, plan)
    assert [sorted(r.waypoints.tolist()) for r in plan.routes] == [[0, 1, 2], [3, 4, 5]]
    # Each flies 0 -> 1 -> 2 -> 3 -> 0 (6 m) at 5 m/s and samples 3 x 2 s: 7.2 s.
    for r in plan.routes:
        assert r.length_m == pytest.approx(6.0) and r.time_s == pytest.approx(7.2)


def test_solvers_recover_the_halves_from_a_lopsided_start():
    from rocsafe_dbn.survey.routing.pyvrp_backend import cap_search
    from rocsafe_dbn.survey.routing.solver import solve_ortools

    problem = _line_problem()
    bound = lower_bound(problem).time_s
    lopsided = [[0, 1, 2, 3, 4, 5], []]
    routes = cap_search(problem, lopsided, bound, 1.5)
    assert [sorted(r) for r in routes] == [[0, 1, 2], [3, 4, 5]]
    sorties = solve_ortools(problem, [[lopsided[0]], []], 1.5)
    plan = make_plan(problem, sorties, M.SOLVER, "ortools", bound, 0.0)
    assert plan.longest_time_s == pytest.approx(7.2)


def test_lower_bound_by_hand_with_distinct_depots():
    b = lower_bound(_line_problem())
    # 1. Cheapest round trip to each waypoint: x=3 from 0 (or x=4 from 7) is 2*3/5 + 2 = 3.2 s.
    assert b.farthest_s == pytest.approx(3.2)
    # 2. Forest rooted at the depots: the six unit gaps minus one (x=0..6 and x=7 merged): 6 m.
    #    LP: l0 + l1 >= 6, m0 + m1 = 6, l_k / 5 + 2 m_k <= T  =>  2 T >= 6/5 + 12, T >= 6.6 s.
    assert b.mst_m == pytest.approx(6.0)
    assert b.spanning_tree_s == pytest.approx(6.6, rel=1e-6)
    # 3. Spacing 1, nearest waypoint 1 m from each depot: m_k <= floor((T - 0.2) / 2.2),
    #    3 + 3 = 6 needs T >= 3 * 2.2 + 0.2 = 6.8 s (the optimum is 7.2 s).
    assert b.spacing_s == pytest.approx(6.8, rel=1e-6)
    assert b.time_s == pytest.approx(6.8, rel=1e-6)


def test_rooted_forest_does_not_join_the_depots():
    # Depots 1000 m apart with one waypoint 1 m from each: the routes fly 4 m in all, so
    # a tree through both depots (about 1000 m) would not be a lower bound; the forest is 2 m.
    depots = np.array([[0.0, 0.0], [1000.0, 0.0]])
    pts = np.array([[1.0, 0.0], [999.0, 0.0]])
    assert rooted_mst_length(depots, pts) == pytest.approx(2.0)
    # One distinct depot: the ordinary MST of depot and waypoints (0-1-2-3 on a line: 3 m).
    line = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    assert rooted_mst_length(np.zeros((2, 2)), line) == pytest.approx(3.0)
    assert rooted_mst_length(np.zeros((1, 2)), line) == euclidean_mst_length(np.vstack([[0.0, 0.0], line]))
    # A waypoint on a depot costs nothing.
    assert rooted_mst_length(depots, np.array([[0.0, 0.0], [999.0, 0.0]])) == pytest.approx(1.0)


def test_rooted_forest_delaunay_path_matches_dense():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1000, size=(2600, 2))
    depots = np.array([[0.0, 0.0], [1000.0, 1000.0], [0.0, 1000.0]])
    from rocsafe_dbn.survey.routing import bounds

    big = rooted_mst_length(depots, pts)
    old = bounds._DENSE_MST_MAX
    bounds._DENSE_MST_MAX = 10_000
    try:
        dense = rooted_mst_length(depots, pts)
    finally:
        bounds._DENSE_MST_MAX = old
    assert big == pytest.approx(dense, rel=1e-9)


def test_battery_drones_recharge_at_their_own_depot():
    # 10 s of flight from full, 5 % reserve: 9.5 s usable; one waypoint costs at least
    # 2 s sampling + legs, so each drone needs several sorties from its own end.
    spec = DroneSpec(altitude_m=0.0, flight_time_s=10.0, recharge_time_s=5.0)
    problem = _line_problem(spec)
    for method, backend in [(Method.NEAREST, Backend.AUTO), (Method.SOLVER, Backend.ORTOOLS)]:
        plan = plan_routes(problem, method, time_limit_s=1.0, backend=backend)
        _exactly_once(problem, plan)
        assert all(r.battery_ok for r in plan.routes)
        for r in plan.routes:
            home = problem.depots[r.drone]
            for sortie in r.sorties:
                stops = np.vstack([home, problem.xy[sortie], home])
                air = np.linalg.norm(np.diff(stops, axis=0), axis=1).sum() / 5.0 + 2.0 * len(sortie)
                assert air <= 9.5 + 1e-9
        assert plan.longest_time_s >= plan.lower_bound_time_s - 1e-9


RING = [(-9.0671, 53.2782), (-9.0656, 53.2782), (-9.0656, 53.27874), (-9.0671, 53.27874)]


@pytest.fixture(scope="module")
def corners():
    polygon = SurveyPolygon.from_lonlat(RING)
    grid = waypoint_grid(polygon, 23.0, 25.0)
    homes = [polygon.projection.to_local(lon, lat) for lon, lat in (RING[0], RING[2])]
    problem = SurveyProblem(grid.xy, grid.xy[0], (DroneSpec(), DroneSpec()), depots=homes)  # missions at the default 30 m
    plan = plan_routes(problem, Method.NEAREST)
    return grid, problem, plan


def test_qgc_plans_take_off_from_each_drones_corner(corners, tmp_path):
    grid, problem, plan = corners
    write_qgc_plans(tmp_path, plan, problem, grid)
    for k, (lon, lat) in enumerate((RING[0], RING[2])):
        doc = json.loads((tmp_path / f"drone{k}.plan").read_text())
        home = doc["mission"]["plannedHomePosition"]
        assert home[0] == pytest.approx(lat, abs=1e-9) and home[1] == pytest.approx(lon, abs=1e-9)
        takeoff = doc["mission"]["items"][0]["params"]
        assert takeoff[4] == pytest.approx(lat, abs=1e-9) and takeoff[5] == pytest.approx(lon, abs=1e-9)


def test_geojson_and_csv_use_each_drones_depot(corners, tmp_path):
    grid, problem, plan = corners
    doc = routes_to_geojson(plan, problem, grid)
    depots = [f for f in doc["features"] if f["properties"]["role"] == "depot"]
    assert [f["properties"]["drones"] for f in depots] == [[0], [1]]
    lines = [f for f in doc["features"] if f["properties"]["role"] == "route"]
    for k, (lon, lat) in enumerate((RING[0], RING[2])):
        assert lines[k]["geometry"]["coordinates"][0] == pytest.approx([lon, lat], abs=1e-9)
        assert lines[k]["geometry"]["coordinates"][-1] == pytest.approx([lon, lat], abs=1e-9)
    write_routes_csv(tmp_path / "r.csv", plan, problem, grid)
    rows = (tmp_path / "r.csv").read_text().splitlines()[1:]
    first = {}
    for row in rows:
        cells = row.split(",")
        first.setdefault(int(cells[0]), (float(cells[-2]), float(cells[-1])))
    for k, (lon, lat) in enumerate((RING[0], RING[2])):
        assert first[k] == pytest.approx((lon, lat), abs=1e-9)


def test_drone_file_depots_and_cli(corners, tmp_path, capsys):
    grid, _, _ = corners
    parsed = parse_drone_file("[[drone]]\ndepot = [53.2782, -9.0671]\n[[drone]]\nspeed_m_s = 4\n")
    assert parsed.depots == ((53.2782, -9.0671), None) and parsed.drones[1].speed_m_s == 4.0
    for text, message in [
        ("[[drone]]\ndepot = [53.2]", "depot must be two finite numbers"),
        ("[[drone]]\ndepot = 'here'", "depot must be two finite numbers"),
        ("[[drone]]\ndepot = [53.2, inf]", "depot must be two finite numbers"),
    ]:
        with pytest.raises(ValueError, match=message):
            parse_drone_file(text)
    write_points_geojson(grid, tmp_path / "pts.geojson")
    config = tmp_path / "drones.toml"
    config.write_text(f"[[drone]]\n\n[[drone]]\ndepot = [{RING[2][1]}, {RING[2][0]}]\n")
    code = main(["plan", str(tmp_path / "pts.geojson"), "--drone-config", str(config), "--method", "nearest",
                 "--json", "--qgc", str(tmp_path / "qgc")])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(w for r in out["routes"] for w in r["waypoints"]) == list(range(grid.n_points))
    home0 = json.loads((tmp_path / "qgc" / "drone0.plan").read_text())["mission"]["plannedHomePosition"]
    home1 = json.loads((tmp_path / "qgc" / "drone1.plan").read_text())["mission"]["plannedHomePosition"]
    # Drone 0 has no depot of its own: the default shared depot, waypoint 0.
    assert home0[:2] == pytest.approx([grid.lonlat[0][1], grid.lonlat[0][0]], abs=1e-9)
    assert home1[:2] == pytest.approx([RING[2][1], RING[2][0]], abs=1e-9)
    config.write_text("[[drone]]\ndepot = [-9.0671, 53.2782]\n")
    assert main(["plan", str(tmp_path / "pts.geojson"), "--drone-config", str(config), "--method", "nearest"]) == 2
    assert "latitude first" in capsys.readouterr().err


def test_tour_split_keeps_the_low_battery_drone_off_a_recharge():
    from rocsafe_dbn.survey.routing.nearest import tour_split_sorties

    # Drone 0: 100 s battery at 8 %: 3 s usable above the 5 % reserve, enough for x = 1
    # only (0.2 s out, 2 s sampling, 0.2 s back = 2.4 s); a recharge costs 600 s.
    # Drone 1: no limit. Best cut of the tour x = 1..6: drone 0 takes x = 1 (2.4 s),
    # drone 1 flies 0 -> 2 -> ... -> 6 -> 0: 12 m at 5 m/s + 5 x 2 s = 12.4 s.
    low = DroneSpec(altitude_m=0.0, flight_time_s=100.0, initial_charge=0.08, recharge_time_s=600.0)
    problem = SurveyProblem(LINE, (0.0, 0.0), (low, DroneSpec(altitude_m=0.0)))
    sorties = tour_split_sorties(problem, upper_s=1000.0)
    assert sorties == [[[0]], [[1, 2, 3, 4, 5]]]
    plan = make_plan(problem, sorties, M.SOLVER, "nearest", 0.0, 0.0)
    assert plan.longest_time_s == pytest.approx(12.4)
    assert plan.routes[0].recharges == 0 and plan.routes[0].battery_ok


def test_auto_with_batteries_keeps_routes_within_the_initial_charge():
    from rocsafe_dbn.survey.routing.pyvrp_backend import cap_search

    low = DroneSpec(altitude_m=0.0, flight_time_s=100.0, initial_charge=0.08, recharge_time_s=600.0)
    problem = SurveyProblem(LINE, (0.0, 0.0), (low, DroneSpec(altitude_m=0.0)))
    # From a start with drone 1 doing everything (14.4 s), the limited search may give
    # drone 0 only what fits 3 s: x = 1 (2.4 s); the optimum of the test above, 12.4 s.
    routes = cap_search(problem, [[], [0, 1, 2, 3, 4, 5]], 0.0, 2.0, air_limit_s=[3.0, np.inf])
    plan = make_plan(problem, [[r] if r else [] for r in routes], M.SOLVER, "pyvrp", 0.0, 0.0)
    assert plan.routes[0].air_time_s <= 3.0 and plan.longest_time_s == pytest.approx(12.4)
    auto = plan_routes(problem, Method.SOLVER, time_limit_s=2.0)
    _exactly_once(problem, auto)
    assert all(r.battery_ok for r in auto.routes) and auto.longest_time_s == pytest.approx(12.4)
