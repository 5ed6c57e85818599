"""Drone specifications for route planning, and their TOML reader.

A drone flies at ``speed_m_s``, hovers ``sample_time_s`` at every waypoint it visits, and
carries a battery lasting ``flight_time_s`` seconds of flying or hovering from full. It
starts at ``initial_charge`` (a fraction of full) and recharges to full at the depot in
``recharge_time_s`` (the time to charge fully; the planner charges the whole interval at
each recharge stop, a conservative figure when a drone lands with some charge left). A
drone must be back at the depot before its charge falls below ``reserve`` (5 %).

The drone file holds one ``[[drone]]`` table per drone::

    [[drone]]
    speed_m_s = 5.0
    sample_time_s = 2.0
    flight_time_s = 1200.0
    initial_charge = 0.175
    recharge_time_s = 600.0

Every key is optional (defaults below); ``flight_time_s = inf`` means no battery limit.
A table may also give the drone's own depot (take-off, recharge and landing point),
``depot = [lat, lon]`` in degrees for WGS84 waypoints (``[x, y]`` metres for planar
ones); drones without one use the shared depot. :func:`parse_drone_file` reads specs and
depots; :func:`parse_drone_config` only the specs.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

__all__ = [
    "BATTERY_RESERVE",
    "DroneFile",
    "DroneSpec",
    "identical_drones",
    "load_drone_config",
    "load_drone_file",
    "parse_drone_config",
    "parse_drone_file",
]

#: Charge fraction below which a drone must be at a depot.
BATTERY_RESERVE = 0.05


@dataclass(frozen=True)
class DroneSpec:
    """One drone's flight parameters.

    Attributes
    ----------
    speed_m_s:
        Cruise speed between waypoints, metres per second, > 0. Default 5 m/s.
    sample_time_s:
        Hover time to sample at each waypoint, seconds, >= 0. Default 2 s.
    flight_time_s:
        Endurance on a full battery (flying and hovering), seconds, > 0; ``inf`` for no
        battery limit (the default: endurance varies too much between airframes to guess).
    initial_charge:
        Charge at the start as a fraction of full, in ``[0, 1]``. Default 1.
    recharge_time_s:
        Time for one recharge to full at the depot, seconds, >= 0. Default 600 s.
    """

    speed_m_s: float = 5.0
    sample_time_s: float = 2.0
    flight_time_s: float = math.inf
    initial_charge: float = 1.0
    recharge_time_s: float = 600.0

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "sample_time_s", "flight_time_s", "initial_charge", "recharge_time_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"drone {name} must be a number, got {value!r}")
            if math.isnan(value):
                raise ValueError(f"drone {name} must be a number, got nan")
            object.__setattr__(self, name, float(value))
        if not (0 < self.speed_m_s < math.inf):
            raise ValueError(f"drone speed_m_s must be positive and finite, got {self.speed_m_s!r}")
        if not (0 <= self.sample_time_s < math.inf):
            raise ValueError(
                f"drone sample_time_s must be non-negative and finite, got {self.sample_time_s!r}"
            )
        if not self.flight_time_s > 0:
            raise ValueError(
                f"drone flight_time_s must be positive (inf for no battery limit), "
                f"got {self.flight_time_s!r}"
            )
        if not (0 <= self.initial_charge <= 1):
            raise ValueError(
                f"drone initial_charge must be a fraction in [0, 1], got {self.initial_charge!r}"
            )
        if not (0 <= self.recharge_time_s < math.inf):
            raise ValueError(
                f"drone recharge_time_s must be non-negative and finite, got {self.recharge_time_s!r}"
            )

    @property
    def has_battery_limit(self) -> bool:
        """Whether the flight time is finite."""
        return math.isfinite(self.flight_time_s)

    def usable_s(self, charge: float, reserve: float = BATTERY_RESERVE) -> float:
        """Seconds of flying/hovering from ``charge`` before reaching the ``reserve``."""
        if not self.has_battery_limit:
            return math.inf
        return max(0.0, (charge - reserve) * self.flight_time_s)


_KEYS = tuple(f.name for f in fields(DroneSpec))


def identical_drones(count: int, spec: DroneSpec | None = None) -> tuple[DroneSpec, ...]:
    """``count`` copies of ``spec`` (default :class:`DroneSpec()`)."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"the number of drones must be a positive integer, got {count!r}")
    return (spec if spec is not None else DroneSpec(),) * count


@dataclass(frozen=True)
class DroneFile:
    """The contents of a drone file.

    Attributes
    ----------
    drones:
        One spec per ``[[drone]]`` table, in file order.
    depots:
        Per drone, its ``depot`` as given (``(lat, lon)`` degrees, or ``(x, y)`` metres
        for planar waypoints), or ``None`` for the shared depot.
    """

    drones: tuple[DroneSpec, ...]
    depots: tuple[tuple[float, float] | None, ...]


def _parse_depot(value: object, where: str) -> tuple[float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise ValueError(f"{where}: depot must be two finite numbers [lat, lon], got {value!r}")
    a, b = float(value[0]), float(value[1])
    return a, b


def parse_drone_file(text: str, source: str = "drone config") -> DroneFile:
    """Drone specs and optional per-drone depots from TOML text (see the module docstring).

    Only the shape of ``depot`` is checked here (two finite numbers); whether it is a
    latitude/longitude in range depends on the waypoints' frame and is checked by the
    caller (``rocsafe-dbn plan``).

    Raises
    ------
    ValueError
        On TOML syntax errors, a missing or empty ``drone`` array, unknown keys (top level
        or in a table), or values out of range; the message names the key, the drone and
        what is allowed.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{source}: not valid TOML: {error}") from None
    extra = sorted(set(data) - {"drone"})
    if extra:
        raise ValueError(f"{source}: unknown top-level key {extra[0]!r}; allowed: [[drone]] tables")
    tables = data.get("drone")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ValueError(f"{source}: expected one or more [[drone]] tables")
    specs = []
    depots: list[tuple[float, float] | None] = []
    for number, table in enumerate(tables):
        unknown = sorted(set(table) - set(_KEYS) - {"depot"})
        if unknown:
            raise ValueError(
                f"{source}: drone {number}: unknown key {unknown[0]!r}; "
                f"allowed keys: {', '.join(_KEYS)}, depot"
            )
        params = {k: v for k, v in table.items() if k != "depot"}
        try:
            specs.append(DroneSpec(**params))
        except ValueError as error:
            raise ValueError(f"{source}: drone {number}: {error}") from None
        depots.append(_parse_depot(table["depot"], f"{source}: drone {number}") if "depot" in table else None)
    return DroneFile(tuple(specs), tuple(depots))


def parse_drone_config(text: str, source: str = "drone config") -> tuple[DroneSpec, ...]:
    """Drone specs from TOML text with ``[[drone]]`` tables (:func:`parse_drone_file`'s
    ``drones``; any ``depot`` keys are validated but not returned).

    Raises
    ------
    ValueError
        As :func:`parse_drone_file`.
    """
    return parse_drone_file(text, source).drones


def load_drone_file(path: str | Path) -> DroneFile:
    """Drone specs and depots from a TOML file (see :func:`parse_drone_file`)."""
    path = Path(path)
    return parse_drone_file(path.read_text(encoding="utf-8"), source=str(path))


def load_drone_config(path: str | Path) -> tuple[DroneSpec, ...]:
    """Drone specs from a TOML file (see :func:`parse_drone_config`)."""
    return load_drone_file(path).drones
