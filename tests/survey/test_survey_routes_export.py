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
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    routes_to_geojson,
    write_qgc_plans,
    write_routes_csv,
)
from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

# A 100 m x 60 m field near Galway, lon/lat.
RING = [(-9.0671, 53.2782), (-9.0656, 53.2782), (-9.0656, 53.27874), (-9.0671, 53.27874)]


@pytest.fixture(scope="module")
def wgs84():
    polygon = SurveyPolygon.from_lonlat(RING)
    grid = waypoint_grid(polygon, 23.0, 25.0)
    battery = DroneSpec(flight_time_s=150.0, recharge_time_s=60.0)
    problem = SurveyProblem(grid.xy, grid.xy[0], (battery, DroneSpec()))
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


def test_qgc_plans_parse_back(wgs84, tmp_path):
    _, grid, problem, plan = wgs84
    paths = write_qgc_plans(tmp_path / "qgc", plan, problem, grid, altitude_m=25.0)
    assert len(paths) == sum(len(r.sorties) for r in plan.routes)
    sorties = [(r, s) for r in plan.routes for s in r.sorties]
    for path, (route, sortie) in zip(paths, sorties):
        doc = json.loads(path.read_text())
        assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
        assert "geoFence" in doc and "rallyPoints" in doc
        mission = doc["mission"]
        items = mission["items"]
        assert len(items) == len(sortie) + 2
        commands = [it["command"] for it in items]
        assert commands == [MAV_CMD_NAV_TAKEOFF] + [MAV_CMD_NAV_WAYPOINT] * len(sortie) + [MAV_CMD_NAV_RETURN_TO_LAUNCH]
        assert all(it["type"] == "SimpleItem" for it in items)
        latlon = np.array([it["params"][4:6] for it in items[1:-1]])
        assert np.allclose(latlon, grid.lonlat[sortie][:, ::-1])  # params are lat, lon
        assert all(it["params"][6] == 25.0 for it in items[:-1])
        assert mission["plannedHomePosition"][:2] == pytest.approx(grid.lonlat[0][::-1].tolist())
        assert mission["cruiseSpeed"] == problem.drones[route.drone].speed_m_s
        assert {"vehicleType", "firmwareType", "hoverSpeed"} <= set(mission)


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
        (["--drones", "2", "--time-limit", "-1"], "--time-limit must be positive"),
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
        ("[[drone]]\n[[drone]]\ninitial_charge = 1.5", "drone 1: drone initial_charge must be a fraction in [0, 1], got 1.5"),
        ("[[drone]]\nsample_time_s = 'x'", "sample_time_s must be a number"),
        ("speed_m_s = 1", "unknown top-level key"),
        ("", "expected one or more [[drone]] tables"),
        ("[[drone]\n", "not valid TOML"),
    ]:
        with pytest.raises(ValueError) as error:
            parse_drone_config(text)
        assert message in str(error.value)
