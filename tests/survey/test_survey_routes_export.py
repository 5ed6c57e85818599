"""Exports read back: GeoJSON, CSV, QGroundControl .plan; maps written; the plan CLI."""

import csv
import json

import numpy as np
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey.drones import DroneSpec, parse_drone_config
from rocsafe_dbn.survey.grid import waypoint_grid
from rocsafe_dbn.survey.points_io import write_points_geojson
from rocsafe_dbn.survey.polygon import SurveyPolygon
from rocsafe_dbn.survey.route_export import (
    depot_output_coordinates,
    routes_to_geojson,
    write_qgc_plans,
    write_routes_csv,
    write_wpl_files,
)
from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

# A 100 m x 60 m field near Galway, lon/lat.
RING = [(-9.0671, 53.2782), (-9.0656, 53.2782), (-9.0656, 53.27874), (-9.0671, 53.27874)]


@pytest.fixture(scope="module")
def wgs84():
    polygon = SurveyPolygon.from_lonlat(RING)
    grid = waypoint_grid(polygon, 23.0, 25.0)
    # Planned at the 25 m the missions below are written at.
    # 90 s (60 s before take-off and landing were timed): still several sorties.
    battery = DroneSpec(flight_time_s=90.0, recharge_time_s=60.0, altitude_m=25.0)
    problem = SurveyProblem(grid.xy, grid.xy[0], (battery, DroneSpec(altitude_m=25.0)))
    plan = plan_routes(problem, Method.NEAREST)
    return polygon, grid, problem, plan


def test_geojson_points_and_routes(wgs84):
    _, grid, problem, plan = wgs84
    doc = json.loads(json.dumps(routes_to_geojson(plan, problem, grid)))
    points = [f for f in doc["features"] if f["properties"]["role"] == "waypoint"]
    lines = [f for f in doc["features"] if f["properties"]["role"] == "route"]
    assert len(points) == grid.n_points and len(lines) == 2
    assert np.allclose([p["geometry"]["coordinates"] for p in points], grid.lonlat)
    lon, lat = lines[0]["geometry"]["coordinates"][0]
    assert -9.07 < lon < -9.06 and 53.27 < lat < 53.28  # lon/lat order
    for line, route in zip(lines, plan.routes):
        # depot, waypoints of each sortie, depot between and after sorties
        assert len(line["geometry"]["coordinates"]) == len(route.waypoints) + len(route.sorties) + 1
    assert doc["longest_time_s"] == pytest.approx(plan.longest_time_s, abs=1e-3)


def test_csv_rows(wgs84, tmp_path):
    _, grid, problem, plan = wgs84
    write_routes_csv(tmp_path / "r.csv", plan, problem, grid)
    rows = list(csv.DictReader(open(tmp_path / "r.csv")))
    visited = [int(r["waypoint"]) for r in rows if r["kind"] == "waypoint"]
    assert sorted(visited) == list(range(grid.n_points))
    assert sum(r["kind"] == "depot" for r in rows) == 2 * sum(len(r.sorties) for r in plan.routes)


def _expected_items(problem, route, sortie, grid, altitude):
    """(command, frame, params) of each mission item, written out from the plan by hand:
    take-off at the depot, the planned ground speed, one waypoint per stop with the
    sample time as hold, return to launch."""
    spec = problem.drones[route.drone]
    lon0, lat0 = depot_output_coordinates(grid, problem, route.drone)
    items = [(22, 3, [0, 0, 0, 0, lat0, lon0, altitude]), (178, 2, [1, spec.speed_m_s, -1, 0, 0, 0, 0])]
    for lon, lat in grid.lonlat[sortie].tolist():
        items.append((16, 3, [spec.sample_time_s, 0, 0, 0, lat, lon, altitude]))
    items.append((20, 2, [0, 0, 0, 0, 0, 0, 0]))
    return items


