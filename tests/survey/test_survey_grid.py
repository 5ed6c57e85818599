"""Waypoint grids: hand-counted lattices, spacing on the ellipsoid, refusals, and invariants."""

import numpy as np
import pyproj
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from rocsafe_dbn.survey.grid import WaypointGrid, boundary_tolerance, waypoint_grid
from rocsafe_dbn.survey.polygon import CRS, SurveyPolygon

GEOD = pyproj.Geod(ellps="WGS84")

# The source's regions, (lat, lon) and (dy, dx) in metres.
RECTANGLE = [
    (53.2781933786, -9.0671226391),
    (53.2803800539, -9.067182416),
    (53.2804392784, -9.0611222377),
    (53.2782526061, -9.0610624609),
]
TRIANGLE = [
    (53.2781933786, -9.0671226391),
    (53.2782526061, -9.0610624609),
    (53.2803800539, -9.06409255),
]
HEXAGON = [
    (53.2782526061, -9.0610624609),
    (53.2803800539, -9.06409255),
    (53.2781933786, -9.0671226391),
    (53.27621, -9.0671226391),
    (53.27402, -9.06409255),
    (53.27615, -9.0610624609),
]
SOURCE_REGIONS = {
    "rectangle": (RECTANGLE, 23, 25),
    "triangle": (TRIANGLE, 23, 25),
    "hexagon": (HEXAGON, 32, 38),
}


def _cells(grid):
    return [tuple(c) for c in grid.cells.tolist()]


def test_rectangle_100_by_50_at_10_m():
    # Columns x = 0, 10, ..., 100 (11) and rows y = 0, 10, ..., 50 (6): 66 points,
    # the whole boundary included.
    grid = waypoint_grid(SurveyPolygon.planar([(0, 0), (100, 0), (100, 50), (0, 50)]), 10, 10)
    assert grid.n_points == len(grid) == 66
    assert grid.shape == (6, 11) and grid.spacing == (10.0, 10.0) and grid.origin == (0.0, 0.0)
    assert grid.crs is CRS.PLANAR and grid.lonlat is None and grid.projection is None
    # Row-major: row 0 (y = 0) first, west to east.
    assert _cells(grid)[:3] == [(0, 0), (0, 1), (0, 2)] and _cells(grid)[-1] == (5, 10)
    np.testing.assert_array_equal(grid.xy[12], [10.0, 10.0])  # row 1, col 1
    np.testing.assert_array_equal(grid.xy, grid.lattice_xy(grid.cells))


def test_unequal_spacing_that_does_not_divide_the_sides():
    # dy = 15: rows y = 0, 15, 30, 45 (60 > 50); dx = 30: cols x = 0, 30, 60, 90. 4 x 4 = 16.
    grid = waypoint_grid(SurveyPolygon.planar([(0, 0), (100, 0), (100, 50), (0, 50)]), 15, 30)
    assert grid.n_points == 16 and grid.shape == (4, 4)
    np.testing.assert_array_equal(grid.xy[-1], [90.0, 45.0])


def test_offset_rectangle_with_inexact_decimal_spacing_keeps_the_far_edges():
    # 10 m x 5 m at 0.1 m: 101 x 51 = 5151. 1000 + 100 * 0.1 rounds above 1010 in binary;
    # the boundary tolerance keeps the far column and row.
    polygon = SurveyPolygon.planar([(1000, 2000), (1010, 2000), (1010, 2005), (1000, 2005)])
    grid = waypoint_grid(polygon, 0.1, 0.1)
    assert grid.shape == (51, 101) and grid.n_points == 5151


def test_square_with_a_square_hole():
    # Outer 0..40, hole 10..30, 10 m: a 5 x 5 lattice (25). Points at 10, 20, 30 on the
    # hole's edges are on the boundary and kept; only (20, 20) is strictly in the hole: 24.
    polygon = SurveyPolygon.planar(
        [(0, 0), (40, 0), (40, 40), (0, 40)], [[(10, 10), (30, 10), (30, 30), (10, 30)]]
    )
    grid = waypoint_grid(polygon, 10, 10)
    assert grid.n_points == 24 and (2, 2) not in _cells(grid)


