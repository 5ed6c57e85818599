"""Local planar metres for WGS84 polygons: an azimuthal-equidistant projection.

A survey area a few kilometres across is mapped to a plane with the ellipsoidal
azimuthal-equidistant projection (PROJ ``aeqd``) centred on the area. Distances and
azimuths from the centre are exact on the WGS84 ellipsoid; any other distance is
stretched by the tangential scale factor, about ``1 + (d / R)**2 / 6`` at distance
``d`` from the centre (``R`` the Earth's radius): a relative error of ``1e-7`` at
5 km and ``4e-5`` at 100 km. Axes: ``x`` east, ``y`` north at the centre, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pyproj
from numpy.typing import ArrayLike

#: Ellipsoid of every geodesic computation in the survey package.
GEOD = pyproj.Geod(ellps="WGS84")


@lru_cache(maxsize=32)
def _transformers(lat_0: float, lon_0: float) -> tuple[pyproj.Transformer, pyproj.Transformer]:
    # Building a transformer costs about a millisecond; a grid and its export reuse one.
    local = pyproj.CRS.from_proj4(
        f"+proj=aeqd +lat_0={lat_0!r} +lon_0={lon_0!r} +datum=WGS84 +units=m +no_defs"
    )
    forward = pyproj.Transformer.from_crs("EPSG:4326", local, always_xy=True)
    inverse = pyproj.Transformer.from_crs(local, "EPSG:4326", always_xy=True)
    return forward, inverse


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
        forward, _ = _transformers(float(self.lat_0), float(self.lon_0))
        x, y = forward.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)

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
        _, inverse = _transformers(float(self.lat_0), float(self.lon_0))
        lon, lat = inverse.transform(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)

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
