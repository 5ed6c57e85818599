"""Waypoint files: GeoJSON (read and write) and CSV (write).

The GeoJSON is a ``FeatureCollection`` of ``Point`` features, ``[lon, lat]`` for WGS84
(RFC 7946 order) or ``[x, y]`` metres for planar grids, each with properties
``{"index": i, "row": r, "col": c}``. Top-level foreign members carry the lattice::

    "crs": "WGS84" | "planar",
    "spacing_m": [dy, dx],
    "origin_m": [x0, y0],            local metres of cell (0, 0)
    "lattice_shape": [n_rows, n_cols],
    "projection": {"proj": "aeqd", "datum": "WGS84", "lat_0": ..., "lon_0": ...}   (WGS84 only)

:func:`read_points_geojson` rebuilds the :class:`~rocsafe_dbn.survey.grid.WaypointGrid`
from it; every member but ``lattice_shape`` is required.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from os import PathLike
from typing import Any, cast

import numpy as np

from rocsafe_dbn.survey.geodesy import LocalProjection
from rocsafe_dbn.survey.grid import WaypointGrid
from rocsafe_dbn.survey.polygon import CRS, load_geojson

#: Largest distance (metres) allowed between a point read from a file and its lattice
#: position ``origin + (col * dx, row * dy)``; a larger one means the file was edited.
LATTICE_MISMATCH_M = 1e-3
#: Largest row or column index a points file may give (far beyond any survey's lattice).
MAX_LATTICE_INDEX = 2**31 - 1


def points_to_geojson(grid: WaypointGrid) -> dict[str, Any]:
    """The waypoints as a GeoJSON ``FeatureCollection`` (see the module docstring)."""
    coordinates = grid.lonlat if grid.lonlat is not None else grid.xy
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": point},
            "properties": {"index": i, "row": r, "col": c},
        }
        for i, (point, (r, c)) in enumerate(zip(coordinates.tolist(), grid.cells.tolist()))
    ]
    document: dict[str, Any] = {
        "type": "FeatureCollection",
        "crs": grid.crs.value,
        "spacing_m": list(grid.spacing),
        "origin_m": list(grid.origin),
        "lattice_shape": list(grid.shape),
    }
    if grid.projection is not None:
        document["projection"] = {
            "proj": "aeqd",
            "datum": "WGS84",
            "lat_0": grid.projection.lat_0,
            "lon_0": grid.projection.lon_0,
        }
    document["features"] = features
    return document


def write_points_geojson(grid: WaypointGrid, path: str | PathLike[str]) -> None:
    """Write the waypoints to a GeoJSON file (see :func:`points_to_geojson`)."""
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(points_to_geojson(grid), handle)
        handle.write("\n")


def _pair(document: Mapping[str, Any], key: str, positive: bool) -> tuple[float, float]:
    value = document.get(key)
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        and all(math.isfinite(v) and (v > 0 or not positive) for v in value)
    )
    if not ok:
        kind = "two positive numbers" if positive else "two finite numbers"
        raise ValueError(f'points GeoJSON member "{key}" must be {kind}, got {value!r}')
    pair = cast(list[float], value)
    return float(pair[0]), float(pair[1])


def points_from_geojson(document: Mapping[str, Any]) -> WaypointGrid:
    """Rebuild a waypoint grid from a parsed points GeoJSON document.

    Parameters
    ----------
    document:
        A ``FeatureCollection`` as written by :func:`points_to_geojson`. Features are
        taken in the order of their ``index`` property, which must run over
        ``0 .. N-1``.

    Returns
    -------
    WaypointGrid
        With ``xy`` at the exact lattice positions ``origin + (col * dx, row * dy)``;
        ``shape`` from ``lattice_shape``, or the cells' extents without it.

    Raises
    ------
    ValueError
        On a missing or malformed member, a feature that is not a ``Point`` with
        integer ``index``, ``row`` and ``col``, repeated indices or cells, or a point
        more than :data:`LATTICE_MISMATCH_M` from its lattice position.
    """
    if not isinstance(document, Mapping) or document.get("type") != "FeatureCollection":
        kind = document.get("type") if isinstance(document, Mapping) else type(document).__name__
        raise ValueError(f"a points file must be a GeoJSON FeatureCollection, got {kind!r}")
    try:
        crs = CRS(document.get("crs"))
    except ValueError:
        raise ValueError(
            f'points GeoJSON member "crs" must be "WGS84" or "planar", got {document.get("crs")!r}'
        ) from None
    dy, dx = _pair(document, "spacing_m", positive=True)
    features = document.get("features")
    if not isinstance(features, list) or len(features) == 0:
        raise ValueError("the points file has no features")

    n = len(features)
    coords = np.empty((n, 2))
    cells = np.empty((n, 2), dtype=np.int64)
    seen = np.zeros(n, dtype=bool)
    for k, feature in enumerate(features):
        geometry = feature.get("geometry") if isinstance(feature, Mapping) else None
        properties = feature.get("properties") if isinstance(feature, Mapping) else None
        point = geometry.get("coordinates") if isinstance(geometry, Mapping) else None
        if (
            not isinstance(geometry, Mapping)
            or geometry.get("type") != "Point"
            or not isinstance(point, list)
            or len(point) < 2
        ):
            raise ValueError(f"feature {k} is not a GeoJSON Point")
        if not isinstance(properties, Mapping):
            raise ValueError(f"feature {k} has no properties")
        raw = [properties.get(name) for name in ("index", "row", "col")]
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in raw):
            raise ValueError(
                f"feature {k} needs non-negative integer index, row and col, got {properties!r}"
            )
        i, r, c = cast(list[int], raw)
        if i >= n or seen[i]:
            raise ValueError(f"feature {k} has index {i}: indices must be 0..{n - 1}, each once")
        for name, value in (("row", r), ("col", c)):
            if value > MAX_LATTICE_INDEX:
                raise ValueError(f"feature {k}: property {name!r} = {value} is too large (a "
                                 f"lattice index is at most {MAX_LATTICE_INDEX})")
        seen[i] = True
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in point[:2]):
            raise ValueError(f"feature {k} has non-numeric coordinates {point!r}")
        try:
            coords[i] = point[:2]
        except OverflowError:
            raise ValueError(f"feature {k} has a coordinate too large for a number: "
                             f"{point[:2]!r}") from None
        cells[i] = (r, c)
    if len(np.unique(cells, axis=0)) != n:
        raise ValueError("the points file lists a (row, col) cell twice")
    if not np.isfinite(coords).all():
        raise ValueError("the points file has a non-finite coordinate")

    origin = _pair(document, "origin_m", positive=False)
    projection: LocalProjection | None = None
    lonlat: np.ndarray | None = None
    local = coords
    if crs is CRS.WGS84:
        lonlat = coords
        spec = document.get("projection")
        lat_0 = spec.get("lat_0") if isinstance(spec, Mapping) else None
        lon_0 = spec.get("lon_0") if isinstance(spec, Mapping) else None
        if not (
            isinstance(spec, Mapping)
            and spec.get("proj") == "aeqd"
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lat_0, lon_0))
        ):
            raise ValueError(
                f'points GeoJSON "projection" must be an aeqd projection with lat_0 and lon_0, '
                f"got {spec!r}"
            )
        projection = LocalProjection(lat_0=float(lat_0), lon_0=float(lon_0))  # type: ignore[arg-type]
        local = np.column_stack(projection.to_local(lonlat[:, 0], lonlat[:, 1]))

    xy = np.asarray(origin) + cells[:, ::-1] * np.array([dx, dy])
    miss = np.hypot(*(local - xy).T)
    worst = int(np.argmax(miss))
    if miss[worst] > LATTICE_MISMATCH_M:
        raise ValueError(
            f"point {worst} (row {cells[worst, 0]}, col {cells[worst, 1]}) lies "
            f"{miss[worst]:.6g} m from its lattice position; the file does not match "
            f"spacing_m {[dy, dx]} and origin_m {list(origin)}"
        )
    shape = document.get("lattice_shape")
    if isinstance(shape, list) and len(shape) == 2 and all(isinstance(v, int) for v in shape):
        if (cells >= np.asarray(shape)).any():
            raise ValueError(f"a cell lies outside lattice_shape {shape}")
        lattice_shape = (int(shape[0]), int(shape[1]))
    else:
        lattice_shape = (int(cells[:, 0].max()) + 1, int(cells[:, 1].max()) + 1)
    return WaypointGrid(
        cells=cells,
        xy=xy,
        lonlat=lonlat,
        spacing=(dy, dx),
        origin=origin,
        shape=lattice_shape,
        crs=crs,
        projection=projection,
    )


def read_points_geojson(path: str | PathLike[str]) -> WaypointGrid:
    """Read a points GeoJSON file written by :func:`write_points_geojson`.

    See :func:`points_from_geojson` for what is checked.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is not JSON or not a valid points file.
    """
    return load_geojson(path, points_from_geojson)


def write_points_csv(grid: WaypointGrid, path: str | PathLike[str]) -> None:
    """Write the waypoints to CSV.

    Columns are ``index,row,col,lat,lon`` for WGS84 grids (degrees) and
    ``index,row,col,x,y`` for planar grids (metres); floats are written with
    ``repr``, so they read back exactly.
    """
    if grid.lonlat is not None:
        header = ["index", "row", "col", "lat", "lon"]
        values = grid.lonlat[:, ::-1]
    else:
        header = ["index", "row", "col", "x", "y"]
        values = grid.xy
    with open(path, "w", encoding="utf-8", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(
            [i, r, c, repr(a), repr(b)]
            for i, ((r, c), (a, b)) in enumerate(zip(grid.cells.tolist(), values.tolist()))
        )