def test_qgc_plans_follow_the_documented_file_format(wgs84, tmp_path):
    # QGroundControl's plan file format (docs: "Plan File Format"): a JSON object with
    # fileType "Plan", version 1, groundStation, mission, geoFence, rallyPoints; the mission
    # has version 2, firmwareType, vehicleType, cruiseSpeed, hoverSpeed,
    # plannedHomePosition [lat, lon, alt AMSL] and items; a SimpleItem has type,
    # autoContinue, command, doJumpId, frame and 7 params.
    _, grid, problem, plan = wgs84
    paths = write_qgc_plans(tmp_path / "qgc", plan, problem, grid, altitude_m=25.0, home_altitude_m=12.5)
    sorties = [(r, s) for r in plan.routes for s in r.sorties]
    assert len(paths) == len(sorties) and len(sorties) > len(plan.routes)  # the battery drone recharges
    for path, (route, sortie) in zip(paths, sorties):
        doc = json.loads(path.read_text())
        assert set(doc) == {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}
        assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
        mission = doc["mission"]
        assert {"version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
                "plannedHomePosition", "items"} <= set(mission)
        assert mission["version"] == 2
        lon0, lat0 = depot_output_coordinates(grid, problem, route.drone)
        assert mission["plannedHomePosition"] == [lat0, lon0, 12.5]
        assert mission["cruiseSpeed"] == problem.drones[route.drone].speed_m_s
        items = mission["items"]
        for number, item in enumerate(items, start=1):
            assert item["type"] == "SimpleItem" and item["autoContinue"] is True
            assert item["doJumpId"] == number and len(item["params"]) == 7
        got = [(it["command"], it["frame"], it["params"]) for it in items]
        expected = _expected_items(problem, route, sortie, grid, 25.0)
        assert [g[:2] for g in got] == [e[:2] for e in expected]
        np.testing.assert_allclose([g[2] for g in got], [e[2] for e in expected], rtol=0, atol=1e-9)


def test_wpl_files_load_in_pymavlink(wgs84, tmp_path):
    from pymavlink import mavwp

    _, grid, problem, plan = wgs84
    paths = write_wpl_files(tmp_path / "wpl", plan, problem, grid, altitude_m=25.0, home_altitude_m=12.5)
    sorties = [(r, s) for r in plan.routes for s in r.sorties]
    assert len(paths) == len(sorties)
    for path, (route, sortie) in zip(paths, sorties):
        text = path.read_text()
        assert text.startswith("QGC WPL 110\n")
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) == len(sortie) + 4  # home, take-off, speed, waypoints, return
        points = [loader.wp(i) for i in range(loader.count())]
        assert [p.seq for p in points] == list(range(len(points)))
        home = points[0]
        lon0, lat0 = depot_output_coordinates(grid, problem, route.drone)
        assert (home.frame, home.command, home.current) == (0, 16, 1)
        assert abs(home.x - lat0) <= 1e-7 and abs(home.y - lon0) <= 1e-7 and home.z == 12.5
        expected = _expected_items(problem, route, sortie, grid, 25.0)
        assert [(p.command, p.frame) for p in points[1:]] == [e[:2] for e in expected]
        assert all(p.current == 0 and p.autocontinue == 1 for p in points[1:])
        for p, (_, _, params) in zip(points[1:], expected):
            assert [p.param1, p.param2, p.param3, p.param4] == pytest.approx(params[:4], abs=1e-9)
            assert abs(p.x - params[4]) <= 1e-7 and abs(p.y - params[5]) <= 1e-7 and p.z == params[6]
        # The waypoints in order are the sortie's, at the plan's coordinates.
        stops = np.array([(p.y, p.x) for p in points if p.command == 16][1:])
        np.testing.assert_allclose(stops, grid.lonlat[sortie], rtol=0, atol=1e-7)


