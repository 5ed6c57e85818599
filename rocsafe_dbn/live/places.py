"""Where a live session's cells are on the ground: the surveyed waypoints (``points.geojson``),
a reading's latitude and longitude to its cell, and a drone's next cell as a one-item mission.

The missions are the survey's own exporters (:func:`~rocsafe_dbn.survey.route_export.wpl_mission`,
:func:`~rocsafe_dbn.survey.route_export.qgc_mission`) with the waypoint item alone: the drone
is already in the air, so there is no take-off, speed change or return to launch.
"""

from __future__ import annotations

import enum
import json
import math
from pathlib import Path

import numpy as np

from rocsafe_dbn._atomic import atomic_write_text
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.survey.grid import WaypointGrid

__all__ = ["CellPlaces", "MissionFormat"]


class MissionFormat(enum.Enum):
    """The mission file a next waypoint is written as."""

    WPL = "wpl"  # QGC WPL 110 text (ArduPilot's and MAVProxy's waypoint files)
    QGC = "qgc"  # a QGroundControl .plan document

    @property
    def suffix(self) -> str:
        return ".waypoints" if self is MissionFormat.WPL else ".plan"


class CellPlaces:
    """The surveyed waypoints of a session's cells (cell ``i`` is waypoint ``i``).

    A latitude and longitude is the cell of the nearest waypoint, within one lattice diagonal
    (farther is outside the surveyed area, and refused).

    Parameters
    ----------
    points:
        The waypoint grid the session searches (``rocsafe-dbn grid -o points.geojson``).
    grid:
        The session's grid, whose ``(row, col)`` cells must be the waypoints' own.
    """

    def __init__(self, points: WaypointGrid, grid: Grid | None = None) -> None:
        if grid is not None and not (grid.n_cells == points.n_points
                                     and np.array_equal(grid.coordinates, points.cells)):
            raise ValueError(f"the points ({points.n_points} waypoints) are not the session's grid "
                             f"({grid.n_cells} cells): give the points file the configuration's "
                             "grid was made from")
        self.points = points
        self._reach = math.hypot(*points.spacing)

    def cell(self, lat: float, lon: float) -> int:
        """The cell at latitude ``lat``, longitude ``lon`` (degrees)."""
        for name, value, limit in (("lat", lat, 90.0), ("lon", lon, 180.0)):
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or abs(value) > limit:
                raise ValueError(f"{name} must be a number of degrees in [-{limit:g}, {limit:g}], "
                                 f"got {value!r}")
        projection = self.points.projection
        if projection is None:
            raise ValueError("the points file is planar (x, y metres): give cells, not lat/lon")
        x, y = projection.to_local(np.array([lon]), np.array([lat]))
        gaps = np.hypot(self.points.xy[:, 0] - x[0], self.points.xy[:, 1] - y[0])
        best = int(np.argmin(gaps))
        if gaps[best] > self._reach:
            raise ValueError(f"lat {lat}, lon {lon} is {gaps[best]:.0f} m from the nearest waypoint "
                             f"(cell {best}): outside the surveyed area")
        return best

    def lonlat(self, cell: int) -> tuple[float, float]:
        """``(lon, lat)`` of cell ``cell``."""
        if self.points.lonlat is None:
            raise ValueError("mission files need a WGS84 (lat/lon) points file, got a planar one")
        lon, lat = self.points.lonlat[int(cell)]
        return float(lon), float(lat)

    def write_mission(self, cell: int, path: str | Path, format: MissionFormat | str = MissionFormat.WPL,
                      *, home: tuple[float, float] | None = None, altitude_m: float = 30.0,
                      speed_m_s: float = 5.0, hold_s: float = 0.0, home_altitude_m: float = 0.0) -> Path:
        """Write cell ``cell`` as a one-item mission (one ``MAV_CMD_NAV_WAYPOINT`` at
        ``altitude_m`` above home, holding ``hold_s``) to ``path``.

        ``home`` is the ``(lon, lat)`` of the home position (default: the waypoint itself);
        returns the path written.
        """
        from rocsafe_dbn.survey.route_export import qgc_mission, wpl_mission

        kind = MissionFormat(format)
        where = np.array([self.lonlat(cell)])
        origin = home if home is not None else (float(where[0, 0]), float(where[0, 1]))
        if kind is MissionFormat.WPL:
            text = wpl_mission(where, origin, altitude_m, speed_m_s, hold_s, home_altitude_m,
                               waypoints_only=True)
        else:
            text = json.dumps(qgc_mission(where, origin, altitude_m, speed_m_s, hold_s, home_altitude_m,
                                          waypoints_only=True), indent=2) + "\n"
        atomic_write_text(path, text)
        return Path(path)
