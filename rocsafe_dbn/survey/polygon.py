"""Survey polygons: read, validate and project the area a waypoint grid covers.

A polygon has one exterior ring and any number of holes, in one of two coordinate
systems (:class:`CRS`):

- ``PLANAR``: ``(x, y)`` in metres on a plane, ``x`` east and ``y`` north;
- ``WGS84``: ``(lon, lat)`` in degrees, the GeoJSON order (RFC 7946). The
  :meth:`SurveyPolygon.from_latlon` constructor takes ``(lat, lon)`` pairs instead,
  the source's order.

A WGS84 polygon is mapped to local metres by an azimuthal-equidistant projection
centred on its bounding box (:mod:`rocsafe_dbn.survey.geodesy`), and its edges are
straight lines *in that projection*: geodesics to within a millimetre for areas a few
kilometres across. (Straight lines in longitude/latitude, which RFC 7946 describes,
bow away from geodesics: by about 0.65 m over a 5 km east-west edge at 53 degrees.)
Rings that cross the antimeridian or wind around a pole are refused, as are areas
reaching more than :data:`MAX_WGS84_RADIUS_M` from their centre.
"""

from __future__ import annotations

import enum
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from typing import Any, TypeVar

import numpy as np
import shapely
import shapely.validation

from rocsafe_dbn.survey.geodesy import LocalProjection

T = TypeVar("T")

#: Largest distance (metres) from the projection centre to a WGS84 vertex. Beyond it
#: the projection's scale error, about ``(d / R)**2 / 6``, passes 4e-5 (1 mm per 25 m).
MAX_WGS84_RADIUS_M = 100_000.0


class CRS(enum.Enum):
    """Coordinate system of a polygon or a set of waypoints."""

    PLANAR = "planar"
    WGS84 = "WGS84"


def _ring_array(ring: Any, name: str) -> np.ndarray:
    if isinstance(ring, np.ndarray):
        if ring.dtype.kind not in "iuf":
            raise ValueError(f"{name} ring: coordinates must be numbers, got an array of "
                             f"{ring.dtype}")
    elif isinstance(ring, Sequence) and not isinstance(ring, str):
        # NumPy would read "53.2" as 53.2: a coordinate given as text is a mistake upstream.
        for k, position in enumerate(ring):
            if isinstance(position, Sequence) and not isinstance(position, str) and not all(
                    isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
                    for v in position):
                raise ValueError(f"{name} ring, position {k}: coordinates must be numbers, got "
                                 f"{list(position)!r}")
    try:
        array = np.array(ring, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} ring must be a sequence of coordinate pairs, got {ring!r}"
        ) from None
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(
            f"{name} ring must be a sequence of coordinate pairs, got an array of shape {array.shape}"
        )
    return array


# A ring whose area is below this fraction of its bounding box's is a line drawn twice (the
# vertices' rounding, about 1e-16 of the coordinates, gives such rings 1e-12 of their box),
# not an area: a real sliver 1e-9 of its box is a metre-wide strip a million metres long.
DEGENERATE_AREA = 1e-9


def _collinear(ring: np.ndarray) -> bool:
    # The largest triangle (vertex 0, i, i+1) against the bounding box: unsigned, so that a
    # self-intersecting ring (whose signed area may cancel) goes on to the validity check.
    d = ring - ring[0]
    cross = d[1:-1, 0] * d[2:, 1] - d[1:-1, 1] * d[2:, 0]
    box = float(np.ptp(d[:, 0])) * float(np.ptp(d[:, 1]))
    return box == 0.0 or bool(0.5 * np.abs(cross).max() <= DEGENERATE_AREA * box)


