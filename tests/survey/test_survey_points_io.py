"""Points files: GeoJSON layout and round trip, CSV columns, and reader refusals."""

import copy
import csv
import json

import numpy as np
import pytest

from rocsafe_dbn.survey.grid import waypoint_grid
from rocsafe_dbn.survey.points_io import (
    points_from_geojson,
    points_to_geojson,
    read_points_geojson,
    write_points_csv,
    write_points_geojson,
)
from rocsafe_dbn.survey.polygon import SurveyPolygon

# The source's triangle, (lat, lon).
TRIANGLE = [
    (53.2781933786, -9.0671226391),
    (53.2782526061, -9.0610624609),
    (53.2803800539, -9.06409255),
]


@pytest.fixture(scope="module")
def wgs84_grid():
    return waypoint_grid(SurveyPolygon.from_latlon(TRIANGLE), 23, 25)


@pytest.fixture(scope="module")
def planar_grid():
    # The L-shape of the grid tests: 12 points.
    polygon = SurveyPolygon.planar([(0, 0), (30, 0), (30, 10), (10, 10), (10, 30), (0, 30)])
    return waypoint_grid(polygon, 10, 10)


def _same(a, b):
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_array_equal(a.xy, b.xy)
    if a.lonlat is None:
        assert b.lonlat is None
    else:
        np.testing.assert_array_equal(a.lonlat, b.lonlat)
    assert (a.spacing, a.origin, a.shape, a.crs, a.projection) == (
        b.spacing,
        b.origin,
        b.shape,
        b.crs,
        b.projection,
    )


def test_wgs84_geojson_is_lon_lat_with_the_lattice_members(wgs84_grid, tmp_path):
    path = tmp_path / "points.geojson"
    write_points_geojson(wgs84_grid, path)
    document = json.loads(path.read_text())
    assert document["type"] == "FeatureCollection" and document["crs"] == "WGS84"
    assert document["spacing_m"] == [23.0, 25.0]
    assert document["projection"]["proj"] == "aeqd"
    first = document["features"][0]
    lon, lat = first["geometry"]["coordinates"]
    assert first["geometry"]["type"] == "Point"
    assert -9.07 < lon < -9.06 and 53.27 < lat < 53.29  # RFC 7946: longitude first
    r, c = wgs84_grid.cells[0].tolist()
    assert first["properties"] == {"index": 0, "row": r, "col": c}
    assert len(document["features"]) == wgs84_grid.n_points == 80


@pytest.mark.parametrize("which", ["wgs84_grid", "planar_grid"])
def test_geojson_round_trip_is_exact(which, request, tmp_path):
    grid = request.getfixturevalue(which)
    path = tmp_path / "points.geojson"
    write_points_geojson(grid, path)
    _same(grid, read_points_geojson(path))


def test_planar_geojson_holds_x_y(planar_grid):
    document = points_to_geojson(planar_grid)
    assert document["crs"] == "planar" and "projection" not in document
    # Point 4 is row 1, col 0: (x, y) = (0, 10).
    assert document["features"][4]["geometry"]["coordinates"] == [0.0, 10.0]


def test_features_in_any_order_are_sorted_by_index(wgs84_grid):
    document = points_to_geojson(wgs84_grid)
    document["features"].reverse()
    _same(wgs84_grid, points_from_geojson(document))


def test_lattice_shape_is_optional(wgs84_grid):
    document = points_to_geojson(wgs84_grid)
    del document["lattice_shape"]
    # Without it the shape is the cells' extent: the triangle's apex row and east column.
    assert points_from_geojson(document).shape == (
        int(wgs84_grid.cells[:, 0].max()) + 1,
        int(wgs84_grid.cells[:, 1].max()) + 1,
    )


def _edit(document, change):
    document = copy.deepcopy(document)
    change(document)
    return document


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(type="Feature"), "must be a GeoJSON FeatureCollection, got 'Feature'"),
        (lambda d: d.update(crs="UTM"), '"crs" must be "WGS84" or "planar", got \'UTM\''),
        (lambda d: d.pop("spacing_m"), '"spacing_m" must be two positive numbers, got None'),
        (lambda d: d.update(spacing_m=[23, 0]), r"must be two positive numbers, got \[23, 0\]"),
        (lambda d: d.update(features=[]), "the points file has no features"),
        (
            lambda d: d["features"][3]["geometry"].update(type="LineString"),
            "feature 3 is not a GeoJSON Point",
        ),
        (
            lambda d: d["features"][2]["properties"].pop("row"),
            "feature 2 needs non-negative integer index, row and col",
        ),
        (
            lambda d: d["features"][1]["properties"].update(index=0),
            r"feature 1 has index 0: indices must be 0..79, each once",
        ),
        (
            lambda d: d["features"][1]["properties"].update(
                row=d["features"][0]["properties"]["row"], col=d["features"][0]["properties"]["col"]
            ),
            r"lists a \(row, col\) cell twice",
        ),
        (
            lambda d: d["features"][5]["geometry"]["coordinates"].__setitem__(1, 53.28),
            "point 5 .* lies .* m from its lattice position",
        ),
        (
            lambda d: d["features"][4]["geometry"].update(coordinates=["a", 1]),
            r"feature 4 has non-numeric coordinates \['a', 1\]",
        ),
        (lambda d: d.update(projection={"proj": "utm"}), '"projection" must be an aeqd projection'),
        (lambda d: d.pop("projection"), '"projection" must be an aeqd projection .* got None'),
        (lambda d: d.pop("origin_m"), '"origin_m" must be two finite numbers, got None'),
        (lambda d: d.update(lattice_shape=[2, 2]), r"a cell lies outside lattice_shape \[2, 2\]"),
    ],
)
def test_malformed_points_files_are_refused(wgs84_grid, change, message):
    document = _edit(points_to_geojson(wgs84_grid), change)
    with pytest.raises(ValueError, match=message):
        points_from_geojson(document)


def test_unreadable_points_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_points_geojson(tmp_path / "missing.geojson")
    bad = tmp_path / "bad.geojson"
    bad.write_text("[")
    with pytest.raises(ValueError, match="bad.geojson is not valid JSON"):
        read_points_geojson(bad)


def test_wgs84_csv_columns_are_lat_then_lon(wgs84_grid, tmp_path):
    path = tmp_path / "points.csv"
    write_points_csv(wgs84_grid, path)
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["index", "row", "col", "lat", "lon"]
    assert len(rows) == 1 + wgs84_grid.n_points
    values = np.array([[float(v) for v in row] for row in rows[1:]])
    np.testing.assert_array_equal(values[:, 0], np.arange(wgs84_grid.n_points))
    np.testing.assert_array_equal(values[:, 1:3], wgs84_grid.cells)
    np.testing.assert_array_equal(values[:, 3], wgs84_grid.lonlat[:, 1])  # exact: repr floats
    np.testing.assert_array_equal(values[:, 4], wgs84_grid.lonlat[:, 0])


def test_planar_csv_columns_are_x_then_y(planar_grid, tmp_path):
    path = tmp_path / "points.csv"
    write_points_csv(planar_grid, path)
    lines = path.read_text().splitlines()
    assert lines[0] == "index,row,col,x,y"
    assert lines[5] == "4,1,0,0.0,10.0"  # point 4: row 1, col 0 at (0, 10)
