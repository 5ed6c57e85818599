"""Local planar metres for WGS84 polygons: an azimuthal-equidistant projection.

A survey area a few kilometres across is mapped to a plane with the ellipsoidal
azimuthal-equidistant projection (PROJ ``aeqd``) centred on the area. Distances and
azimuths from the centre are exact on the WGS84 ellipsoid; any other distance is
stretched by the tangential scale factor, about ``1 + (d / R)**2 / 6`` at distance
``d`` from the centre (``R`` the Earth's radius): a relative error of ``1e-7`` at
5 km and ``4e-5`` at 100 km. Axes: ``x`` east, ``y`` north at the centre, in metres.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pyproj
from numpy.typing import ArrayLike

#: Ellipsoid of every geodesic computation in the survey package.
GEOD = pyproj.Geod(ellps="WGS84")


# Arrays at least this long are transformed in parallel threads (PROJ releases the GIL;
# the ellipsoidal aeqd costs about 1 microsecond a point).
_PARALLEL_MIN = 200_000


def _build(lat_0: float, lon_0: float, inverse: bool) -> pyproj.Transformer:
    local = pyproj.CRS.from_proj4(
        f"+proj=aeqd +lat_0={lat_0!r} +lon_0={lon_0!r} +datum=WGS84 +units=m +no_defs"
    )
    if inverse:
        return pyproj.Transformer.from_crs(local, "EPSG:4326", always_xy=True)
    return pyproj.Transformer.from_crs("EPSG:4326", local, always_xy=True)


@lru_cache(maxsize=64)
def _cached(lat_0: float, lon_0: float, inverse: bool) -> pyproj.Transformer:
    # Building a transformer costs about a millisecond; a grid and its export reuse one.
    return _build(lat_0, lon_0, inverse)


def _transform(
    lat_0: float, lon_0: float, inverse: bool, a: ArrayLike, b: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    shape = a.shape
    a, b = a.ravel(), b.ravel()
    workers = min(4, os.cpu_count() or 1, max(1, a.size // _PARALLEL_MIN))
    if workers == 1:
        u, v = _cached(lat_0, lon_0, inverse).transform(a, b)
    else:
        # One transformer per thread: each owns its PROJ context.
        chunks = np.array_split(np.arange(a.size), workers)

        def run(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return _build(lat_0, lon_0, inverse).transform(a[idx], b[idx])

        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(run, chunks))
        u = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
    return np.asarray(u, dtype=float).reshape(shape), np.asarray(v, dtype=float).reshape(shape)


@dataclass(frozen=True)
class LocalProjection:
    """Azimuthal-equidistant projection centred on ``(lat_0, lon_0)`` on WGS84.

    Attributes
    ----------
    lat_0, lon_0:
        Latitude and longitude of the centre, degrees.
    """

    lat_0: float
    lon_0: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lat_0) and -90.0 <= self.lat_0 <= 90.0):
            raise ValueError(f"projection centre latitude must be in [-90, 90], got {self.lat_0!r}")
        if not (np.isfinite(self.lon_0) and -180.0 <= self.lon_0 <= 180.0):
            raise ValueError(
                f"projection centre longitude must be in [-180, 180], got {self.lon_0!r}"
            )

    @property
    def proj4(self) -> str:
        """The PROJ string of the projection."""
        return f"+proj=aeqd +lat_0={self.lat_0!r} +lon_0={self.lon_0!r} +datum=WGS84 +units=m"

    def to_local(self, lon: ArrayLike, lat: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Project longitudes and latitudes (degrees) to local ``(x, y)`` metres.

        Parameters
        ----------
        lon, lat:
            Arrays of the same shape ``S``, degrees.

        Returns
        -------
        x, y:
            Float arrays of shape ``S``: metres east and north of the centre.
        """
        return _transform(float(self.lat_0), float(self.lon_0), False, lon, lat)

    def to_lonlat(self, x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`to_local`: local metres to ``(lon, lat)`` degrees.

        Parameters
        ----------
        x, y:
            Arrays of the same shape ``S``, metres east and north of the centre.

        Returns
        -------
        lon, lat:
            Float arrays of shape ``S``, degrees.
        """
        return _transform(float(self.lat_0), float(self.lon_0), True, x, y)

    @classmethod
    def centred_on(cls, lon: ArrayLike, lat: ArrayLike) -> LocalProjection:
        """The projection centred on the longitude/latitude bounding box of the points.

        The caller must have refused rings that cross the antimeridian, so the
        box centre is the middle of the area.
        """
        lon = np.asarray(lon, dtype=float)
        lat = np.asarray(lat, dtype=float)
        return cls(
            lat_0=float((lat.min() + lat.max()) / 2.0), lon_0=float((lon.min() + lon.max()) / 2.0)
        )


def geodesic_distance(
    lon1: ArrayLike, lat1: ArrayLike, lon2: ArrayLike, lat2: ArrayLike
) -> np.ndarray:
    """Geodesic distance (metres) on WGS84 between pairs of points, elementwise.

    Parameters
    ----------
    lon1, lat1, lon2, lat2:
        Broadcastable arrays, degrees.

    Returns
    -------
    numpy.ndarray
        Distances in metres (Karney's algorithm through :class:`pyproj.Geod`).
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (lon1, lat1, lon2, lat2)))
    lon_a, lat_a, lon_b, lat_b = (a.ravel() for a in arrays)
    _, _, dist = GEOD.inv(lon_a, lat_a, lon_b, lat_b)
    return np.asarray(dist, dtype=float).reshape(arrays[0].shape)