def _check_ring(ring: np.ndarray, name: str, crs: CRS) -> np.ndarray:
    """Validate one ring; return it open (no closing vertex), read-only."""
    for i, vertex in enumerate(ring):
        if not np.isfinite(vertex).all():
            raise ValueError(f"{name} vertex {i} is not finite: {tuple(vertex.tolist())}")
    if crs is CRS.WGS84:
        for i, (lon, lat) in enumerate(ring.tolist()):
            if not -90.0 <= lat <= 90.0:
                raise ValueError(
                    f"{name} vertex {i} has latitude {lat!r}, outside [-90, 90] "
                    f"(vertex (lon, lat) = ({lon!r}, {lat!r}); for x/y metres use the planar CRS)"
                )
            if not -180.0 <= lon <= 180.0:
                raise ValueError(
                    f"{name} vertex {i} has longitude {lon!r}, outside [-180, 180] "
                    f"(vertex (lon, lat) = ({lon!r}, {lat!r}); for x/y metres use the planar CRS)"
                )
    if len(ring) > 1 and (ring[0] == ring[-1]).all():
        ring = ring[:-1]
    distinct = len(np.unique(ring, axis=0)) if len(ring) else 0
    if distinct < 3:
        raise ValueError(
            f"{name} ring has {distinct} distinct vertices; a polygon needs at least 3"
        )
    if crs is CRS.WGS84:
        lon = ring[:, 0].tolist()
        jumps = np.abs(np.diff(lon + lon[:1]))
        if (jumps >= 180.0).any():
            i = int(np.argmax(jumps >= 180.0))
            j = (i + 1) % len(ring)
            raise ValueError(
                f"polygon spans the antimeridian or winds around a pole: {name} vertices {i} and "
                f"{j} have longitudes {lon[i]!r} and {lon[j]!r} (a jump of {jumps[i]:.6g} degrees); "
                "split it at 180 degrees of longitude"
            )
    if _collinear(ring):
        raise ValueError(f"{name} ring has zero area: its {len(ring)} vertices are collinear")
    ring = np.ascontiguousarray(ring)
    ring.setflags(write=False)
    return ring


def _explain(polygon: shapely.Polygon) -> str:
    return shapely.validation.explain_validity(polygon)


@dataclass(frozen=True, eq=False)
class SurveyPolygon:
    """A validated polygon with holes, and its shape in local planar metres.

    Attributes
    ----------
    exterior:
        ``(n, 2)`` float array, ``n >= 3``, the exterior ring without its closing
        vertex: ``(x, y)`` metres for ``PLANAR``, ``(lon, lat)`` degrees for ``WGS84``.
    holes:
        Tuple of ``(m, 2)`` arrays, the interior rings, same convention.
    crs:
        Coordinate system of the rings.
    projection:
        For ``WGS84``, the local azimuthal-equidistant projection centred on the
        bounding box of the exterior ring; ``None`` for ``PLANAR``.
    local_shape:
        The polygon as a :class:`shapely.Polygon` in local metres (``x`` east, ``y``
        north): the rings themselves for ``PLANAR``, projected for ``WGS84``.

    Raises
    ------
    ValueError
        On a ring that is not ``(n, 2)``, a non-finite vertex, a latitude outside
        ``[-90, 90]`` or longitude outside ``[-180, 180]``, fewer than three distinct
        vertices, a ring crossing the antimeridian, an invalid (for example
        self-intersecting) polygon, collinear vertices, or a WGS84 polygon reaching farther
        than :data:`MAX_WGS84_RADIUS_M` from its centre.

    Examples
    --------
    >>> square = SurveyPolygon.planar([(0, 0), (10, 0), (10, 10), (0, 10)])
    >>> square.local_shape.area
    100.0
    """

    exterior: np.ndarray
    holes: tuple[np.ndarray, ...] = ()
    crs: CRS = CRS.PLANAR
    projection: LocalProjection | None = field(init=False)
    local_shape: shapely.Polygon = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.crs, CRS):
            raise ValueError(f"crs must be a CRS member, got {self.crs!r}")
        exterior = _check_ring(_ring_array(self.exterior, "exterior"), "exterior", self.crs)
        if isinstance(self.holes, np.ndarray) or not isinstance(self.holes, Sequence):
            raise ValueError(f"holes must be a sequence of rings, got {type(self.holes).__name__}")
        holes = tuple(
            _check_ring(_ring_array(hole, f"hole {k}"), f"hole {k}", self.crs)
            for k, hole in enumerate(self.holes)
        )
        shape = shapely.Polygon(exterior, holes)
        if not shape.is_valid:
            raise ValueError(f"polygon is not valid: {_explain(shape)}")

        projection: LocalProjection | None = None
        local = shape
        if self.crs is CRS.WGS84:
            projection = LocalProjection.centred_on(exterior[:, 0], exterior[:, 1])
            x, y = projection.to_local(exterior[:, 0], exterior[:, 1])
            radius = float(np.hypot(x, y).max())
            if radius > MAX_WGS84_RADIUS_M:
                raise ValueError(
                    f"polygon reaches {radius / 1000:.1f} km from its centre "
                    f"(lat {projection.lat_0:.6f}, lon {projection.lon_0:.6f}); WGS84 grids are "
                    f"limited to {MAX_WGS84_RADIUS_M / 1000:.0f} km so that spacings and edges "
                    "stay accurate; split the area"
                )
            local_holes = [np.column_stack(projection.to_local(h[:, 0], h[:, 1])) for h in holes]
            local = shapely.Polygon(np.column_stack([x, y]), local_holes)
            if not local.is_valid:
                raise ValueError(f"polygon is not valid in local metres: {_explain(local)}")
        shapely.prepare(local)

        object.__setattr__(self, "exterior", exterior)
        object.__setattr__(self, "holes", holes)
        object.__setattr__(self, "projection", projection)
        object.__setattr__(self, "local_shape", local)

    @classmethod
    def planar(
        cls, exterior: Sequence[Sequence[float]], holes: Sequence[Sequence[Sequence[float]]] = ()
    ) -> SurveyPolygon:
        """A polygon in planar ``(x, y)`` metres."""
        return cls(exterior=exterior, holes=tuple(holes), crs=CRS.PLANAR)  # type: ignore[arg-type]

    @classmethod
    def from_lonlat(
        cls, exterior: Sequence[Sequence[float]], holes: Sequence[Sequence[Sequence[float]]] = ()
    ) -> SurveyPolygon:
        """A WGS84 polygon from ``(lon, lat)`` pairs in degrees (GeoJSON order)."""
        return cls(exterior=exterior, holes=tuple(holes), crs=CRS.WGS84)  # type: ignore[arg-type]

    @classmethod
    def from_latlon(
        cls, exterior: Sequence[Sequence[float]], holes: Sequence[Sequence[Sequence[float]]] = ()
    ) -> SurveyPolygon:
        """A WGS84 polygon from ``(lat, lon)`` pairs in degrees (the source's order)."""
        swapped = [_ring_array(exterior, "exterior")[:, ::-1]]
        swapped += [_ring_array(h, f"hole {k}")[:, ::-1] for k, h in enumerate(holes)]
        return cls(exterior=swapped[0], holes=tuple(swapped[1:]), crs=CRS.WGS84)

    @property
    def shape(self) -> shapely.Polygon:
        """The polygon in its own coordinates (metres, or lon/lat degrees)."""
        return shapely.Polygon(self.exterior, list(self.holes))


