"""``rocsafe-dbn grid`` through the real entry point ``rocsafe_dbn.cli.main.main``."""

import json
from pathlib import Path

import numpy as np
import pytest

from rocsafe_dbn.cli import main as cli_main
from rocsafe_dbn.survey.grid import waypoint_grid
from rocsafe_dbn.survey.points_io import read_points_geojson
from rocsafe_dbn.survey.polygon import read_polygon_geojson

REGIONS = Path(__file__).resolve().parents[2] / "experiments" / "survey" / "regions"
REGISTERED = list(cli_main.SUBCOMMAND_MODULES)  # before the fixture narrows it


@pytest.fixture(autouse=True)
def only_the_grid_subcommand(monkeypatch):
    # Other subcommands import heavier dependencies and are tested on their own.
    monkeypatch.setattr(cli_main, "SUBCOMMAND_MODULES", ["rocsafe_dbn.cli.grid"])


def test_grid_is_registered():
    assert "rocsafe_dbn.cli.grid" in REGISTERED


def test_summary_only_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = cli_main.main(["grid", str(REGIONS / "rectangle.geojson"), "--spacing", "23", "25"])
    out = capsys.readouterr().out
    assert code == 0
    # 160 points: the brute-force count of the grid tests.
    assert out.startswith("160 points on a 11 x 17 lattice (rows x cols; spacing 23 m north-south")
    assert "bbox of the points: lat 53.27" in out
    assert list(tmp_path.iterdir()) == []


def test_outputs_match_the_python_api(tmp_path, capsys):
    points, table = tmp_path / "points.geojson", tmp_path / "points.csv"
    code = cli_main.main(
        [
            "grid",
            str(REGIONS / "hexagon.geojson"),
            "--spacing",
            "32",
            "38",
            "-o",
            str(points),
            "--csv",
            str(table),
        ]
    )
    assert code == 0 and f"wrote {points}" in capsys.readouterr().out
    expected = waypoint_grid(read_polygon_geojson(REGIONS / "hexagon.geojson"), 32, 38)
    back = read_points_geojson(points)
    np.testing.assert_array_equal(back.cells, expected.cells)
    np.testing.assert_array_equal(back.lonlat, expected.lonlat)
    lines = table.read_text().splitlines()
    assert lines[0] == "index,row,col,lat,lon" and len(lines) == 1 + expected.n_points == 159


def test_planar_files(tmp_path, capsys):
    # The 100 m x 50 m rectangle at 10 m: 66 points on 6 x 11 (see the grid tests).
    polygon = tmp_path / "rect.geojson"
    polygon.write_text(
        json.dumps(
            {"type": "Polygon", "coordinates": [[[0, 0], [100, 0], [100, 50], [0, 50], [0, 0]]]}
        )
    )
    code = cli_main.main(
        [
            "grid",
            str(polygon),
            "--spacing",
            "10",
            "10",
            "--planar",
            "-o",
            str(tmp_path / "p.geojson"),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("66 points on a 6 x 11 lattice")
    assert "x 0..100, y 0..50" in out
    assert read_points_geojson(tmp_path / "p.geojson").crs.value == "planar"


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--spacing", "0", "25"], "--spacing DY must be a positive number of metres, got 0.0"),
        (["--spacing", "23", "-5"], "--spacing DX must be a positive number of metres, got -5.0"),
        (["--spacing", "1e-3", "1e-3", "--max-points", "1000"], "more than max_points=1000"),
    ],
)
def test_bad_arguments_give_one_clear_line(extra, message, capsys):
    code = cli_main.main(["grid", str(REGIONS / "triangle.geojson"), *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("rocsafe-dbn grid: error: ") and message in err
    assert err.count("\n") == 1


def test_bad_files_give_one_clear_line(tmp_path, capsys):
    assert cli_main.main(["grid", str(tmp_path / "none.geojson"), "--spacing", "1", "1"]) == 2
    assert "No such file" in capsys.readouterr().err
    bowtie = tmp_path / "bowtie.geojson"
    bowtie.write_text(
        json.dumps(
            {
                "type": "Polygon",
                "coordinates": [[[0, 0], [0.001, 0.001], [0.001, 0], [0, 0.001], [0, 0]]],
            }
        )
    )
    assert cli_main.main(["grid", str(bowtie), "--spacing", "10", "10"]) == 2
    assert "polygon is not valid: Self-intersection" in capsys.readouterr().err
    # Planar metres read as lon/lat: the error says so.
    metres = tmp_path / "metres.geojson"
    metres.write_text(
        json.dumps({"type": "Polygon", "coordinates": [[[0, 0], [100, 0], [100, 500], [0, 0]]]})
    )
    assert cli_main.main(["grid", str(metres), "--spacing", "10", "10"]) == 2
    err = capsys.readouterr().err
    assert "latitude 500.0, outside [-90, 90]" in err and "planar" in err


def test_tolerance_flag(capsys):
    # The hexagon's western edge is a meridian: a 1 micrometre tolerance keeps only 150
    # of its 158 points (part of the first column), the default all of them.
    path = str(REGIONS / "hexagon.geojson")
    assert cli_main.main(["grid", path, "--spacing", "32", "38", "--tolerance", "1e-6"]) == 0
    assert capsys.readouterr().out.startswith("150 points")
    assert cli_main.main(["grid", path, "--spacing", "32", "38"]) == 0
    assert capsys.readouterr().out.startswith("158 points")
    assert cli_main.main(["grid", path, "--spacing", "32", "38", "--tolerance", "-1"]) == 2
    assert "--tolerance must be a positive number of metres, got -1.0" in capsys.readouterr().err
