"""``[grid] points``: a surveyed points file gives the search's cells and spacing, and a
``[[drone]] depot = [lat, lon]`` the nearest waypoint; checked against the same search written
by hand from the file's rows."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod

from rocsafe_dbn.simulation.scenario import build_scenario
from rocsafe_dbn.spec import ExperimentSpec

REGION = Path(__file__).resolve().parents[2] / "experiments" / "survey" / "regions" / "rectangle.geojson"
GEOD = Geod(ellps="WGS84")


@pytest.fixture(scope="module")
def points(tmp_path_factory) -> Path:
    """The points file of the how-to: ``rocsafe-dbn grid rectangle.geojson --spacing 23 25``."""
    from rocsafe_dbn.cli.main import main

    path = tmp_path_factory.mktemp("points") / "points.geojson"
    assert main(["grid", str(REGION), "--spacing", "23", "25", "-o", str(path)]) == 0
    return path


def _waypoints(path: Path) -> tuple[list[list[int]], list[float], np.ndarray]:
    """The file's cells, spacing and (lon, lat) read from its JSON rows (not by the loader)."""
    document = json.loads(path.read_text())
    features = sorted(document["features"], key=lambda f: f["properties"]["index"])
    cells = [[f["properties"]["row"], f["properties"]["col"]] for f in features]
    lonlat = np.array([f["geometry"]["coordinates"] for f in features])
    return cells, list(document["spacing_m"]), lonlat


def _nearest_by_geodesic(lonlat: np.ndarray, lat: float, lon: float) -> tuple[int, float, float]:
    """The waypoint nearest (lat, lon) by geodesic metres on the ellipsoid: index, its distance,
    and the second-nearest distance (so that a test can make sure the answer is not a tie)."""
    _, _, metres = GEOD.inv(np.full(len(lonlat), lon), np.full(len(lonlat), lat), lonlat[:, 0], lonlat[:, 1])
    order = np.argsort(metres)
    return int(order[0]), float(metres[order[0]]), float(metres[order[1]])


def _write(folder: Path, text: str) -> Path:
    path = folder / "search.toml"
    path.write_text(text, encoding="utf-8")
    return path


# Two depots between waypoints (not on one): 40% and 30% of the way to a neighbour.
def _depots(lonlat: np.ndarray) -> list[tuple[float, float]]:
    a, b = lonlat[20], lonlat[21]
    c, d = lonlat[70], lonlat[87]
    return [(float(a[1] + 0.4 * (b[1] - a[1])), float(a[0] + 0.4 * (b[0] - a[0]))),
            (float(c[1] + 0.3 * (d[1] - c[1]) + 2e-5), float(c[0] + 0.3 * (d[0] - c[0])))]


FLEET = """
[[drone]]
speed_m_s = 5.0
sample_time_s = 2.0
depot = {0}

[[drone]]
speed_m_s = 8.0
sample_time_s = 1.5
depot = {1}

[search]
strategy = ["saccadic", "random"]

[run]
seed = 3
"""


def _pair(points: Path, folder: Path) -> tuple[Path, Path, list[int]]:
    """The points configuration (lat/lon depots) and the hand-written one (cells, spacing,
    depot indices from geodesic distances)."""
    cells, spacing, lonlat = _waypoints(points)
    depots = _depots(lonlat)
    expected = []
    for lat, lon in depots:
        k, first, second = _nearest_by_geodesic(lonlat, lat, lon)
        assert second - first > 1.0  # a clear nearest waypoint, whatever the projection
        expected.append(k)
    (folder / "a").mkdir()
    (folder / "b").mkdir()
    shutil.copy(points, folder / "a" / "points.geojson")
    by_file = _write(folder / "a", '[grid]\npoints = "points.geojson"\n'
                     + FLEET.format(*(f"[{lat!r}, {lon!r}]" for lat, lon in depots)))
    by_hand = _write(folder / "b", f"[grid]\ncells = {json.dumps(cells)}\nspacing_m = {json.dumps(spacing)}\n"
                     + FLEET.format(*expected))
    return by_file, by_hand, expected


