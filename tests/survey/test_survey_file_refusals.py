"""Refusals of bad survey inputs name the file and the position or field that is wrong."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rocsafe_dbn.app.schemas import SceneBody
from rocsafe_dbn.app.work import InputError, measure_scene
from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey import polygon_from_geojson
from rocsafe_dbn.survey.polygon import SurveyPolygon

SQUARE = [[-9.067, 53.278], [-9.061, 53.278], [-9.061, 53.280], [-9.067, 53.280], [-9.067, 53.278]]


def _only_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_grid_on_a_deeply_nested_geojson_names_the_file(tmp_path, capsys):
    path = tmp_path / "deep.geojson"
    path.write_text("[" * 200_000 + "]" * 200_000)
    assert main(["grid", str(path), "--spacing", "20", "20"]) == 2
    line = _only_line(capsys.readouterr().err)
    assert str(path) in line and "nested too deeply" in line


def test_plan_on_a_row_index_of_10_to_the_30_names_the_file_and_the_field(tmp_path, capsys):
    polygon = tmp_path / "area.geojson"
    polygon.write_text(json.dumps({"type": "Polygon", "coordinates": [SQUARE]}))
    points = tmp_path / "points.geojson"
    assert main(["grid", str(polygon), "--spacing", "60", "60", "-o", str(points)]) == 0
    document = json.loads(points.read_text())
    document["features"][1]["properties"]["row"] = 10**30
    points.write_text(json.dumps(document))
    capsys.readouterr()
    assert main(["plan", str(points), "--drones", "1"]) == 2
    line = _only_line(capsys.readouterr().err)
    assert str(points) in line and "'row'" in line and str(10**30) in line


@pytest.mark.parametrize("position", [0, 2])
def test_polygon_coordinates_given_as_text_are_refused_naming_the_position(position):
    ring = [list(p) for p in SQUARE]
    ring[position] = [str(v) for v in ring[position]]
    with pytest.raises(ValueError, match=rf"exterior ring, position {position}: coordinates must "
                                         r"be numbers, got \['-9"):
        polygon_from_geojson({"type": "Polygon", "coordinates": [ring]})
    with pytest.raises(ValueError, match=rf"position {position}"):
        SurveyPolygon.from_lonlat(ring)  # the same check for rings given in code


def test_the_scene_api_refuses_coordinates_given_as_text():
    ring = [list(p) for p in SQUARE]
    ring[1] = ["-9.061", 53.278]
    with pytest.raises(InputError, match=r"position 1: coordinates must be numbers"):
        measure_scene(SceneBody(polygon={"type": "Polygon", "coordinates": [ring]}))


def test_a_polygon_file_with_text_coordinates_names_the_file(tmp_path, capsys):
    ring = [list(p) for p in SQUARE]
    ring[3] = ["-9.067", "53.280"]
    path = tmp_path / "text.geojson"
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    assert main(["grid", str(path), "--spacing", "20", "20"]) == 2
    line = _only_line(capsys.readouterr().err)
    assert line.endswith("exterior ring, position 3: coordinates must be numbers, got "
                         "['-9.067', '53.280']") and str(Path(path)) in line


def test_any_command_names_the_file_too_deeply_nested_to_read(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    assert main(["simulate", "deep.toml", "--no-store"]) == 2
    line = _only_line(capsys.readouterr().err)
    assert "deep.toml is nested too deeply" in line
    assert not Path("results").exists()
