"""Survey polygons: construction, GeoJSON reading, and every refusal by its message."""

import json

import numpy as np
import pytest

from rocsafe_dbn.survey.polygon import (
    CRS,
    SurveyPolygon,
    polygon_from_geojson,
    polygon_to_geojson,
    read_polygon_geojson,
)

SQUARE = [(0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0)]
HOLE = [(10.0, 10.0), (30.0, 10.0), (30.0, 30.0), (10.0, 30.0)]
# The source's triangle, (lat, lon).
TRIANGLE_LATLON = [
    (53.2781933786, -9.0671226391),
    (53.2782526061, -9.0610624609),
    (53.2803800539, -9.06409255),
]


def _geojson_polygon(rings):
    return {"type": "Polygon", "coordinates": [[list(p) for p in r] + [list(r[0])] for r in rings]}


def test_planar_polygon_keeps_rings_open_and_read_only():
    polygon = SurveyPolygon.planar(SQUARE + [SQUARE[0]], [HOLE])
    assert polygon.crs is CRS.PLANAR and polygon.projection is None
    assert polygon.exterior.shape == (4, 2)  # closing vertex dropped
    assert not polygon.exterior.flags.writeable
    # 40 x 40 minus a 20 x 20 hole.
    assert polygon.local_shape.area == pytest.approx(1600 - 400)


def test_from_latlon_swaps_to_lonlat_and_projects_about_the_bbox_centre():
    polygon = SurveyPolygon.from_latlon(TRIANGLE_LATLON)
    assert polygon.crs is CRS.WGS84
    np.testing.assert_array_equal(polygon.exterior[0], [-9.0671226391, 53.2781933786])
    # Centre = middle of the lon/lat bounding box.
    assert polygon.projection.lat_0 == pytest.approx((53.2781933786 + 53.2803800539) / 2)
    assert polygon.projection.lon_0 == pytest.approx((-9.0671226391 + -9.0610624609) / 2)
    x_min, y_min, x_max, y_max = polygon.local_shape.bounds
    # 0.00606 degrees of longitude at 53.28 N is about 404 m; 0.00219 of latitude about 243 m.
    assert x_max - x_min == pytest.approx(404, abs=2)
    assert y_max - y_min == pytest.approx(243, abs=2)


@pytest.mark.parametrize(
    "wrap",
    [
        lambda g: g,
        lambda g: {"type": "MultiPolygon", "coordinates": [g["coordinates"]]},
        lambda g: {"type": "Feature", "properties": {}, "geometry": g},
        lambda g: {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "properties": {"role": "depot"},
                    "geometry": {"type": "Point", "coordinates": [0.5, 0.5]},
                },
                {"type": "Feature", "properties": {}, "geometry": g},
            ],
        },
    ],
    ids=["Polygon", "MultiPolygon", "Feature", "FeatureCollection"],
)
def test_geojson_forms_give_the_same_polygon(wrap):
    document = wrap(_geojson_polygon([SQUARE, HOLE]))
    polygon = polygon_from_geojson(document, crs=CRS.PLANAR)
    np.testing.assert_array_equal(polygon.exterior, SQUARE)
    np.testing.assert_array_equal(polygon.holes[0], HOLE)


def test_geojson_is_wgs84_by_default_and_drops_altitudes():
    ring = [[lon, lat, 120.0] for lat, lon in TRIANGLE_LATLON]
    polygon = polygon_from_geojson({"type": "Polygon", "coordinates": [ring + [ring[0]]]})
    assert polygon.crs is CRS.WGS84
    np.testing.assert_array_equal(polygon.exterior, [r[:2] for r in ring])


def test_crs_foreign_member_and_round_trip(tmp_path):
    polygon = SurveyPolygon.planar(SQUARE, [HOLE])
    path = tmp_path / "square.geojson"
    path.write_text(json.dumps(polygon_to_geojson(polygon)))
    back = read_polygon_geojson(path)
    assert back.crs is CRS.PLANAR
    np.testing.assert_array_equal(back.exterior, polygon.exterior)
    with pytest.raises(ValueError, match="declares crs planar, but WGS84 was asked for"):
        read_polygon_geojson(path, crs=CRS.WGS84)


def test_a_projected_crs_object_needs_planar():
    document = dict(_geojson_polygon([SQUARE]))
    document["crs"] = {"type": "name", "properties": {"name": "EPSG:32629"}}
    with pytest.raises(ValueError, match="declares crs 'epsg:32629', which is not WGS84"):
        polygon_from_geojson(document)
    assert polygon_from_geojson(document, crs=CRS.PLANAR).crs is CRS.PLANAR