def test_points_and_lat_lon_depots_build_the_scenario_of_the_cells_written_by_hand(points, tmp_path):
    by_file, by_hand, expected = _pair(points, tmp_path)
    a = build_scenario(ExperimentSpec.load(by_file))
    b = build_scenario(ExperimentSpec.load(by_hand))
    cells, spacing, _ = _waypoints(points)
    np.testing.assert_array_equal(a.grid.coordinates, np.array(cells, dtype=float))
    np.testing.assert_array_equal(a.grid.coordinates, b.grid.coordinates)
    assert a.scene is not None and b.scene is not None
    np.testing.assert_array_equal(a.scene.depots, expected)
    np.testing.assert_array_equal(a.scene.depots, b.scene.depots)
    # Cell centres: row times the north-south spacing, column times the east-west one.
    np.testing.assert_allclose(a.scene.xy_m, np.array(cells) * np.array(spacing))
    np.testing.assert_array_equal(a.scene.xy_m, b.scene.xy_m)
    np.testing.assert_array_equal(a.scene.speed_m_s, b.scene.speed_m_s)


def test_simulate_gives_the_same_results_from_the_points_file_and_by_hand(points, tmp_path, capsys):
    from rocsafe_dbn.cli.main import main

    by_file, by_hand, _ = _pair(points, tmp_path)
    documents = []
    for path in (by_file, by_hand):
        assert main(["simulate", str(path), "--runs", "30", "--json", "--no-store"]) == 0
        documents.append(json.loads(capsys.readouterr().out))
    assert documents[0]["results"] == documents[1]["results"]
    assert all(row["mean_time_s"] > 0 for row in documents[0]["results"])


def test_the_configuration_reads_back_and_its_store_key_counts_the_file_by_content(points, tmp_path):
    by_file, _, _ = _pair(points, tmp_path)
    spec = ExperimentSpec.load(by_file)
    plain = spec.to_dict()
    assert "cells" not in plain["grid"] and plain["grid"]["points"] == str(by_file.parent / "points.geojson")
    assert ExperimentSpec.from_dict(plain) == spec
    # The same file elsewhere: the same key; another file: another key.
    moved = tmp_path / "moved"
    shutil.copytree(by_file.parent, moved)
    assert ExperimentSpec.load(moved / "search.toml").fingerprint() == spec.fingerprint()
    document = json.loads((moved / "points.geojson").read_text())
    document["features"] = document["features"][:-1]
    (moved / "points.geojson").write_text(json.dumps(document))
    other = ExperimentSpec.load(moved / "search.toml")
    assert len(other.grid.cells) == len(spec.grid.cells) - 1
    assert other.fingerprint() != spec.fingerprint()


def test_points_without_drones_give_the_cells_only(points, tmp_path):
    (tmp_path / "points.geojson").write_bytes(points.read_bytes())
    spec = ExperimentSpec.load(_write(tmp_path, '[grid]\npoints = "points.geojson"\n'))
    cells, _, _ = _waypoints(points)
    assert [list(c) for c in spec.grid.cells] == cells
    assert spec.grid.spacing_m is None and not spec.has_scene


def test_a_spacing_equal_to_the_files_and_cell_index_depots_are_accepted(points, tmp_path):
    (tmp_path / "points.geojson").write_bytes(points.read_bytes())
    spec = ExperimentSpec.load(_write(tmp_path, '[grid]\npoints = "points.geojson"\nspacing_m = [23, 25]\n'
                                      '[[drone]]\ndepot = 7\n'))
    assert spec.grid.spacing == (23.0, 25.0) and spec.drone[0].depot == 7