def test_concave_l_shape():
    # L = [0,30] x [0,10] union [0,10] x [0,30], 10 m: a 4 x 4 lattice. Rows y = 0, 10 keep
    # all 4 columns (8); rows y = 20, 30 keep x = 0, 10 (4): 12. Left out: x, y in {20, 30}.
    polygon = SurveyPolygon.planar([(0, 0), (30, 0), (30, 10), (10, 10), (10, 30), (0, 30)])
    grid = waypoint_grid(polygon, 10, 10)
    assert grid.n_points == 12
    missing = {(r, c) for r in range(4) for c in range(4)} - set(_cells(grid))
    assert missing == {(2, 2), (2, 3), (3, 2), (3, 3)}


def test_right_triangle_keeps_its_hypotenuse():
    # x + y <= 40 on multiples of 10: 5 + 4 + 3 + 2 + 1 = 15, the hypotenuse points included.
    grid = waypoint_grid(SurveyPolygon.planar([(0, 0), (40, 0), (0, 40)]), 10, 10)
    assert grid.n_points == 15
    assert all(r + c <= 4 for r, c in _cells(grid))


def test_to_grid_feeds_the_search_model():
    polygon = SurveyPolygon.planar([(0, 0), (30, 0), (30, 10), (10, 10), (10, 30), (0, 30)])
    waypoints = waypoint_grid(polygon, 10, 10)
    grid = waypoints.to_grid()
    assert grid.n_cells == 12 and (grid.rows, grid.cols) == (4, 4) and not grid.is_full_lattice
    for i, cell in enumerate(_cells(waypoints)):
        assert grid.index(cell) == i


def _neighbour_pairs(grid, step):
    lookup = {cell: i for i, cell in enumerate(_cells(grid))}
    pairs = [
        (i, lookup[(r + step[0], c + step[1])])
        for i, (r, c) in enumerate(_cells(grid))
        if (r + step[0], c + step[1]) in lookup
    ]
    return np.array(pairs)


def _max_spacing_error(grid):
    """Largest |geodesic distance - spacing| over north and east neighbours, metres."""
    dy, dx = grid.spacing
    worst = 0.0
    for step, spacing in (((1, 0), dy), ((0, 1), dx)):
        a, b = _neighbour_pairs(grid, step).T
        _, _, dist = GEOD.inv(
            grid.lonlat[a, 0], grid.lonlat[a, 1], grid.lonlat[b, 0], grid.lonlat[b, 1]
        )
        worst = max(worst, float(np.abs(np.asarray(dist) - spacing).max()))
    return worst


def test_source_rectangle_spacing_on_the_ellipsoid():
    grid = waypoint_grid(SurveyPolygon.from_latlon(RECTANGLE), 23, 25)
    # Measured: 5.3e-9 m (the area is 400 m across, so the projection's scale error is ~1e-9).
    assert _max_spacing_error(grid) < 1e-6


def test_five_km_square_spacing_on_the_ellipsoid():
    # 0.045 deg of latitude x 0.075 deg of longitude at 53 N: about 5.0 km x 5.0 km.
    polygon = SurveyPolygon.from_latlon(
        [(53.0, -9.0), (53.045, -9.0), (53.045, -8.925), (53.0, -8.925)]
    )
    x_min, y_min, x_max, y_max = polygon.local_shape.bounds
    assert 4900 < x_max - x_min < 5100 and 4900 < y_max - y_min < 5100
    grid = waypoint_grid(polygon, 50, 50)
    # Measured: 1.28e-6 m per 50 m step (6.5e-7 m per 25 m step) at the corners, 3.5 km from the centre, as the
    # tangential scale error (d / R)**2 / 6 = 5e-8 predicts; the issue asks for 1e-3 m.
    assert _max_spacing_error(grid) < 1e-5