# --- GeoJSON -----------------------------------------------------------------------------

_WGS84_CRS_NAMES = {"urn:ogc:def:crs:ogc:1.3:crs84", "epsg:4326", "urn:ogc:def:crs:epsg::4326"}


def _crs_of(document: Mapping[str, Any], crs: CRS | None) -> CRS:
    declared = document.get("crs")
    file_crs: CRS | None = None
    if isinstance(declared, str):
        # This package's own foreign member ("planar" or "WGS84").
        try:
            file_crs = CRS(declared)
        except ValueError:
            raise ValueError(
                f'GeoJSON "crs" must be "planar" or "WGS84", got {declared!r}'
            ) from None
    elif isinstance(declared, Mapping):
        name = str(declared.get("properties", {}).get("name", "")).lower()
        file_crs = CRS.WGS84 if name in _WGS84_CRS_NAMES else None
        if file_crs is None and crs is None:
            raise ValueError(
                f"GeoJSON declares crs {name!r}, which is not WGS84; for x/y metres read it "
                "with the planar CRS (--planar)"
            )
    if crs is None:
        return file_crs or CRS.WGS84
    if file_crs is not None and file_crs is not crs:
        raise ValueError(f"GeoJSON declares crs {file_crs.value}, but {crs.value} was asked for")
    return crs


def _polygon_rings(geometry: Mapping[str, Any]) -> list[Any]:
    kind = geometry.get("type")
    coordinates = geometry.get("coordinates")
    if kind == "MultiPolygon":
        if not isinstance(coordinates, list) or len(coordinates) != 1:
            count = len(coordinates) if isinstance(coordinates, list) else coordinates
            raise ValueError(f"a MultiPolygon must have exactly one part here, got {count}")
        coordinates = coordinates[0]
    if not isinstance(coordinates, list) or len(coordinates) == 0:
        raise ValueError(f"a {kind} needs at least an exterior ring, got {coordinates!r}")
    rings = []
    for k, ring in enumerate(coordinates):
        name = "exterior" if k == 0 else f"hole {k - 1}"
        if not isinstance(ring, list) or not all(isinstance(p, list) and len(p) >= 2 for p in ring):
            raise ValueError(f"{name} ring must be a list of [lon, lat] positions, got {ring!r}")
        # A third number in a position is an altitude: the survey is 2-D.
        rings.append([p[:2] for p in ring])
    return rings


