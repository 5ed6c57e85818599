"""Uniform waypoint grids over survey polygons.

Candidates form a lattice in local planar metres over the polygon's bounding box::

    x[col] = x0 + col * dx,    y[row] = y0 + row * dy,
    col = 0 .. n_cols - 1,     row = 0 .. n_rows - 1,

with ``n_cols = floor((x_max - x_min) / dx) + 1`` (and the same for rows). Where the
lattice sits (:class:`Anchor`): ``CORNER``, the source's method and the default, puts
``(x0, y0)`` at the bounding box's minimum corner, so the first row and the first column
lie on the bounding box, which touches the polygon, and the leftover
``(x_max - x_min) - (n_cols - 1) dx`` is a strip along the far (east and north) edges;
``CENTRE`` centres the lattice in the bounding box, ``x0 = x_min + leftover / 2``, so the
leftover is split between both edges and no point of the polygon is farther from a
waypoint than with the corner anchor's far strip (measured in ``docs/survey.md``).
A candidate is kept if the polygon *covers* it (inside or on the boundary, to within
``tolerance_m``), tested with shapely 2's vectorised ``contains_xy`` on the polygon
grown by the tolerance.

The boundary tolerance defaults to 0.5 % of the smaller spacing
(:data:`BOUNDARY_TOLERANCE_FRACTION`), not to a rounding-sized figure: the first
column lies *exactly* on the bounding box, and for a WGS84 polygon a meridian edge
leans in the local projection (meridians converge, by about
``height * offset * tan(lat) / R``: 6 cm over a 560 m edge 490 m from the centre at
53 degrees N), so a micrometre tolerance drops part of the first column of a plain
lon/lat rectangle. A point that close to the boundary is on it for survey purposes. Kept points are numbered row-major: by row (south to north),
then by column (west to east).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import shapely

from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.survey.geodesy import LocalProjection
from rocsafe_dbn.survey.polygon import CRS, SurveyPolygon

#: Default cap on the number of waypoints a grid may have.
DEFAULT_MAX_POINTS = 20_000_000

#: Memory one kept waypoint costs, all arrays of a grid together (local x/y, row/col, lon/lat,
#: and the chunks' temporaries), for the size check before allocating.
BYTES_PER_POINT = 64
#: The candidate lattice may hold at most this many times ``max_points`` candidates
#: (a thin diagonal polygon keeps few of its bounding box's candidates).
MAX_CANDIDATES_PER_POINT = 10

#: Default boundary tolerance as a fraction of the smaller spacing: points this close
#: outside the polygon count as on its boundary (see the module docstring).
BOUNDARY_TOLERANCE_FRACTION = 0.005

class Anchor(enum.Enum):
    """Where the candidate lattice sits in the polygon's bounding box (module docstring)."""

    CORNER = "corner"  # the source's method: cell (0, 0) at the minimum corner
    CENTRE = "centre"  # centred: the leftover strip split between both edges

    @classmethod
    def parse(cls, value: Anchor | str) -> Anchor:
        """``value`` as an :class:`Anchor` (``"center"`` is accepted for ``"centre"``)."""
        if isinstance(value, cls):
            return value
        if isinstance(value, str) and value.lower() in ("corner", "centre", "center"):
            return cls.CENTRE if value.lower() != "corner" else cls.CORNER
        raise ValueError(f"anchor must be 'corner' or 'centre', got {value!r}")


# Candidates tested per call of contains_xy: bounds the temporary memory.
_CHUNK = 1 << 20


