"""``rocsafe-dbn live`` over a pipe: the scripted session line by line (a real subprocess),
bad lines, resuming a session file, lat/lon readings and one-item mission files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from live_script import ONE_DRONE, TWO_DRONES, config_toml, expected, saccadic_choices

ROOT = Path(__file__).resolve().parents[2]
REGION = ROOT / "experiments" / "survey" / "regions" / "rectangle.geojson"


def live(args: list[str], lines: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "rocsafe_dbn.cli.main", "live", *args],
                          input="".join(line + "\n" for line in lines), capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300, check=False)


def strict(text: str) -> dict:
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))


@pytest.mark.parametrize(("agents", "readings"), [(1, ONE_DRONE), (2, TWO_DRONES)])
def test_scripted_session_over_a_pipe(tmp_path, agents, readings):
    (tmp_path / "search.toml").write_text(config_toml(agents))
    lines = [f"{d} {c} {r} {t}" for d, c, r, t in readings]
    lines.insert(2, "0 seven 1")  # a bad line: reported, the session goes on
    lines.insert(4, "# a comment, skipped")
    done = live(["search.toml", "--start", ",".join(["0", "35"][:agents])], lines, tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() == ("rocsafe-dbn live: line 3: DRONE, CELL and READING must be "
                                   "integers, got '0 seven 1'")
    out = [strict(line) for line in done.stdout.splitlines()]
    assert len(out) == len(readings)
    for (drone, cell, _, _), got, want in zip(readings, out, expected(readings, agents)):
        assert {"p_present", "most_probable_cell", "decision", "next"} <= set(got)
        assert got["p_present"] == pytest.approx(want["p_present"], abs=1e-12)
        assert got["decision"] == want["decision"]
        assert got["most_probable_cell"] == want["most_probable_cell"]
        assert str(drone) in got["next"]
        for d, next_cell in got["next"].items():
            assert next_cell in saccadic_choices(want["belief"], got["positions"][int(d)])
    assert out[-1]["decision"] == "present" and out[-1]["found"] == [14]


def test_a_session_file_survives_a_restart(tmp_path):
    (tmp_path / "search.toml").write_text(config_toml(2))
    lines = [f"{d} {c} {r} {t}" for d, c, r, t in TWO_DRONES]
    whole = live(["search.toml", "--start", "0,35"], lines, tmp_path)
    first = live(["search.toml", "--start", "0,35", "--session", "s.json"], lines[:4], tmp_path)
    second = live(["search.toml", "--start", "0,35", "--session", "s.json"], lines[4:], tmp_path)
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    assert "resumed s.json (4 readings)" in second.stderr
    assert (first.stdout + second.stdout).splitlines() == whole.stdout.splitlines()
    saved = strict((tmp_path / "s.json").read_text())
    assert len(saved["log"]) == len(TWO_DRONES)
    assert saved["state"]["p_present"] == strict(whole.stdout.splitlines()[-1])["p_present"]


def test_lat_lon_readings_and_one_item_missions(tmp_path):
    from pymavlink import mavwp

    from rocsafe_dbn.survey.points_io import read_points_geojson

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    made = subprocess.run([sys.executable, "-m", "rocsafe_dbn.cli.main", "grid", str(REGION), "--spacing",
                           "23", "25", "-o", "points.geojson"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    assert made.returncode == 0, made.stderr
    points = read_points_geojson(tmp_path / "points.geojson")
    (tmp_path / "search.toml").write_text('[search]\nstrategy = ["saccadic"]\n')
    lon, lat = points.lonlat[5]
    lines = [json.dumps({"drone": 0, "lat": lat + 1e-6, "lon": lon, "reading": 1, "time_s": 1.0}),
             json.dumps({"drone": 0, "lat": lat + 1.0, "lon": lon, "reading": 1}),  # far outside
             json.dumps({"drone": 0, "cell": 5, "reading": 1, "time_s": 2.0})]
    done = live(["search.toml", "--points", "points.geojson", "--missions", "missions"], lines, tmp_path)
    assert done.returncode == 0, done.stderr
    assert "line 2: " in done.stderr and "outside the surveyed area" in done.stderr
    out = [strict(line) for line in done.stdout.splitlines()]
    assert [o["positions"] for o in out] == [[5], [5]]
    # Two ones at cell 5 make it the most probable cell; saccadic re-reads it.
    assert out[-1]["next"] == {"0": 5}
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "missions" / "drone0.waypoints")) == 2  # home and the waypoint
    waypoint = loader.wp(1)
    assert waypoint.command == 16 and waypoint.z == 30.0
    assert abs(waypoint.x - lat) <= 1e-7 and abs(waypoint.y - lon) <= 1e-7


def test_qgc_mission_of_the_next_cell(tmp_path):
    from rocsafe_dbn.live import CellPlaces, LiveSearch
    from rocsafe_dbn.simulation import build_scenario
    from rocsafe_dbn.spec import ExperimentSpec
    from rocsafe_dbn.survey.grid import waypoint_grid
    from rocsafe_dbn.survey.polygon import read_polygon_geojson

    points = waypoint_grid(read_polygon_geojson(REGION), 23.0, 25.0)
    scenario = build_scenario(ExperimentSpec.from_dict(
        {"grid": {"cells": points.cells.tolist()}, "search": {"strategy": ["sweep"]}}))
    session = LiveSearch.from_scenario(scenario)
    places = CellPlaces(points, session.grid)
    session.observe(0, 0, 0, 1.0)
    path = session.next_mission(0, tmp_path / "next.plan", places, "qgc", altitude_m=25.0)
    plan = json.loads(path.read_text())
    items = plan["mission"]["items"]
    assert [it["command"] for it in items] == [16]  # one NAV_WAYPOINT, nothing else
    lon, lat = points.lonlat[session.next_cell(0)]
    assert items[0]["params"][4:] == [lat, lon, 25.0]


@pytest.mark.parametrize(("args", "message"), [
    (["--start", "0"], "--start 0: 1 cell(s) for a team of 2 drones"),
    (["--start", "0,99"], "--start 0,99: cell 99 is outside the grid's 36 cells (0..35)"),
    (["--start", "0,35", "--session", "nowhere/s.json"],
     "--session nowhere/s.json: the folder 'nowhere' does not exist"),
])
def test_bad_options_are_refused_before_any_reading(tmp_path, args, message):
    (tmp_path / "search.toml").write_text(config_toml(2))  # a 6 x 6 grid: cells 0..35
    done = live(["search.toml", *args], ["0 0 0 1.0"], tmp_path)
    assert done.returncode != 0 and done.stdout == ""
    assert message in done.stderr