def test_near_the_pole_spacing_still_holds():
    polygon = SurveyPolygon.from_lonlat([(0, 89.95), (15, 89.95), (15, 89.97), (0, 89.97)])
    grid = waypoint_grid(polygon, 40, 40)
    # Measured: 2.1e-7 m.
    assert grid.n_points > 500 and _max_spacing_error(grid) < 1e-5


def _local_projection(latlon):
    """An aeqd projection built here, independently of the package, about the lon/lat bbox."""
    lat = [p[0] for p in latlon]
    lon = [p[1] for p in latlon]
    return pyproj.Proj(
        proj="aeqd", lat_0=(min(lat) + max(lat)) / 2, lon_0=(min(lon) + max(lon)) / 2, datum="WGS84"
    )


@pytest.mark.parametrize("name", sorted(SOURCE_REGIONS))
def test_source_region_counts_match_a_brute_force_loop(name):
    latlon, dy, dx = SOURCE_REGIONS[name]
    grid = waypoint_grid(SurveyPolygon.from_latlon(latlon), dy, dx)
    proj = _local_projection(latlon)
    ring = [proj(lon, lat) for lat, lon in latlon]
    polygon = shapely.Polygon(ring)
    x0, y0, x1, y1 = polygon.bounds
    expected = []
    tol = 0.005 * min(dy, dx)  # the documented default: 0.5 % of the smaller spacing
    row = 0
    while y0 + row * dy <= y1 + tol:
        col = 0
        while x0 + col * dx <= x1 + tol:
            point = shapely.Point(x0 + col * dx, y0 + row * dy)
            if polygon.covers(point) or polygon.distance(point) <= tol:
                expected.append((row, col))
            col += 1
        row += 1
    assert _cells(grid) == expected
    # Counts as printed for the record (the source reported none per region). The
    # hexagon's western edge is a meridian on the bounding box: its whole first column
    # (8 points within 1.4 cm of that edge, which leans in the projection) is kept.
    assert len(expected) == {"rectangle": 160, "triangle": 80, "hexagon": 158}[name]
    # lon/lat go back through the independent projection to the lattice.
    x, y = proj(grid.lonlat[:, 0], grid.lonlat[:, 1])
    np.testing.assert_allclose(np.column_stack([x, y]), grid.xy, atol=1e-6)


@pytest.mark.parametrize(
    "dy, dx, message",
    [
        (0, 10, r"spacing dy must be positive and finite \(metres\), got 0.0"),
        (10, -1, r"spacing dx must be positive and finite \(metres\), got -1.0"),
        (float("nan"), 10, "spacing dy must be positive and finite .*got nan"),
        (10, float("inf"), "spacing dx must be positive and finite .*got inf"),
        ("10", 10, "spacing dy must be a number of metres, got '10'"),
        (10, True, "spacing dx must be a number of metres, got True"),
    ],
)
def test_bad_spacing_is_refused(dy, dx, message):
    with pytest.raises(ValueError, match=message):
        waypoint_grid(SurveyPolygon.planar([(0, 0), (10, 0), (10, 10)]), dy, dx)


def test_too_many_points_is_refused_before_allocating():
    # A 100 km square at 1 cm would be 1e14 points; the estimate is area / (dx * dy).
    square = SurveyPolygon.planar([(0, 0), (1e5, 0), (1e5, 1e5), (0, 1e5)])
    with pytest.raises(
        ValueError,
        match=r"would have about 1e\+14 points \(10000001 rows x 10000001 columns of "
        r"candidates\), more than max_points=20000000",
    ):
        waypoint_grid(square, 0.01, 0.01)
    with pytest.raises(ValueError, match="about 1.002e\\+06 points .* max_points=1000;"):
        waypoint_grid(
            SurveyPolygon.planar([(0, 0), (1001, 0), (1001, 1001), (0, 1001)]),
            1.0,
            1.0,
            max_points=1000,
        )