def polygon_from_geojson(document: Mapping[str, Any], crs: CRS | None = None) -> SurveyPolygon:
    """The polygon of a GeoJSON object.

    Parameters
    ----------
    document:
        A parsed GeoJSON object: a ``Polygon``, a ``MultiPolygon`` with one part, a
        ``Feature`` holding one of these, or a ``FeatureCollection`` with exactly one
        such feature (features of other geometry types, for example a depot
        ``Point``, are ignored).
    crs:
        ``None`` to decide from the document: WGS84 ``(lon, lat)`` as RFC 7946 says,
        unless the top-level ``"crs"`` member is ``"planar"``. A ``crs`` that
        contradicts the document's own is an error.

    Returns
    -------
    SurveyPolygon

    Raises
    ------
    ValueError
        On any other GeoJSON type, no polygon or several, or an invalid polygon.
    """
    if not isinstance(document, Mapping):
        raise ValueError(f"GeoJSON must be an object, got {type(document).__name__}")
    crs = _crs_of(document, crs)
    kind = document.get("type")
    if kind == "FeatureCollection":
        features = document.get("features")
        if not isinstance(features, list):
            raise ValueError("a FeatureCollection needs a list of features")
        polygons = [
            f["geometry"]
            for f in features
            if isinstance(f, Mapping)
            and isinstance(f.get("geometry"), Mapping)
            and f["geometry"].get("type") in ("Polygon", "MultiPolygon")
        ]
        if len(polygons) != 1:
            raise ValueError(
                f"the FeatureCollection must hold exactly one Polygon feature, got {len(polygons)}"
            )
        geometry: Mapping[str, Any] = polygons[0]
    elif kind == "Feature":
        geometry = document.get("geometry")  # type: ignore[assignment]
        if not isinstance(geometry, Mapping):
            raise ValueError("the Feature has no geometry")
    else:
        geometry = document
    if geometry.get("type") not in ("Polygon", "MultiPolygon"):
        raise ValueError(
            f"expected a Polygon, a one-part MultiPolygon, a Feature or a FeatureCollection, "
            f"got GeoJSON type {geometry.get('type')!r}"
        )
    rings = _polygon_rings(geometry)
    return SurveyPolygon(exterior=rings[0], holes=tuple(rings[1:]), crs=crs)  # type: ignore[arg-type]


def read_polygon_geojson(path: str | PathLike[str], crs: CRS | None = None) -> SurveyPolygon:
    """Read the polygon of a GeoJSON file; see :func:`polygon_from_geojson`.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not JSON or holds no valid polygon.
    """
    return load_geojson(path, lambda document: polygon_from_geojson(document, crs=crs),
                        "; a polygon's coordinates are four levels deep")


def load_geojson(path: str | PathLike[str], parse: Callable[[Any], T], deep_hint: str = "") -> T:
    """``parse`` of a GeoJSON file's document, its refusals prefixed with the file's name.

    ``deep_hint`` ends the refusal of a document nested too deeply to read.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not JSON, or ``parse`` refuses it.
    """
    with open(path, encoding="utf-8") as handle:
        try:
            document = json.load(handle)
        except json.JSONDecodeError as error:
            raise ValueError(f"{path} is not valid JSON: {error}") from None
        except RecursionError:
            raise ValueError(f"{path}: its JSON is nested too deeply to read (thousands of "
                             f"levels){deep_hint}") from None
    try:
        return parse(document)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None


def polygon_to_geojson(polygon: SurveyPolygon) -> dict[str, Any]:
    """A GeoJSON ``Feature`` of the polygon (closed rings; ``"crs"`` foreign member)."""
    rings = [polygon.exterior, *polygon.holes]
    coordinates = [[*r.tolist(), r[0].tolist()] for r in rings]
    return {
        "type": "Feature",
        "crs": polygon.crs.value,
        "properties": {},
        "geometry": {"type": "Polygon", "coordinates": coordinates},
    }