@pytest.mark.parametrize(
    "document, message",
    [
        ({"type": "LineString", "coordinates": [[0, 0], [1, 1]]}, "got GeoJSON type 'LineString'"),
        (
            {"type": "MultiPolygon", "coordinates": [[[[0, 0], [1, 0], [1, 1], [0, 0]]]] * 2},
            "exactly one part here, got 2",
        ),
        ({"type": "FeatureCollection", "features": []}, "exactly one Polygon feature, got 0"),
        (
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "geometry": {
                            "type": "Polygon",
                            "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 0]]],
                        },
                    }
                ]
                * 2,
            },
            "exactly one Polygon feature, got 2",
        ),
        ({"type": "Feature", "geometry": None}, "the Feature has no geometry"),
        ({"type": "Polygon", "coordinates": []}, "needs at least an exterior ring"),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [1], [1, 1]]]},
            "exterior ring must be a list",
        ),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1]]], "crs": "mercator"},
            'GeoJSON "crs" must be "planar" or "WGS84"',
        ),
    ],
)
def test_malformed_geojson_is_refused(document, message):
    with pytest.raises(ValueError, match=message):
        polygon_from_geojson(document)


def test_unreadable_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_polygon_geojson(tmp_path / "missing.geojson")
    bad = tmp_path / "bad.geojson"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.geojson is not valid JSON"):
        read_polygon_geojson(bad)


@pytest.mark.parametrize(
    "build, message",
    [
        (
            lambda: SurveyPolygon.planar([(0, 0), (10, 10), (10, 0), (0, 10)]),
            r"polygon is not valid: Self-intersection\[5 5\]",
        ),
        (
            lambda: SurveyPolygon.planar([(0, 0), (1, 1), (0, 0), (1, 1)]),
            "exterior ring has 2 distinct vertices; a polygon needs at least 3",
        ),
        (lambda: SurveyPolygon.planar([(0, 0), (1, 0)]), "exterior ring has 2 distinct vertices"),
        (
            lambda: SurveyPolygon.planar([(0, 0), (1, 1), (2, 2)]),
            "exterior ring has zero area: its 3 vertices are collinear",
        ),
        (
            lambda: SurveyPolygon.planar(SQUARE, [[(50, 50), (60, 50), (60, 60)]]),
            "polygon is not valid: Hole lies outside shell",
        ),
        (
            lambda: SurveyPolygon.planar(SQUARE, [[(1, 1), (2, 2), (1, 1)]]),
            "hole 0 ring has 2 distinct vertices",
        ),
        (
            lambda: SurveyPolygon.planar([(0, 0), (1, float("nan")), (1, 1)]),
            r"exterior vertex 1 is not finite: \(1.0, nan\)",
        ),
        (
            lambda: SurveyPolygon.planar([(0, 0, 0), (1, 0, 0), (1, 1, 0)]),
            r"exterior ring must be a sequence of coordinate pairs, got an array of shape \(3, 3\)",
        ),
        (
            lambda: SurveyPolygon.from_lonlat([(0, 0), (1, 0), (1, 95)]),
            r"exterior vertex 2 has latitude 95.0, outside \[-90, 90\]",
        ),
        (
            lambda: SurveyPolygon.from_latlon([(0, 0), (1, 0), (1, -181.5)]),
            r"exterior vertex 2 has longitude -181.5, outside \[-180, 180\]",
        ),
        (
            lambda: SurveyPolygon.from_latlon(TRIANGLE_LATLON, [[(100, 0), (0, 0), (0, 1)]]),
            "hole 0 vertex 0 has latitude 100.0",
        ),
        (lambda: SurveyPolygon(exterior=SQUARE, crs="planar"), "crs must be a CRS member"),
        (
            lambda: SurveyPolygon(exterior=SQUARE, holes=np.zeros((3, 2))),
            "holes must be a sequence of rings, got ndarray",
        ),
        (
            lambda: SurveyPolygon.planar("abc"),
            "exterior ring must be a sequence of coordinate pairs",
        ),
        (lambda: polygon_from_geojson([1, 2]), "GeoJSON must be an object, got list"),
    ],
)
def test_bad_polygons_are_refused_by_name(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_antimeridian_is_refused():
    # Consecutive longitudes 179.9 and -179.9: the short way crosses 180 degrees.
    with pytest.raises(
        ValueError,
        match=r"spans the antimeridian .*vertices 0 and 1 have longitudes 179.9 and -179.9 "
        r"\(a jump of 359.8 degrees\); split it",
    ):
        SurveyPolygon.from_lonlat([(179.9, 0), (-179.9, 0), (-179.9, 0.1), (179.9, 0.1)])


def test_a_ring_around_the_pole_is_refused_and_one_beside_it_works():
    # Three vertices 120 degrees apart at 89.5 N wind once around the pole; in lon/lat
    # the step from 120 to -120 jumps 240 degrees.
    with pytest.raises(ValueError, match="winds around a pole.*a jump of 240 degrees"):
        SurveyPolygon.from_lonlat([(0, 89.5), (120, 89.5), (-120, 89.5)])
    # 5.6 km from the pole, not around it: about 1.4 km x 2.2 km.
    beside = SurveyPolygon.from_lonlat([(0, 89.95), (15, 89.95), (15, 89.97), (0, 89.97)])
    assert beside.local_shape.is_valid and 2e6 < beside.local_shape.area < 4e6


def test_areas_beyond_100_km_are_refused():
    # Half the diagonal of a 3 x 3 degree box at the equator is about 236 km.
    with pytest.raises(ValueError, match=r"reaches 235.\d km from its centre.*limited to 100 km"):
        SurveyPolygon.from_lonlat([(0, 0), (3, 0), (3, 3), (0, 3)])