def test_a_thin_diagonal_polygon_with_a_huge_lattice_is_refused():
    # Area 500 m^2 -> about 5e4 points at 0.1 m, but the bounding box holds 10001^2 candidates.
    thin = SurveyPolygon.planar([(0, 0), (1000, 999), (1000, 1000)])
    with pytest.raises(ValueError, match=r"bounding box holds 1e\+08 candidates .* about 5e\+04"):
        waypoint_grid(thin, 0.1, 0.1, max_points=100_000)


def test_other_bad_arguments():
    square = SurveyPolygon.planar([(0, 0), (10, 0), (10, 10), (0, 10)])
    with pytest.raises(ValueError, match="max_points must be a positive integer, got 0"):
        waypoint_grid(square, 1, 1, max_points=0)
    with pytest.raises(ValueError, match="tolerance_m must be positive and finite, got -1"):
        waypoint_grid(square, 1, 1, tolerance_m=-1)
    with pytest.raises(ValueError, match="polygon must be a SurveyPolygon, got list"):
        waypoint_grid([(0, 0), (1, 0), (1, 1)], 1, 1)
    # A diamond whose bounding-box corner (0, 0), the only candidate, is outside it.
    diamond = SurveyPolygon.planar([(5, 0), (10, 5), (5, 10), (0, 5)])
    with pytest.raises(ValueError, match="no lattice point at spacing dy=20.0, dx=20.0 m"):
        waypoint_grid(diamond, 20, 20)


def test_result_arrays_are_read_only_and_consistent():
    grid = waypoint_grid(SurveyPolygon.from_latlon(TRIANGLE), 23, 25)
    assert not grid.cells.flags.writeable and not grid.lonlat.flags.writeable
    with pytest.raises(ValueError, match="lonlat and projection are given exactly when"):
        WaypointGrid(
            cells=grid.cells,
            xy=grid.xy,
            lonlat=None,
            spacing=grid.spacing,
            origin=grid.origin,
            shape=grid.shape,
            crs=CRS.WGS84,
            projection=None,
        )


@st.composite
def star_polygons(draw):
    """A random star-shaped polygon about its centre, maybe with a square hole there.

    Angles 2 pi k / n jittered by up to half a step keep every gap below 0.6 pi (n >= 5),
    so the ring is simple and each edge stays at least 20 cos(0.3 pi) = 11.7 m from the
    centre, clear of the hole's corners (at most 5 sqrt(2) = 7.1 m away).
    """
    n = draw(st.integers(5, 12))
    jitter = np.array(draw(st.lists(st.floats(0, 0.5), min_size=n, max_size=n)))
    angles = (np.arange(n) + jitter) * 2 * np.pi / n
    radii = np.array(draw(st.lists(st.floats(20, 100), min_size=n, max_size=n)))
    centre = np.array(draw(st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))))
    ring = centre + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    holes = []
    if draw(st.booleans()):
        half = draw(st.floats(0.5, 5))
        holes = [centre + half * np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)])]
    return SurveyPolygon.planar(ring, holes)


@settings(max_examples=40, deadline=None)
@given(polygon=star_polygons(), dy=st.floats(2, 15), dx=st.floats(2, 15))
def test_points_are_exactly_the_covered_candidates(polygon, dy, dx):
    grid = waypoint_grid(polygon, dy, dx)
    shape = polygon.shape
    n_rows, n_cols = grid.shape
    r, c = np.divmod(np.arange(n_rows * n_cols), n_cols)
    candidates = np.column_stack([r, c])
    distance = shapely.distance(shape, shapely.points(grid.lattice_xy(candidates)))
    kept = np.zeros(n_rows * n_cols, dtype=bool)
    kept[grid.cells[:, 0] * n_cols + grid.cells[:, 1]] = True
    # Kept points are covered (to the boundary tolerance); the rest are strictly outside.
    tol = boundary_tolerance(dy, dx)
    assert (distance[kept] <= tol + 1e-9).all()
    assert (distance[~kept] > tol - 1e-9).all()
    # The lattice spans the bounding box from its minimum corner.
    x_min, y_min, x_max, y_max = shape.bounds
    assert grid.origin == (x_min, y_min)
    assert (n_cols - 1) * dx <= x_max - x_min + tol < n_cols * dx
    assert (n_rows - 1) * dy <= y_max - y_min + tol < n_rows * dy
    # Row-major order, no repeats.
    flat = grid.cells[:, 0] * n_cols + grid.cells[:, 1]
    assert (np.diff(flat) > 0).all()


