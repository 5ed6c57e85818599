"""Drone specifications for route planning, and their drone files.

The drone file holds one ``[[drone]]`` table per drone::

    [[drone]]
    speed_m_s = 5.0
    sample_time_s = 2.0
    flight_time_s = 1200.0
    initial_charge = 0.175
    recharge_time_s = 600.0
    altitude_m = 30.0
    climb_rate_m_s = 3.0
    descent_rate_m_s = 1.0

Every key is optional; ``flight_time_s = inf`` means no battery limit. A table may also give
the drone's own depot (take-off, recharge and landing point), ``depot = [lat, lon]`` in
degrees for WGS84 waypoints (``[x, y]`` metres for planar ones); drones without one use the
shared depot. The specification (keys, defaults, checks) is :mod:`rocsafe_dbn.spec.drones`:
:class:`DroneSpec` and :class:`DroneFile` (``DroneFile.load(path)``, ``DroneFile.parse(text)``).
The functions here are its loaders under their older names.
"""

from __future__ import annotations

from pathlib import Path

from rocsafe_dbn.spec.drones import BATTERY_RESERVE, DroneFile, DroneSpec

__all__ = [
    "BATTERY_RESERVE",
    "DroneFile",
    "DroneSpec",
    "at_altitude",
    "identical_drones",
    "load_drone_config",
    "load_drone_file",
    "parse_drone_config",
    "parse_drone_file",
]


def identical_drones(count: int, spec: DroneSpec | None = None) -> tuple[DroneSpec, ...]:
    """``count`` copies of ``spec`` (default :class:`DroneSpec()`)."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"the number of drones must be a positive integer, got {count!r}")
    return (spec if spec is not None else DroneSpec(),) * count


def at_altitude(drones: tuple[DroneSpec, ...], altitude_m: float) -> tuple[DroneSpec, ...]:
    """``drones`` with every ``altitude_m`` set to ``altitude_m`` (``plan --altitude``: the
    missions' altitude, at which the sorties are then timed); checked as the drone key."""
    return tuple(DroneSpec(**{**d.to_dict(), "altitude_m": altitude_m}) for d in drones)


def parse_drone_file(text: str, source: str = "drone config") -> DroneFile:
    """Drone specs and optional per-drone depots from TOML text (:meth:`DroneFile.parse`)."""
    return DroneFile.parse(text, source)


def parse_drone_config(text: str, source: str = "drone config") -> tuple[DroneSpec, ...]:
    """Drone specs from TOML text with ``[[drone]]`` tables (:func:`parse_drone_file`'s
    ``drones``; any ``depot`` keys are validated but not returned)."""
    return DroneFile.parse(text, source).drones


def load_drone_file(path: str | Path) -> DroneFile:
    """Drone specs and depots from a TOML file (:meth:`DroneFile.load`)."""
    return DroneFile.load(path)


def load_drone_config(path: str | Path) -> tuple[DroneSpec, ...]:
    """Drone specs from a TOML file (see :func:`parse_drone_config`)."""
    return DroneFile.load(path).drones
