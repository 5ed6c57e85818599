"""Command-line behaviour of ``rocsafe-dbn plan`` found by trying it as a new user would."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rocsafe_dbn.cli import main as cli_main
from rocsafe_dbn.survey.grid import waypoint_grid
from rocsafe_dbn.survey.points_io import write_points_geojson
from rocsafe_dbn.survey.polygon import SurveyPolygon


@pytest.fixture()
def sydney_points(tmp_path: Path) -> Path:
    # A 100 m x 100 m square by Sydney: southern latitudes, eastern longitudes.
    polygon = SurveyPolygon.from_latlon(
        [(-33.8600, 151.2100), (-33.8591, 151.2100), (-33.8591, 151.2111), (-33.8600, 151.2111)]
    )
    path = tmp_path / "points.geojson"
    write_points_geojson(waypoint_grid(polygon, 25, 25), path)
    return path


def test_a_southern_depot_is_accepted_without_an_equals_sign(sydney_points, tmp_path, capsys):
    out = tmp_path / "routes.geojson"
    code = cli_main.main(
        ["plan", str(sydney_points), "--drones", "2", "--method", "nearest",
         "--depot", "-33.8601,151.2099", "-o", str(out), "--no-progress"]
    )
    assert code == 0, capsys.readouterr().err
    depots = [f for f in json.loads(out.read_text())["features"] if f["properties"]["role"] == "depot"]
    assert depots[0]["geometry"]["coordinates"] == pytest.approx([151.2099, -33.8601], abs=1e-9)


def test_a_western_planar_depot_is_accepted(tmp_path, capsys):
    path = tmp_path / "points.geojson"
    write_points_geojson(waypoint_grid(SurveyPolygon.planar([(0, 0), (40, 0), (40, 40), (0, 40)]), 20, 20), path)
    code = cli_main.main(["plan", str(path), "--drones", "1", "--method", "nearest", "--depot", "-20,-15", "--json"])
    assert code == 0
    route = json.loads(capsys.readouterr().out)["routes"][0]
    # Depot (-20, -15); its nearest waypoint is (0, 0), 25 m away (3-4-5 triangle x 5).
    assert route["waypoints"][0] == 0


def test_help_says_negative_depots_need_no_quoting(capsys):
    with pytest.raises(SystemExit):
        cli_main.main(["plan", "--help"])
    assert "--depot -33.86,151.21" in " ".join(capsys.readouterr().out.split())


def test_piping_into_a_closed_reader_prints_no_traceback(sydney_points):
    # The reader closes its end before the command writes anything (as `| head -0` would).
    process = subprocess.Popen(
        [sys.executable, "-m", "rocsafe_dbn.cli.main", "plan", str(sydney_points), "--drones", "2",
         "--method", "nearest", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert process.stdout is not None
    process.stdout.close()
    _, err = process.communicate(timeout=120)
    assert b"Traceback" not in err and b"BrokenPipeError" not in err, err.decode()
    assert process.returncode == 141


def test_sortie_backend_from_the_command_line(sydney_points, tmp_path, capsys):
    config = tmp_path / "drones.toml"
    # Flown at 5 m: the default 30 m climb and landing (40 s) would leave too little of 80 s.
    config.write_text("[[drone]]\nflight_time_s = 80.0\nrecharge_time_s = 30.0\naltitude_m = 5.0\n\n"
                      "[[drone]]\nflight_time_s = 80.0\naltitude_m = 5.0\n")
    code = cli_main.main(
        ["plan", str(sydney_points), "--drone-config", str(config), "--backend", "sorties",
         "--time-limit", "2", "--json", "--wpl", str(tmp_path / "wpl")]
    )
    assert code == 0, capsys.readouterr().err
    out = json.loads(capsys.readouterr().out)
    assert sorted(w for r in out["routes"] for w in r["waypoints"]) == list(range(20))  # 4 x 5
    assert out["longest_time_s"] >= out["lower_bound_time_s"]
    files = sorted(p.name for p in (tmp_path / "wpl").glob("*.waypoints"))
    assert len(files) == sum(len(r["sorties"]) for r in out["routes"])


def test_pyvrp_with_batteries_points_to_the_sortie_search(sydney_points, tmp_path, capsys):
    config = tmp_path / "drones.toml"
    config.write_text("[[drone]]\nflight_time_s = 80.0\n")
    assert cli_main.main(["plan", str(sydney_points), "--drone-config", str(config), "--backend", "pyvrp"]) == 2
    assert "use Backend.SORTIES" in capsys.readouterr().err