@dataclass(frozen=True, eq=False)
class WaypointGrid:
    """The waypoints of a polygon on a uniform lattice.

    Attributes
    ----------
    cells:
        ``(N, 2)`` int64 array, the ``(row, col)`` lattice index of every waypoint;
        ``row`` counts ``dy`` steps north (``y``), ``col`` counts ``dx`` steps east (``x``).
        Waypoints are ordered row-major, so waypoint ``i`` is cell ``i`` of :meth:`to_grid`.
    xy:
        ``(N, 2)`` float array, ``(x, y)`` of every waypoint in local planar metres
        (``x`` east, ``y`` north): the polygon's own coordinates for ``PLANAR``, the
        azimuthal-equidistant :attr:`projection` for ``WGS84``.
    lonlat:
        ``(N, 2)`` float array, ``(lon, lat)`` degrees for ``WGS84``; ``None`` for ``PLANAR``.
    spacing:
        ``(dy, dx)`` in metres: north-south step between rows, east-west step between columns.
    origin:
        ``(x, y)`` local metres of lattice cell ``(0, 0)``: the bounding box's minimum
        corner for :attr:`Anchor.CORNER`, half the leftover inside it for :attr:`Anchor.CENTRE`.
    shape:
        ``(n_rows, n_cols)`` of the candidate lattice over the bounding box.
    crs:
        Coordinate system of the polygon the grid was laid over.
    projection:
        The local projection for ``WGS84`` (convert a depot's lon/lat with
        ``projection.to_local``); ``None`` for ``PLANAR``.
    """

    cells: np.ndarray
    xy: np.ndarray
    lonlat: np.ndarray | None
    spacing: tuple[float, float]
    origin: tuple[float, float]
    shape: tuple[int, int]
    crs: CRS
    projection: LocalProjection | None

    def __post_init__(self) -> None:
        n = len(self.cells)
        if self.cells.shape != (n, 2) or self.xy.shape != (n, 2):
            raise ValueError(
                f"cells and xy must both be (N, 2), got {self.cells.shape} and {self.xy.shape}"
            )
        if (self.crs is CRS.WGS84) != (self.lonlat is not None and self.projection is not None):
            raise ValueError("lonlat and projection are given exactly when the crs is WGS84")
        if self.lonlat is not None and self.lonlat.shape != (n, 2):
            raise ValueError(f"lonlat must be ({n}, 2), got {self.lonlat.shape}")
        for array in (self.cells, self.xy, self.lonlat):
            if array is not None:
                array.setflags(write=False)

    @property
    def n_points(self) -> int:
        """Number of waypoints ``N``."""
        return len(self.cells)

    def __len__(self) -> int:
        return self.n_points

    def lattice_xy(self, cells: np.ndarray) -> np.ndarray:
        """Local ``(x, y)`` metres of lattice cells.

        Parameters
        ----------
        cells:
            Int array of shape ``S + (2,)``, ``(row, col)`` pairs.

        Returns
        -------
        numpy.ndarray
            Float array of shape ``S + (2,)``: ``origin + (col * dx, row * dy)``.
        """
        cells = np.asarray(cells)
        dy, dx = self.spacing
        return np.stack(
            [self.origin[0] + cells[..., 1] * dx, self.origin[1] + cells[..., 0] * dy], axis=-1
        )

    def to_grid(self) -> Grid:
        """The waypoints as a search-model :class:`~rocsafe_dbn.models.grid.Grid`.

        Cell ``i`` of the grid is waypoint ``i``; its coordinates are ``(row, col)``
        in cell units, so one cell unit is ``dy`` north-south and ``dx`` east-west.
        """
        return Grid.from_cells([tuple(c) for c in self.cells.tolist()])