@pytest.mark.parametrize("text, words", [
    ('[grid]\npoints = "points.geojson"\ncells = [[0, 0]]\n', ["grid.points", "grid.cells"]),
    ('[grid]\npoints = "points.geojson"\nrows = 4\n', ["grid.points", "grid.rows"]),
    ('[grid]\npoints = "points.geojson"\nspacing_m = 20\n[[drone]]\n',
     ["grid.spacing_m = 20", "grid.points", "[23.0, 25.0]"]),
    ('[grid]\npoints = "nowhere.geojson"\n', ["grid.points", "no file", "nowhere.geojson"]),
    ('[grid]\npoints = 3\n', ["grid.points", "path"]),
    # Latitude and longitude swapped: thousands of km from the waypoints.
    ('[grid]\npoints = "points.geojson"\n[[drone]]\n[[drone]]\ndepot = [-9.064, 53.279]\n',
     ["drone 2.depot", "km from the nearest waypoint"]),
    ('[grid]\npoints = "points.geojson"\n[[drone]]\ndepot = [1.0, 2.0, 3.0]\n', ["drone 1.depot"]),
    ('[grid]\npoints = "points.geojson"\n[[drone]]\ndepot = [95.0, 2.0]\n', ["drone 1.depot", "latitude first"]),
    ('[grid]\npoints = "points.geojson"\n[[drone]]\ndepot = 160\n', ["drone 1.depot = 160", "160 cells"]),
    ('[grid]\nrows = 4\ncols = 4\nspacing_m = 20\n[[drone]]\ndepot = [53.279, -9.064]\n',
     ["drone 1.depot", "grid.points"]),
])
def test_refusals_name_the_keys(points, tmp_path, text, words):
    (tmp_path / "points.geojson").write_bytes(points.read_bytes())
    with pytest.raises(ValueError) as caught:
        ExperimentSpec.load(_write(tmp_path, text))
    for word in words:
        assert word in str(caught.value), (word, str(caught.value))


def test_a_far_depot_names_its_distance(points, tmp_path):
    # 0.9 degrees of latitude north of waypoint 0: about 100 km (a degree is about 111 km).
    (tmp_path / "points.geojson").write_bytes(points.read_bytes())
    _, _, lonlat = _waypoints(points)
    lat, lon = lonlat[0][1] + 0.9, lonlat[0][0]
    _, metres, _ = _nearest_by_geodesic(lonlat, lat, lon)
    with pytest.raises(ValueError, match=f"drone 1.depot = .* is {metres / 1000:.0f} km"):
        ExperimentSpec.load(_write(tmp_path, f'[grid]\npoints = "points.geojson"\n[[drone]]\ndepot = [{lat}, {lon}]\n'))


def test_the_app_opens_no_points_file_a_request_names(points):
    from rocsafe_dbn.app.schemas import InputError
    from rocsafe_dbn.app.work import check_request

    answers = []
    for path in (str(points), "/etc/hostname", "/no/such/points.geojson"):
        with pytest.raises(InputError) as caught:
            check_request({"config": {"grid": {"points": path}}})
        assert caught.value.field == "config.grid.points" and "opens no file" in str(caught.value)
        answers.append(str(caught.value))
    assert len(set(answers)) == 1  # nothing tells which files exist


def test_the_schema_shows_the_keys():
    from rocsafe_dbn.spec import json_schema

    schema = json_schema("simulate")
    definitions = schema.get("$defs", {})
    assert "points" in definitions["GridConfig"]["properties"]
    depot = definitions["SearchDrone"]["properties"]["depot"]
    assert {"integer", "array"} <= {option["type"] for option in depot["anyOf"]}


def test_lat_lon_survey_readings_go_to_the_points_files_cells(points, tmp_path):
    # Readings at three waypoints' own positions (from the file's JSON, a metre or two off so
    # that no position is exactly on a waypoint), and the same readings as cell indices: the
    # file's waypoint k is cell k, so both files must give the same survey.
    cells, _, lonlat = _waypoints(points)
    picked, values = [5, 40, 5], [1, 0, 0]
    shutil.copy(points, tmp_path / "points.geojson")
    (tmp_path / "latlon.csv").write_text("lat,lon,reading\n" + "".join(
        f"{float(lonlat[k, 1]) + 1e-5!r},{float(lonlat[k, 0]) - 1e-5!r},{v}\n" for k, v in zip(picked, values)))
    (tmp_path / "cells.csv").write_text("cell,reading\n" + "".join(
        f"{k},{v}\n" for k, v in zip(picked, values)))
    by_latlon = _write(tmp_path, '[grid]\npoints = "points.geojson"\n[survey]\nreadings = "latlon.csv"\n')
    plan = build_scenario(ExperimentSpec.load(by_latlon)).survey
    (tmp_path / "search.toml").write_text(
        f'[grid]\ncells = {json.dumps(cells)}\n[survey]\nreadings = "cells.csv"\n')
    by_cells = build_scenario(ExperimentSpec.load(tmp_path / "search.toml")).survey
    assert plan is not None and by_cells is not None
    assert plan.cells.tolist() == picked == by_cells.cells.tolist()
    assert plan.values.tolist() == [bool(v) for v in values] == by_cells.values.tolist()
