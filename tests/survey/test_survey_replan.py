"""Re-planning in flight (``rocsafe_dbn.survey.replan``, ``rocsafe-dbn replan``).

The battery case of the source (three drones, 17.5 %, 33.3 % and full) is planned, half of
every route is flown, drone 1 is lost, and the rest is re-planned through the command line
in a subprocess. Charges, flights home and the new missions are checked independently of the
planner: geodesic legs with pyproj's ``Geod`` and the missions read back (QGC ``.plan`` as
JSON, WPL with pymavlink) and flown again, as in ``test_survey_mission_replay``.
"""

from __future__ import annotations

import collections
import itertools
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# The source's battery case with its vertical rates, as the mission-replay test flies it.
from test_survey_mission_replay import CHARGE0, DRONES, FLIGHT, GEOD, RESERVE

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey import DroneSpec, Method, SurveyProblem, plan_routes
from rocsafe_dbn.survey.replan import (
    ReplanError,
    charge_at,
    read_done_csv,
    read_plan_document,
    replan,
)
from rocsafe_dbn.survey.routing import Backend

ROOT = Path(__file__).resolve().parents[2]
REGION = ROOT / "experiments" / "survey" / "regions" / "rectangle.geojson"
SPEED, SAMPLE, RECHARGE = 5.0, 2.0, 600.0  # the drone keys' defaults
CLIMB, DESCENT, ALTITUDE = 2.5, 1.5, 40.0
LOST = 1
# The planner's ratio to its bound on the source's instances is 1.009 to 1.222 at 10 s
# (experiments/survey/RESULTS.md); a re-plan gets 4 s on a shared machine.
USUAL_RATIO = 1.3


def _geodesic(a, b) -> float:
    """Metres between two (lon, lat) points along the ellipsoid."""
    return GEOD.inv(a[0], a[1], b[0], b[1])[2]


def _replay(path: Path) -> float:
    """Seconds to fly a WPL mission from its own items: climb at CLIMB, geodesic legs at the
    mission's speed, holds, the return to launch and the descent at DESCENT."""
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    points = [loader.wp(i) for i in range(loader.count())]
    home = (points[0].y, points[0].x)
    here, alt, speed, t = home, 0.0, None, 0.0
    for p in points[1:]:
        if p.command == 22:
            t += (p.z - alt) / CLIMB
            alt = p.z
        elif p.command == 178:
            speed = p.param2
        elif p.command == 16:
            t += _geodesic(here, (p.y, p.x)) / speed + p.param1
            here = (p.y, p.x)
        elif p.command == 20:
            t += _geodesic(here, home) / speed + alt / DESCENT
            here, alt = home, 0.0
    assert alt == 0.0
    return t