def _lonlat_rectangle(lat0: float, lon0: float, height_m: float, width_m: float) -> list:
    """(lat, lon) corners of a rectangle in latitude and longitude whose western edge is
    ``height_m`` long and southern edge ``width_m`` long, built without the package.

    The western edge is a meridian (a geodesic: ``pyproj.Geod.fwd`` due north); the
    southern edge is the parallel ``lat0``, whose length for a longitude step ``dl`` is
    ``N cos(lat0) dl`` with ``N = a / sqrt(1 - e^2 sin^2 lat0)``, the prime-vertical radius.
    """
    geod = pyproj.Geod(ellps="WGS84")
    _, lat1, _ = geod.fwd(lon0, lat0, 0.0, height_m)
    phi = np.radians(lat0)
    n_radius = geod.a / np.sqrt(1 - geod.es * np.sin(phi) ** 2)
    lon1 = lon0 + np.degrees(width_m / (n_radius * np.cos(phi)))
    return [(lat0, lon0), (lat1, lon0), (lat1, lon1), (lat0, lon1)]


@pytest.mark.parametrize("lat0", [0.0, 30.0, 53.28, 60.0, -45.0])
def test_a_lon_lat_rectangle_gets_its_full_lattice(lat0):
    # Sides of 24.5 and 39.5 spacings: by hand, floor(24.5) + 1 = 25 rows and
    # floor(39.5) + 1 = 40 columns, every one of them inside; the first column lies on
    # the western meridian, which leans in the local projection (meridians converge).
    dy, dx = 23.0, 25.0
    corners = _lonlat_rectangle(lat0, -9.06, 24.5 * dy, 39.5 * dx)
    grid = waypoint_grid(SurveyPolygon.from_latlon(corners), dy, dx)
    assert grid.n_points == 25 * 40
    assert _cells(grid) == [(r, c) for r in range(25) for c in range(40)]


@pytest.mark.parametrize(
    "lat0, lon0, height_m, width_m, dy, dx, rows, cols",
    [
        # The issue's cases: 552 m x 897 m on the equator at 23 m (24 and 39 spacings: every
        # side on the lattice, 25 x 40 = 1000 points), 560 m x 985 m near Galway at 23 m x
        # 25 m (floor(24.3) + 1 = 25 rows, floor(39.4) + 1 = 40 columns).
        (0.0, 10.0, 552.0, 897.0, 23.0, 23.0, 25, 40),
        (53.2781933786, -9.0671226391, 560.0, 985.0, 23.0, 25.0, 25, 40),
    ],
)
def test_issue_rectangles_are_not_ragged(lat0, lon0, height_m, width_m, dy, dx, rows, cols):
    grid = waypoint_grid(SurveyPolygon.from_latlon(_lonlat_rectangle(lat0, lon0, height_m, width_m)), dy, dx)
    assert grid.n_points == rows * cols


def test_boundary_tolerance_is_settable():
    # A meridian edge leans by about 6 cm over 560 m near Galway: a 1 micrometre
    # tolerance loses part of the first column, the default keeps it all.
    corners = _lonlat_rectangle(53.2781933786, -9.0671226391, 560.0, 985.0)
    polygon = SurveyPolygon.from_latlon(corners)
    assert waypoint_grid(polygon, 23, 25, tolerance_m=1e-6).n_points < 1000
    assert waypoint_grid(polygon, 23, 25).n_points == 1000
    assert boundary_tolerance(23, 25) == pytest.approx(0.115)
    with pytest.raises(ValueError, match="tolerance_m must be positive and finite, got 0"):
        waypoint_grid(polygon, 23, 25, tolerance_m=0)
