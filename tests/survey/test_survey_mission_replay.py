"""Take-off, climb, descent and landing in every sortie: checked by flying the exported
missions again from their own items (QGC ``.plan`` read as JSON, WPL files with pymavlink),
independently of the planner's geometry (geodesic legs with pyproj's ``Geod``)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod
from reference_routes import drone_tuples, optimum, recharge_instance

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey import DroneSpec, Method, SurveyProblem, plan_routes
from rocsafe_dbn.survey.routing.bounds import lower_bound
from rocsafe_dbn.survey.routing.plan import evaluate_route

REGION = Path(__file__).resolve().parents[2] / "experiments" / "survey" / "regions" / "rectangle.geojson"
RESERVE = 0.05
GEOD = Geod(ellps="WGS84")
# The source's battery case (three drones, 17.5 %, 33.3 % and full), with vertical rates
# other than the defaults so that the test sees them used.
DRONES = """
[[drone]]
flight_time_s = 1200.0
initial_charge = 0.175
climb_rate_m_s = 2.5
descent_rate_m_s = 1.5

[[drone]]
flight_time_s = 1200.0
initial_charge = 0.333
climb_rate_m_s = 2.5
descent_rate_m_s = 1.5

[[drone]]
flight_time_s = 2400.0
climb_rate_m_s = 2.5
descent_rate_m_s = 1.5
"""
FLIGHT = [1200.0, 1200.0, 2400.0]
CHARGE0 = [0.175, 0.333, 1.0]
CLIMB, DESCENT, ALTITUDE = 2.5, 1.5, 40.0


def _replay(home: tuple[float, float, float], items: list[tuple[int, list[float]]]) -> float:
    """Seconds to fly ``items`` (MAVLink command, 7 params) from the ground at ``home``
    (lat, lon, alt): vertical legs at the climb and descent rates, horizontal legs along the
    geodesic at the mission's speed, holds at the waypoints, the return to launch and the
    landing at the end."""
    lat, lon, alt = home[0], home[1], 0.0
    speed = None
    t = 0.0
    for command, p in items:
        if command == 22:  # take-off: climb on the spot
            assert (p[4], p[5]) == pytest.approx((home[0], home[1]), abs=1e-9)
            t += (p[6] - alt) / CLIMB
            alt = p[6]
        elif command == 178:  # ground speed
            assert p[0] == 1
            speed = p[1]
        elif command == 16:
            _, _, dist = GEOD.inv(lon, lat, p[5], p[4])
            assert speed is not None
            t += dist / speed + p[0]  # fly there, hold (param 1)
            t += (p[6] - alt) / CLIMB if p[6] > alt else (alt - p[6]) / DESCENT
            lat, lon, alt = p[4], p[5], p[6]
        elif command == 20:  # back home at altitude, then down
            _, _, dist = GEOD.inv(lon, lat, home[1], home[0])
            t += dist / speed + alt / DESCENT
            lat, lon, alt = home[0], home[1], 0.0
        else:
            raise AssertionError(f"unexpected command {command}")
    assert alt == 0.0  # the mission ends on the ground
    return t


def _qgc(path) -> float:
    mission = json.loads(path.read_text())["mission"]
    home = mission["plannedHomePosition"]
    return _replay(tuple(home), [(it["command"], it["params"]) for it in mission["items"]])


def _wpl(path) -> float:
    from pymavlink import mavwp

    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    points = [loader.wp(i) for i in range(loader.count())]
    home = (points[0].x, points[0].y, points[0].z)
    items = [(p.command, [p.param1, p.param2, p.param3, p.param4, p.x, p.y, p.z]) for p in points[1:]]
    return _replay(home, items)


def _sortie_of(path) -> tuple[int, int]:
    match = re.fullmatch(r"drone(\d+)(?:_sortie(\d+))?", path.stem)
    assert match, path.name
    return int(match[1]), int(match[2] or 0)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    (folder / "drones.toml").write_text(DRONES)
    assert main(["grid", str(REGION), "--spacing", "23", "25",
                 "-o", str(folder / "points.geojson")]) == 0
    return folder


def test_replayed_missions_fit_the_battery_and_match_the_plan(exported, capsys):
    capsys.readouterr()
    folder = exported
    code = main([
        "plan", str(folder / "points.geojson"), "--drone-config", str(folder / "drones.toml"),
        "--time-limit", "4", "--altitude", str(ALTITUDE), "--json", "--no-progress",
        "--qgc", str(folder / "qgc"), "--wpl", str(folder / "wpl"),
    ])
    assert code == 0
    plan = json.loads(capsys.readouterr().out)
    replayed: dict[int, dict[int, float]] = {}
    for path in sorted((folder / "qgc").glob("*.plan")):
        k, j = _sortie_of(path)
        replayed.setdefault(k, {})[j] = _qgc(path)
        # The WPL file of the same sortie flies the same mission.
        assert _wpl(folder / "wpl" / f"{path.stem}.waypoints") == pytest.approx(replayed[k][j], abs=1e-6)
    for k, route in enumerate(plan["routes"]):
        times = [replayed[k][j] for j in range(len(route["sorties"]))]
        assert len(replayed.get(k, {})) == len(route["sorties"])
        # Reported sortie times are the missions' (rounded to the millisecond in the JSON).
        np.testing.assert_allclose(route["sortie_times_s"], times, rtol=0, atol=2e-3)
        # Each sortie must fit the charge it starts with: the initial charge if the first one
        # fits it (flown without a recharge), else full after a recharge.
        usable, usable0 = (1 - RESERVE) * FLIGHT[k], (CHARGE0[k] - RESERVE) * FLIGHT[k]
        first_fits = bool(times) and times[0] <= usable0 + 1e-6
        assert route["recharges"] == max(0, len(times) - 1) + (0 if first_fits or not times else 1)
        assert all(t <= usable + 1e-6 for t in times)
        # Route time: the sorties' air time plus 600 s per recharge.
        assert route["time_s"] == pytest.approx(sum(times) + 600.0 * route["recharges"], abs=5e-3)


def test_sortie_time_by_hand():
    # Depot (0, 0), waypoint (30, 40): 100 m out and back at 5 m/s = 20 s, 2 s hold,
    # 30 m / 3 m/s up = 10 s and 30 m / 1 m/s down = 30 s (the defaults): 62 s.
    problem = SurveyProblem(np.array([[30.0, 40.0]]), (0.0, 0.0), (DroneSpec(),))
    route = evaluate_route(problem, 0, [[0]])
    assert route.sortie_air_s == pytest.approx((62.0,))
    assert route.time_s == pytest.approx(62.0)
    # With 61 s usable (64.2 s of endurance less 5 %) the sortie does not fit.
    tight = SurveyProblem(problem.xy, (0.0, 0.0), (DroneSpec(flight_time_s=64.2),))
    assert not evaluate_route(tight, 0, [[0]]).battery_ok
    with pytest.raises(ValueError, match="take-off and landing"):
        lower_bound(tight)


@pytest.mark.parametrize("key, value", [("altitude_m", -1.0), ("climb_rate_m_s", 0.0),
                                        ("descent_rate_m_s", math.inf)])
def test_vertical_keys_are_checked(key, value):
    with pytest.raises(ValueError, match=key):
        DroneSpec(**{key: value})


@pytest.mark.parametrize("seed", range(3))
def test_small_instances_with_take_off_and_landing_against_the_optimum(seed):
    # The generator's instances at 10 m altitude (c = 10 / 3 + 10 / 1 s per sortie); the
    # optimum adds c to every sortie of the Held-Karp reference.
    xy, depot, specs = recharge_instance(seed)
    specs = tuple(DroneSpec(**{**{k: getattr(d, k) for k in (
        "speed_m_s", "sample_time_s", "flight_time_s", "initial_charge", "recharge_time_s")},
        "altitude_m": 10.0}) for d in specs)
    lift = 10.0 / 3.0 + 10.0
    problem = SurveyProblem(xy, depot, specs)
    best = optimum(xy, [depot] * len(specs), [(*t, lift) for t in drone_tuples(specs)])
    plan = plan_routes(problem, Method.SOLVER, time_limit_s=6.0, seed=0)
    assert all(r.battery_ok for r in plan.routes)
    assert plan.lower_bound_time_s <= best + 1e-6
    assert plan.longest_time_s >= best - 1e-6
    assert plan.longest_time_s <= 1.01 * best
