"""The local azimuthal-equidistant projection: round trips, exact radial distances, threads."""

import numpy as np
import pyproj
import pytest

from rocsafe_dbn.survey import geodesy
from rocsafe_dbn.survey.geodesy import LocalProjection, geodesic_distance

GEOD = pyproj.Geod(ellps="WGS84")


def test_distances_from_the_centre_are_geodesic():
    # Go 3 km from the centre along four azimuths with Geod.fwd (independent of PROJ's aeqd):
    # the projected point must lie 3 km from the origin, at that azimuth.
    centre = LocalProjection(lat_0=53.28, lon_0=-9.064)
    azimuths = np.array([0.0, 45.0, 90.0, 200.0])
    lon, lat, _ = GEOD.fwd(np.full(4, -9.064), np.full(4, 53.28), azimuths, np.full(4, 3000.0))
    x, y = centre.to_local(lon, lat)
    np.testing.assert_allclose(np.hypot(x, y), 3000.0, atol=1e-6)
    np.testing.assert_allclose(np.degrees(np.arctan2(x, y)) % 360, azimuths, atol=1e-9)


def test_round_trip_and_geodesic_distance():
    centre = LocalProjection(lat_0=-33.9, lon_0=151.2)
    x = np.array([[0.0, 1500.0], [-2500.0, 40.0]])
    y = np.array([[0.0, -700.0], [2500.0, 3.0]])
    lon, lat = centre.to_lonlat(x, y)
    assert lon.shape == (2, 2)
    back = centre.to_local(lon, lat)
    np.testing.assert_allclose(back, (x, y), atol=1e-8)
    # Distance from the centre to (1500, -700) is exact in aeqd: hypot(1500, 700).
    d = geodesic_distance(151.2, -33.9, lon[0, 1], lat[0, 1])
    assert d == pytest.approx(np.hypot(1500.0, 700.0), abs=1e-6)


def test_threaded_transform_equals_the_single_call(monkeypatch):
    monkeypatch.setattr(geodesy, "_PARALLEL_MIN", 10)
    monkeypatch.setattr(geodesy.os, "cpu_count", lambda: 3)
    centre = LocalProjection(lat_0=10.0, lon_0=20.0)
    rng = np.random.default_rng(7)
    x, y = rng.uniform(-3000, 3000, (2, 101))
    threaded = centre.to_lonlat(x, y)
    single = geodesy._cached(10.0, 20.0, True).transform(x, y)
    np.testing.assert_array_equal(threaded, single)


@pytest.mark.parametrize(
    "lat_0, lon_0, message",
    [
        (91.0, 0.0, "latitude must be in \\[-90, 90\\], got 91.0"),
        (0.0, float("nan"), "longitude must be in \\[-180, 180\\], got nan"),
    ],
)
def test_bad_centres_are_refused(lat_0, lon_0, message):
    with pytest.raises(ValueError, match=message):
        LocalProjection(lat_0=lat_0, lon_0=lon_0)