def _check_spacing(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"spacing {name} must be a number of metres, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"spacing {name} must be positive and finite (metres), got {value!r}")
    return value


def boundary_tolerance(dy: float, dx: float) -> float:
    """The default boundary tolerance for spacings ``dy``, ``dx``: 0.5 % of the smaller
    (:data:`BOUNDARY_TOLERANCE_FRACTION`), metres.

    >>> boundary_tolerance(23, 25)
    0.115
    """
    return BOUNDARY_TOLERANCE_FRACTION * min(float(dy), float(dx))


def waypoint_grid(
    polygon: SurveyPolygon,
    dy: float,
    dx: float,
    *,
    max_points: int = DEFAULT_MAX_POINTS,
    max_memory_gib: float = 8.0,
    tolerance_m: float | None = None,
    anchor: Anchor | str = "corner",
) -> WaypointGrid:
    """The uniformly spaced waypoints inside a polygon or on its boundary.

    Parameters
    ----------
    polygon:
        The survey area.
    dy, dx:
        Spacing in metres: ``dy`` between rows (north-south, ``y``), ``dx`` between
        columns (east-west, ``x``). For ``WGS84`` they are distances on the WGS84
        ellipsoid: the lattice is laid in the polygon's local azimuthal-equidistant
        plane, so the geodesic distance between two neighbouring waypoints equals
        ``dy`` or ``dx`` up to the projection's scale error ``(d / R)**2 / 6``
        (``d`` the distance from the centre, ``R`` the Earth's radius; measured with
        ``pyproj.Geod.inv``: at most 0.65 micrometre per 25 m step over a 5 km square,
        see the tests). The grid
        axes are true north and east at the projection centre and turn away from them
        by the meridian convergence, about ``delta_lon * sin(lat)`` (0.03 degrees
        2.5 km east of the centre at latitude 53 degrees).
    max_points:
        Refuse grids expected to hold more waypoints than this (estimated as
        ``area / (dx * dy)`` before anything is allocated), or whose candidate lattice
        exceeds ``MAX_CANDIDATES_PER_POINT * max_points``.
    max_memory_gib:
        Refuse grids whose waypoints would need more memory than this (``BYTES_PER_POINT``
        per expected waypoint), whatever ``max_points`` allows.
    tolerance_m:
        Points at most this far outside the polygon (metres) count as on its boundary;
        ``None`` (the default) for :func:`boundary_tolerance` ``(dy, dx)``, 0.5 % of the
        smaller spacing.
    anchor:
        Where the lattice sits in the bounding box (:class:`Anchor` or its value):
        ``"corner"`` (the default, the source's method: cell ``(0, 0)`` at the minimum
        corner) or ``"centre"`` (the lattice centred, the leftover split between both
        edges, which leaves less of the boundary uncovered).

    Returns
    -------
    WaypointGrid

    Raises
    ------
    ValueError
        If a spacing is not a positive finite number, ``max_points`` or ``tolerance_m``
        is not positive, the grid would be too large, or no lattice point falls in the
        polygon.

    Examples
    --------
    A 100 m x 50 m rectangle at 10 m spacing: 6 rows x 11 columns, boundary included.

    >>> rectangle = SurveyPolygon.planar([(0, 0), (100, 0), (100, 50), (0, 50)])
    >>> grid = waypoint_grid(rectangle, dy=10, dx=10)
    >>> grid.n_points, grid.shape
    (66, (6, 11))
    """
    if not isinstance(polygon, SurveyPolygon):
        raise ValueError(f"polygon must be a SurveyPolygon, got {type(polygon).__name__}")
    dy = _check_spacing("dy", dy)
    dx = _check_spacing("dx", dx)
    if (
        isinstance(max_points, bool)
        or not isinstance(max_points, (int, np.integer))
        or max_points < 1
    ):
        raise ValueError(f"max_points must be a positive integer, got {max_points!r}")
    if tolerance_m is None:
        tolerance_m = boundary_tolerance(dy, dx)
    if not (
        isinstance(tolerance_m, (int, float))
        and not isinstance(tolerance_m, bool)
        and math.isfinite(tolerance_m)
        and tolerance_m > 0
    ):
        raise ValueError(f"tolerance_m must be positive and finite, got {tolerance_m!r}")

    anchor = Anchor.parse(anchor)
    local = polygon.local_shape
    x_min, y_min, x_max, y_max = local.bounds
    # Floats first: a tiny spacing over a big box must not build a huge int silently.
    cols_f = math.floor((x_max - x_min + tolerance_m) / dx) + 1.0
    rows_f = math.floor((y_max - y_min + tolerance_m) / dy) + 1.0
    expected = local.area / (dx * dy)
    candidates_f = rows_f * cols_f
    if expected > max_points:
        raise ValueError(
            f"the grid would have about {expected:.4g} points ({rows_f:.0f} rows x "
            f"{cols_f:.0f} columns of candidates), more than max_points={max_points}; "
            "use a larger spacing or raise max_points"
        )
    if expected * BYTES_PER_POINT > max_memory_gib * 2**30:
        raise ValueError(
            f"the grid would have about {expected:.4g} points, about "
            f"{expected * BYTES_PER_POINT / 2**30:.3g} GiB, more than max_memory_gib="
            f"{max_memory_gib:g}; use a larger spacing or raise the memory limit (--max-memory)"
        )
    if candidates_f > MAX_CANDIDATES_PER_POINT * max_points:
        raise ValueError(
            f"the grid's bounding box holds {candidates_f:.4g} candidates ({rows_f:.0f} rows x "
            f"{cols_f:.0f} columns) for about {expected:.4g} points, more than "
            f"{MAX_CANDIDATES_PER_POINT} x max_points={max_points}; use a larger spacing or "
            "raise max_points"
        )
    n_rows, n_cols = int(rows_f), int(cols_f)
    x0, y0 = float(x_min), float(y_min)
    if anchor is Anchor.CENTRE:
        # Half the leftover on each side (it is within -tolerance_m of 0 at the least).
        x0 += 0.5 * ((x_max - x_min) - (n_cols - 1) * dx)
        y0 += 0.5 * ((y_max - y_min) - (n_rows - 1) * dy)

    grown = local.buffer(tolerance_m, quad_segs=4)
    shapely.prepare(grown)
    col_x = x0 + np.arange(n_cols) * dx
    rows_per_chunk = max(1, _CHUNK // n_cols)
    kept_rows: list[np.ndarray] = []
    kept_cols: list[np.ndarray] = []
    for r0 in range(0, n_rows, rows_per_chunk):
        r1 = min(n_rows, r0 + rows_per_chunk)
        row_y = y0 + np.arange(r0, r1) * dy
        inside = shapely.contains_xy(
            grown, np.tile(col_x, r1 - r0), np.repeat(row_y, n_cols)
        ).reshape(r1 - r0, n_cols)
        r, c = np.nonzero(inside)
        kept_rows.append(r + r0)
        kept_cols.append(c)
    cells = np.column_stack([np.concatenate(kept_rows), np.concatenate(kept_cols)]).astype(np.int64)
    if len(cells) == 0:
        raise ValueError(
            f"no lattice point at spacing dy={dy!r}, dx={dx!r} m falls inside the polygon "
            f"(bounding box {x_max - x_min:.6g} m x {y_max - y_min:.6g} m); use a smaller spacing"
        )
    xy = np.column_stack([x0 + cells[:, 1] * dx, y0 + cells[:, 0] * dy])
    lonlat = None
    if polygon.projection is not None:
        lonlat = np.column_stack(polygon.projection.to_lonlat(xy[:, 0], xy[:, 1]))
    return WaypointGrid(
        cells=cells,
        xy=xy,
        lonlat=lonlat,
        spacing=(dy, dx),
        origin=(x0, y0),
        shape=(n_rows, n_cols),
        crs=polygon.crs,
        projection=polygon.projection,
    )


# A depot farther than this from every waypoint is taken for a typing mistake (latitude
# and longitude swapped): ``rocsafe-dbn plan``, a search's [[drone]] depot and the app.
DEPOT_MAX_M = 50_000.0


def nearest_waypoint(grid: WaypointGrid, lat: float, lon: float) -> tuple[int, float, tuple[float, float]]:
    """The waypoint of a WGS84 grid nearest ``(lat, lon)``.

    Parameters
    ----------
    grid:
        A grid laid over a WGS84 polygon (it has a :attr:`~WaypointGrid.projection`).
    lat, lon:
        Degrees.

    Returns
    -------
    tuple
        ``(index, distance_m, (x, y))``: the waypoint's index (its search cell), its distance
        in the grid's local metres, and the point in those metres.

    Raises
    ------
    ValueError
        ``lat``/``lon`` are not degrees, or the grid is planar.
    """
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ValueError(f"must be [lat, lon] in degrees (latitude first), got {[lat, lon]}")
    if grid.projection is None:
        raise ValueError("a [lat, lon] needs WGS84 (lon/lat) points, got planar ones")
    x, y = grid.projection.to_local(lon, lat)
    distances = np.hypot(grid.xy[:, 0] - x, grid.xy[:, 1] - y)
    k = int(np.argmin(distances))
    return k, float(distances[k]), (float(x), float(y))