def test_maps_are_written(wgs84, tmp_path):
    from rocsafe_dbn.survey.maps import write_plan_html, write_plan_png

    polygon, grid, problem, plan = wgs84
    write_plan_png(tmp_path / "m.png", plan, problem, grid, polygon)
    write_plan_html(tmp_path / "m.html", plan, problem, grid, polygon)
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "leaflet" in (tmp_path / "m.html").read_text().lower()


def test_cli_plan_json_and_files(wgs84, tmp_path, capsys):
    _, grid, _, _ = wgs84
    write_points_geojson(grid, tmp_path / "pts.geojson")
    config = tmp_path / "drones.toml"
    config.write_text("[[drone]]\nspeed_m_s = 4.0\n\n[[drone]]\nflight_time_s = 150.0\nrecharge_time_s = 60\n")
    code = main([
        "plan", str(tmp_path / "pts.geojson"), "--drone-config", str(config), "--method", "nearest",
        "--json", "-o", str(tmp_path / "r.geojson"), "--qgc", str(tmp_path / "qgc"),
        "--wpl", str(tmp_path / "wpl"), "--home-altitude", "8",
        "--png", str(tmp_path / "p.png"), "--map", str(tmp_path / "p.html"),
        "--depot", f"{grid.lonlat[0][1]},{grid.lonlat[0][0]}",
    ])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert {"routes", "longest_time_s", "lower_bound_time_s"} <= set(out)
    assert sorted(w for r in out["routes"] for w in r["waypoints"]) == list(range(grid.n_points))
    assert out["longest_time_s"] == max(r["time_s"] for r in out["routes"])
    for name in ("r.geojson", "p.png", "p.html"):
        assert (tmp_path / name).exists()
    assert any((tmp_path / "qgc").glob("drone1*.plan"))
    assert sorted(p.stem for p in (tmp_path / "wpl").glob("*.waypoints")) == sorted(
        p.stem for p in (tmp_path / "qgc").glob("*.plan")
    )


def test_cli_solver_table(wgs84, tmp_path, capsys):
    _, grid, _, _ = wgs84
    write_points_geojson(grid, tmp_path / "pts.geojson")
    assert main(["plan", str(tmp_path / "pts.geojson"), "--drones", "2", "--time-limit", "1", "--no-progress"]) == 0
    assert "lower bound" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--drones", "0"], "--drones must be a positive integer"),
        (["--drones", "2", "--depot", "53.2"], "--depot must be two numbers"),
        (["--drones", "2", "--depot=-9.06,53.27"], "latitude first"),
        (["--drones", "2", "--time-limit", "-1"], "--time-limit must be a positive, finite number"),
        ([], "give --drones K"),
    ],
)
def test_cli_bad_input(wgs84, tmp_path, capsys, extra, message):
    _, grid, _, _ = wgs84
    write_points_geojson(grid, tmp_path / "pts.geojson")
    assert main(["plan", str(tmp_path / "pts.geojson"), *extra]) == 2
    assert message in capsys.readouterr().err


def test_drone_config_validation():
    (a, b) = parse_drone_config("[[drone]]\nspeed_m_s = 3\n[[drone]]\nflight_time_s = inf\n")
    assert a.speed_m_s == 3.0 and isinstance(a.speed_m_s, float) and not b.has_battery_limit
    for text, message in [
        ("[[drone]]\nspeed = 3", "unknown key 'speed'; allowed keys: speed_m_s"),
        ("[[drone]]\nspeed_m_s = -1", "speed_m_s must be positive"),
        ("[[drone]]\n[[drone]]\ninitial_charge = 1.5", "drone 1 ([[drone]] table 2): initial_charge must be a fraction in [0, 1], got 1.5"),
        ("[[drone]]\nsample_time_s = 'x'", "sample_time_s must be a number"),
        ("speed_m_s = 1", "unknown top-level key"),
        ("", "expected one or more [[drone]] tables"),
        ("[[drone]\n", "not valid TOML"),
    ]:
        with pytest.raises(ValueError) as error:
            parse_drone_config(text)
        assert message in str(error.value)
