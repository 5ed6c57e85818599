"""The scene of a search in seconds: where the cells are in metres, and the drones that fly them.

Built by :func:`~rocsafe_dbn.simulation.scenario.build_scenario` from ``[grid] spacing_m`` and
the ``[[drone]]`` tables (the survey's drone keys); the timed engine
(:mod:`~rocsafe_dbn.simulation.timed`) reads it. A frozen record of arrays that imports no
configuration. Shapes: ``n`` cells, ``A`` drones (drone ``a`` is agent ``a`` of the team).

The physics (docs/howto/search-time.md): a drone flies straight lines between cell centres at
``speed_m_s``, hovers ``sample_time_s`` per reading (the reading is taken at the end of the
hover), climbs for ``climb_s`` when it takes off from its depot and descends for ``descent_s``
when it lands there (the survey's take-off and landing,
:attr:`~rocsafe_dbn.spec.drones.DroneSpec.takeoff_landing_s`). All of it is air time and drains
the battery; the usable charge is ``flight_time_s`` times the charge above the survey's reserve.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Scene"]


@dataclass(frozen=True, eq=False)
class Scene:
    """Cells in metres and the team's drones.

    Attributes
    ----------
    xy_m:
        ``(n, 2)`` each cell centre's (north, east) position in metres (row times the
        north-south spacing, column times the east-west spacing).
    depots:
        ``(A,)`` int64, each drone's depot cell (take-off, recharge and landing).
    speed_m_s, sample_time_s, flight_time_s, initial_charge, recharge_time_s, climb_s, descent_s:
        ``(A,)`` float, each drone's cruise speed, hover per reading, endurance from full
        (``inf``: no battery limit), charge at the start (a fraction), time to recharge to
        full, and the take-off climb's and the landing's seconds.
    reserve:
        The charge fraction a drone keeps in hand (the survey's reserve).
    """

    xy_m: np.ndarray
    depots: np.ndarray
    speed_m_s: np.ndarray
    sample_time_s: np.ndarray
    flight_time_s: np.ndarray
    initial_charge: np.ndarray
    recharge_time_s: np.ndarray
    climb_s: np.ndarray
    descent_s: np.ndarray
    reserve: float
    home_m: np.ndarray = field(init=False, repr=False)  # (A, n) metres from each depot to each cell

    def __post_init__(self) -> None:
        arrays = {name: np.array(getattr(self, name), dtype=float) for name in (
            "xy_m", "speed_m_s", "sample_time_s", "flight_time_s", "initial_charge",
            "recharge_time_s", "climb_s", "descent_s")}
        arrays["depots"] = np.array(self.depots, dtype=np.int64)
        home = np.linalg.norm(arrays["xy_m"][arrays["depots"]][:, None, :] - arrays["xy_m"][None],
                              axis=-1)
        arrays["home_m"] = home
        for name, value in arrays.items():
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n_drones(self) -> int:
        return len(self.depots)

    @property
    def full_s(self) -> np.ndarray:
        """``(A,)`` usable seconds of air time on a full battery (down to the reserve)."""
        return np.where(np.isfinite(self.flight_time_s),
                        (1.0 - self.reserve) * self.flight_time_s, np.inf)

    @property
    def initial_s(self) -> np.ndarray:
        """``(A,)`` usable seconds of air time at the start."""
        return np.where(np.isfinite(self.flight_time_s),
                        np.maximum(self.initial_charge - self.reserve, 0.0) * self.flight_time_s,
                        np.inf)

    def metres(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Straight-line metres between cells ``a`` and ``b`` (elementwise)."""
        d = self.xy_m[np.asarray(a)] - self.xy_m[np.asarray(b)]
        return np.hypot(d[..., 0], d[..., 1])

    def metres_to_all(self, origins: np.ndarray) -> np.ndarray:
        """``origins.shape + (n,)`` metres from each origin cell to every cell."""
        d = self.xy_m[np.asarray(origins)][..., None, :] - self.xy_m
        return np.hypot(d[..., 0], d[..., 1])

    def round_trip_s(self) -> np.ndarray:
        """``(A, n)`` air seconds of the longest sortie a reading at each cell can need: take off
        at the depot, fly there, hover, fly back and land."""
        return (self.climb_s[:, None] + 2.0 * self.home_m / self.speed_m_s[:, None]
                + self.sample_time_s[:, None] + self.descent_s[:, None])