def _qgc_waypoints(path: Path) -> list[tuple[float, float]]:
    items = json.loads(path.read_text())["mission"]["items"]
    return [(it["params"][5], it["params"][4]) for it in items if it["command"] == 16]


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The first plan, its points, and a done CSV with the first half of every route (the
    first done waypoint given by lat/lon instead of its index)."""
    folder = tmp_path_factory.mktemp("replan")
    (folder / "drones.toml").write_text(DRONES)
    assert main(["grid", str(REGION), "--spacing", "23", "25", "-o", str(folder / "points.geojson")]) == 0
    plan_path = folder / "plan.json"
    with open(plan_path, "w") as out:
        code = subprocess.run(
            [sys.executable, "-m", "rocsafe_dbn.cli.main", "plan", str(folder / "points.geojson"),
             "--drone-config", str(folder / "drones.toml"), "--altitude", str(ALTITUDE),
             "--time-limit", "4", "--json", "--no-progress"],
            stdout=out, env=_env(), check=False,
        ).returncode
    assert code == 0
    plan = json.loads(plan_path.read_text())
    lonlat = [f["geometry"]["coordinates"] for f in json.loads((folder / "points.geojson").read_text())["features"]]
    done = [w for r in plan["routes"] for w in r["waypoints"][: len(r["waypoints"]) // 2]]
    lines = ["waypoint,lat,lon,time"]
    first = done[0]
    lines.append(f",{lonlat[first][1] + 2e-5},{lonlat[first][0]},12:00:01")  # about 2 m north
    lines += [f"{w},,," for w in done[1:]]
    (folder / "done.csv").write_text("\n".join(lines) + "\n")
    return folder, plan, lonlat, done


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.fixture(scope="module")
def replanned(flown):
    folder, _, _, _ = flown
    result = subprocess.run(
        [sys.executable, "-m", "rocsafe_dbn.cli.main", "replan", str(folder / "plan.json"),
         "--points", str(folder / "points.geojson"), "--drone-config", str(folder / "drones.toml"),
         "--altitude", str(ALTITUDE), "--done", str(folder / "done.csv"), "--lost", str(LOST),
         "--time-limit", "4", "--no-progress", "-o", str(folder / "new.json"),
         "--qgc", str(folder / "qgc"), "--wpl", str(folder / "wpl")],
        capture_output=True, text=True, env=_env(), check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "longest route" in result.stdout
    return json.loads((folder / "new.json").read_text())


def test_every_unvisited_waypoint_once_none_done_no_lost_drone(flown, replanned):
    _, _, lonlat, done = flown
    n = len(lonlat)
    visits = collections.Counter(w for r in replanned["routes"] for w in r["waypoints"])
    assert set(visits) == set(range(n)) - set(done)
    assert set(visits.values()) == {1}
    assert not set(visits) & set(done)
    assert sorted(replanned["replan"]["done"]) == sorted(done)
    assert replanned["replan"]["lost"] == [LOST]
    assert LOST not in {r["drone"] for r in replanned["routes"]}
    assert [s["drone"] for s in replanned["replan"]["drones"]] == [0, 2]
    # Sorties list the same waypoints as the route.
    for r in replanned["routes"]:
        assert [w for s in r["sorties"] for w in s] == r["waypoints"]


def test_charges_and_flights_home_from_the_plan(flown, replanned):
    """Each drone left is over its last done waypoint with the charge the plan leaves it
    there, and flies home: recomputed here along the ellipsoid."""
    _, plan, lonlat, done = flown
    depot = lonlat[0]  # the shared depot is waypoint 0 by default
    for state in replanned["replan"]["drones"]:
        k = state["drone"]
        route = plan["routes"][k]
        last = [w for w in route["waypoints"] if w in set(done)][-1]
        assert state["at"] == pytest.approx([lonlat[last][1], lonlat[last][0]], abs=1e-9)
        assert state["charge_from"] == "plan"
        # The sortie holding it starts with the initial charge if the first sortie fits it
        # (no recharge first), else full.
        times = route["sortie_times_s"]
        first_fits = times[0] <= (CHARGE0[k] - RESERVE) * FLIGHT[k]
        j = next(i for i, s in enumerate(route["sorties"]) if last in s)
        start = CHARGE0[k] if j == 0 and first_fits else 1.0
        sortie = route["sorties"][j]
        path = [depot] + [lonlat[w] for w in sortie[: sortie.index(last) + 1]]
        flown_s = (ALTITUDE / CLIMB + sum(_geodesic(a, b) for a, b in itertools.pairwise(path)) / SPEED
                   + (sortie.index(last) + 1) * SAMPLE)
        charge = start - flown_s / FLIGHT[k]
        assert state["charge"] == pytest.approx(charge, abs=1e-5)
        home = _geodesic(lonlat[last], depot) / SPEED + ALTITUDE / DESCENT
        assert state["home_s"] == pytest.approx(home, abs=2e-3)
        assert state["charge_at_depot"] == pytest.approx(charge - home / FLIGHT[k], abs=1e-5)
        assert state["charge_at_depot"] >= RESERVE


def test_new_sorties_respect_the_batteries(flown, replanned):
    folder, _, lonlat, _ = flown
    for route, state in zip(replanned["routes"], replanned["replan"]["drones"]):
        k = route["drone"]
        files = sorted((folder / "wpl").glob(f"drone{k}*.waypoints"))
        assert len(files) == len(route["sorties"])
        times = []
        for j, sortie in enumerate(route["sorties"]):
            stem = f"drone{k}" if len(route["sorties"]) == 1 else f"drone{k}_sortie{j}"
            # The mission flies the sortie's waypoints in order.
            got = _qgc_waypoints(folder / "qgc" / f"{stem}.plan")
            want = [tuple(lonlat[w]) for w in sortie]
            assert len(got) == len(want)  # pytest.approx takes no nested sequences: compare flat
            np.testing.assert_allclose(np.reshape(got, -1), np.reshape(want, -1), rtol=0, atol=1e-12)
            times.append(_replay(folder / "wpl" / f"{stem}.waypoints"))
        np.testing.assert_allclose(route["sortie_times_s"], times, rtol=0, atol=2e-3)
        usable0 = (state["charge_at_depot"] - RESERVE) * FLIGHT[k]
        first_fits = bool(times) and times[0] <= usable0 + 1e-6
        assert route["recharges"] == max(0, len(times) - 1) + (0 if first_fits or not times else 1)
        assert all(t <= (1 - RESERVE) * FLIGHT[k] + 1e-6 for t in times)
        # Time from now: the flight home, the sorties and the recharges.
        assert route["time_s"] == pytest.approx(state["home_s"] + sum(times) + RECHARGE * route["recharges"], abs=1e-2)


def test_longest_route_within_the_usual_ratio_to_its_bound(flown, replanned):
    longest = max(r["time_s"] for r in replanned["routes"])
    assert replanned["longest_time_s"] == pytest.approx(longest, abs=1e-3)
    bound = replanned["lower_bound_time_s"]
    # Every drone left is at its depot only after its flight home: the bound sees that.
    assert bound >= max(s["home_s"] for s in replanned["replan"]["drones"]) - 1e-3
    assert bound <= longest + 1e-6
    assert longest / bound <= USUAL_RATIO


def test_a_replan_replans_again(flown, replanned, capsys):
    """The new plan reads as a plan: losing drone 0 as well leaves drone 2 every waypoint
    not done, on the ground at its depot with the charge it landed with."""
    folder, _, lonlat, done = flown
    (folder / "new_saved.json").write_text(json.dumps(replanned))
    capsys.readouterr()
    code = main(["replan", str(folder / "new_saved.json"), "--points", str(folder / "points.geojson"),
                 "--drone-config", str(folder / "drones.toml"), "--altitude", str(ALTITUDE),
                 "--lost", "0", "--method", "nearest", "--json"])
    assert code == 0
    again = json.loads(capsys.readouterr().out)
    assert [r["drone"] for r in again["routes"]] == [2]
    assert sorted(again["routes"][0]["waypoints"]) == sorted(set(range(len(lonlat))) - set(done))
    assert again["replan"]["lost"] == [0, 1]
    state = again["replan"]["drones"][0]
    assert state["at"] is None and state["home_s"] == 0
    assert state["charge"] == pytest.approx(replanned["replan"]["drones"][1]["charge_at_depot"], abs=1e-6)


# --- the library on small instances worked by hand ----------------------------------------


def _line(n: int = 4) -> SurveyProblem:
    # Waypoints 10, 20, ... m east of the depot; no climb (altitude 0), speed 5, sample 2.
    xy = np.c_[10.0 * np.arange(1, n + 1), np.zeros(n)]
    return SurveyProblem(xy, (0.0, 0.0), (DroneSpec(altitude_m=0.0, flight_time_s=100.0),) * 2)


def test_charge_at_a_waypoint_by_hand():
    problem = _line()
    # Sortie [0, 1]: 10 m + 10 m out at 5 m/s and two 2 s samples = 8 s of 100 s: 0.92 left.
    assert charge_at(problem, 0, [[0, 1], [2]], 1) == pytest.approx(1 - 8 / 100)
    # The second sortie starts full after a recharge: 30 m at 5 m/s + 2 s = 8 s.
    assert charge_at(problem, 0, [[0, 1], [2]], 2) == pytest.approx(1 - 8 / 100)
    with pytest.raises(ValueError, match="waypoint 3 is not on drone 0's route"):
        charge_at(problem, 0, [[0, 1], [2]], 3)


def test_ready_times_enter_route_times_and_the_bound():
    # One waypoint 50 m out (3-4-5 x 10): a sortie is 100 m / 5 m/s + 2 s = 22 s of air.
    # Drone 0 is ready after 10 s, drone 1 after 30 s. Drone 0 flying it: 10 + 22 = 32 s,
    # drone 1 idle at 30 s; drone 1 flying it: 30 + 22 = 52 s. Optimum 32 s, and the
    # farthest-waypoint bound min_k (z_k + t_k) = 32 s proves it.
    drones = (DroneSpec(altitude_m=0.0),) * 2
    problem = SurveyProblem([[30.0, 40.0]], (0.0, 0.0), drones, ready_s=[10.0, 30.0])
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=1.0)
    assert plan.longest_time_s == pytest.approx(32.0)
    assert plan.lower_bound_time_s == pytest.approx(32.0)
    assert [len(r.waypoints) for r in plan.routes] == [1, 0]
    assert plan.routes[1].time_s == pytest.approx(30.0)
    with pytest.raises(ValueError, match="OR-Tools"):
        plan_routes(problem, backend=Backend.ORTOOLS)
    with pytest.raises(ValueError, match="ready_s"):
        SurveyProblem([[30.0, 40.0]], (0.0, 0.0), drones, ready_s=[10.0])


@pytest.mark.parametrize("seed", range(6))  # the first 6 recharge instances of the generator
def test_ready_times_against_the_brute_force_optimum(seed):
    """With random ready times (drones flying home first) the bound stays below the exact
    optimum (brute force, ``reference_routes.optimum`` with the times added to every drone's
    table) and the plan above it, within 2 %."""
    from reference_routes import drone_tuples, optimum, recharge_instance

    xy, depot, specs = recharge_instance(seed)
    ready = np.random.default_rng(100 + seed).uniform(0, 150, size=len(specs))
    problem = SurveyProblem(xy, depot, specs, ready_s=ready)
    best = optimum(xy, [depot] * len(specs), drone_tuples(specs), ready=ready.tolist())
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=4.0, seed=0)
    assert sorted(np.concatenate([r.waypoints for r in plan.routes]).tolist()) == list(range(problem.n))
    assert all(r.battery_ok for r in plan.routes)
    assert plan.lower_bound_time_s <= best + 1e-6
    assert best <= plan.longest_time_s + 1e-6  # equal to rounding when the plan is optimal
    assert plan.lower_bound_time_s >= ready.max() - 1e-9
    assert plan.longest_time_s <= 1.02 * best


def test_replan_in_the_library_by_hand():
    problem = _line()
    routes = [[[0, 1]], [[2, 3]]]
    # Drone 0 did waypoint 0 and is lost; drone 1 did waypoint 2 (its first): it is 30 m out
    # with 1 - (30 / 5 + 2) / 100 = 0.92, flies home in 6 s (0.86 left) and must do 1 and 3.
    result = replan(problem, routes, done=[0, 2], lost=[0], method=Method.NEAREST)
    (state,) = result.states
    assert state.drone == 1 and state.at == (30.0, 0.0)
    assert state.charge == pytest.approx(0.92) and state.home_s == pytest.approx(6.0)
    assert state.charge_at_depot == pytest.approx(0.86)
    (route,) = result.plan.routes
    assert route.drone == 1 and sorted(route.waypoints.tolist()) == [1, 3]
    # Waypoints 20 and 40 m out in one sortie: 80 m / 5 + 2 * 2 = 20 s of air, 0.86 - 0.2
    # left (above the reserve): no recharge; 6 + 20 = 26 s from now.
    assert route.recharges == 0 and route.time_s == pytest.approx(26.0)
    assert result.to_dict()["replan"]["drones"][0]["at"] == [30.0, 0.0]


def test_given_positions_and_charges():
    problem = _line()
    result = replan(problem, [[[0, 1]], [[2, 3]]], done=[0], at=[None, (0.0, 15.0)], charge=[0.5, 0.9],
                    method=Method.NEAREST)
    ground, air = result.states
    assert ground.at is None and ground.home_s == 0 and ground.charge_at_depot == 0.5
    # 15 m from the depot at 5 m/s, no descent (altitude 0): 3 s of 100 s.
    assert air.home_s == pytest.approx(3.0) and air.charge_at_depot == pytest.approx(0.87)
    assert {s.charge_from for s in result.states} == {"given"}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lost": [0, 1]}, "every drone is lost"),
        ({"lost": [2]}, "lost drone 2: no such drone; the plan has drones 0 to 1"),
        ({"done": [4]}, "done waypoint 4 is not in the plan"),
        ({"done": [0, 1, 2, 3]}, "nothing is left to re-plan"),
        ({"at": [None]}, r"one position \(--at\) per drone left \(2: drones 0, 1\), got 1"),
        ({"lost": [1], "charge": [0.5, 0.5]}, "one charge per drone left"),
        ({"charge": [0.5, 1.5]}, r"charge of drone 1 must be a fraction in \[0, 1\]"),
        # 40 m out: 8 s home of 100 s leaves 0.02, under the 5 % reserve.
        ({"at": [None, (40.0, 0.0)], "charge": [1.0, 0.1]}, "below the 5% reserve"),
    ],
)
def test_refusals(kwargs, message):
    with pytest.raises(ReplanError, match=message) as refused:
        replan(_line(), [[[0, 1]], [[2, 3]]], method=Method.NEAREST, **kwargs)
    # The input at fault is named: the first keyword given (for the low charge, the charge).
    assert refused.value.key == ("charge" if "charge" in kwargs else next(iter(kwargs)))


def test_a_plan_read_with_other_points_is_refused():
    problem = _line()
    plan = plan_routes(problem, Method.NEAREST).to_dict()
    moved = SurveyProblem(problem.xy * 1.5, problem.depot, problem.drones)
    with pytest.raises(ValueError, match="give the points file, drones and depot the plan was made with"):
        read_plan_document(plan, moved)
    with pytest.raises(ValueError, match="routes.0.drone: 5 is not a drone"):
        read_plan_document({"routes": [{"drone": 5, "sorties": []}]}, problem)
    with pytest.raises(ValueError, match="not a plan"):
        read_plan_document({"type": "FeatureCollection"}, problem)


def test_done_csv_rows_are_matched_or_refused_by_line(flown, tmp_path):
    from rocsafe_dbn.survey.points_io import read_points_geojson

    folder, _, lonlat, _ = flown
    grid = read_points_geojson(folder / "points.geojson")
    path = tmp_path / "done.csv"
    path.write_text(f"lat,lon\n{lonlat[5][1]},{lonlat[5][0]}\n")
    assert read_done_csv(path, grid) == [5]
    # 0.001 degrees of latitude is about 111 m: no waypoint within half the 23 m spacing.
    path.write_text(f"lat,lon\n{lonlat[5][1]},{lonlat[5][0]}\n{lonlat[5][1] - 0.001},{lonlat[5][0]}\n")
    with pytest.raises(ValueError, match=r"line 3: .* m from the nearest waypoint"):
        read_done_csv(path, grid)
    path.write_text("# flown so far\nwaypoint\n\n3\n9999\n")
    with pytest.raises(ValueError, match=re.escape("line 5: waypoint 9999 is not in the plan")):
        read_done_csv(path, grid)
    path.write_text("drone,time\n1,2\n")
    with pytest.raises(ValueError, match="must name a waypoint column, or lat and lon"):
        read_done_csv(path, grid)


def test_cli_refusals_name_the_problem(flown, capsys):
    folder, _, _, _ = flown
    base = ["replan", str(folder / "plan.json"), "--points", str(folder / "points.geojson"),
            "--drone-config", str(folder / "drones.toml"), "--altitude", str(ALTITUDE), "--method", "nearest"]
    cases = [
        (["--lost", "0,1,2"], "every drone is lost"),
        (["--lost", "7"], "lost drone 7: no such drone"),
        (["--lost", "1", "--at", "depot"], r"one position \(--at\) per drone left \(2: drones 0, 2\), got 1"),
        (["--at", "53.28"] * 3, "--at must be LAT,LON"),
    ]
    for extra, message in cases:
        capsys.readouterr()
        assert main(base + extra) == 2
        assert re.search(message, capsys.readouterr().err), extra
    # The plan was timed at 40 m: read at the default 30 m its routes are as long (the
    # lengths are horizontal) but a wrong depot moves them.
    capsys.readouterr()
    assert main(base[:-2] + ["--depot", "53.2790,-9.0640"]) == 2
    assert "the plan was made with" in capsys.readouterr().err


def test_cli_refuses_a_missing_done_file_and_a_bad_position(flown, capsys, tmp_path):
    folder, _, _, _ = flown
    base = ["replan", str(folder / "plan.json"), "--points", str(folder / "points.geojson"),
            "--drone-config", str(folder / "drones.toml"), "--altitude", str(ALTITUDE), "--method", "nearest"]
    missing = tmp_path / "no-such.csv"
    cases = [
        (["--done", str(missing)], re.escape(f"--done {missing}: not a file")),
        (["--at", "north"] * 3, r"--at must be LAT,LON \(X,Y for planar points\) or depot, got 'north'"),
        (["-o", str(tmp_path / "nowhere" / "new.json")], "the folder .* does not exist"),
    ]
    for extra, message in cases:
        capsys.readouterr()
        assert main(base + extra) == 2
        assert re.search(message, capsys.readouterr().err), extra
