"""The drone specification: one drone's flight parameters and the drone file of ``[[drone]]``
tables (``rocsafe-dbn plan --drone-config``; the app's drone objects are the same tables).

A drone flies at ``speed_m_s``, hovers ``sample_time_s`` at every waypoint it visits, and
carries a battery lasting ``flight_time_s`` seconds of flying or hovering from full. It
starts at ``initial_charge`` (a fraction of full) and recharges to full at the depot in
``recharge_time_s`` (the time to charge fully). A drone must be back at the depot before its
charge falls below ``reserve`` (5 %). Every sortie takes off and climbs to ``altitude_m`` at
``climb_rate_m_s`` and descends to land at ``descent_rate_m_s``: air time, counted in the
sortie's time and charge (:attr:`DroneSpec.takeoff_landing_s`). A table may also give the
drone's own ``depot``.

To add a key, add one line to :class:`DroneSpec` (a name, a type of
:mod:`rocsafe_dbn.spec.types` and a default); the checks, messages and schema follow.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    TypeAdapter,
    ValidationError,
    WrapValidator,
    model_validator,
)
from pydantic_core import ErrorDetails, PydanticCustomError

from rocsafe_dbn.spec.errors import TABLE, UNKNOWN, first_error, load_toml, parse_toml, type_message
from rocsafe_dbn.spec.types import bound, none_is

__all__ = ["BATTERY_RESERVE", "DroneFile", "DroneSpec", "DroneTable"]

#: Charge fraction below which a drone must be at a depot.
BATTERY_RESERVE = 0.05

# The drones' numbers (JSON's null for "no battery limit": JSON has no infinity).
Speed = Annotated[float, Strict(), bound(lambda v: 0 < v < math.inf, "positive and finite",
                                         exclusiveMinimum=0)]
Duration = Annotated[float, Strict(), bound(lambda v: 0 <= v < math.inf,
                                            "non-negative and finite", minimum=0)]


def _or_null(schema: dict[str, Any]) -> None:
    number = {key: schema.pop(key) for key in ("type", "exclusiveMinimum") if key in schema}
    schema["anyOf"] = [number, {"type": "null"}]


Endurance = Annotated[float, none_is(math.inf), Strict(),
                      bound(lambda v: v > 0, "positive (inf for no battery limit)",
                            exclusiveMinimum=0),
                      Field(json_schema_extra=_or_null)]
Fraction = Annotated[float, Strict(), bound(lambda v: 0 <= v <= 1, "a fraction in [0, 1]",
                                            minimum=0, maximum=1)]


def _two_finite(value: Any, handler: Callable[[Any], Any]) -> Any:
    try:
        return handler(value)
    except ValidationError:
        raise PydanticCustomError("malformed", "must be two finite numbers [lat, lon], got {value}",
                                  {"value": repr(value)}) from None


Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Depot = Annotated[tuple[Finite, Finite], WrapValidator(_two_finite)]


class DroneSpec(BaseModel):
    """One drone's flight parameters (immutable, hashable).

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
    altitude_m:
        Flight altitude above the depot, metres, >= 0 (0: take-off and landing are not
        modelled; no mission can be written). Default 30 m, the exported missions' default.
    climb_rate_m_s:
        Vertical speed of the take-off climb, m/s, > 0. Default 3 m/s (PX4's default
        ``MPC_Z_VEL_MAX_UP``; the missions declare PX4 firmware).
    descent_rate_m_s:
        Vertical speed of the descent to land, m/s, > 0. Default 1 m/s (PX4's default
        ``MPC_Z_VEL_MAX_DN``).

    Examples
    --------
    >>> DroneSpec(flight_time_s=1200).has_battery_limit, DroneSpec().has_battery_limit
    (True, False)

    A bad value is a ``ValueError`` (pydantic's ``ValidationError``) naming the key:
    ``DroneSpec(speed_m_s=-1)`` says "drone speed_m_s must be positive and finite, got -1.0".
    """

    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)

    speed_m_s: Speed = 5.0
    """Cruise speed between waypoints, m/s."""
    sample_time_s: Duration = 2.0
    """Hover time to sample at each waypoint, s."""
    flight_time_s: Endurance = math.inf
    """Endurance on a full battery (flying and hovering), s; inf (TOML) or null (JSON) for no
    battery limit."""
    initial_charge: Fraction = 1.0
    """Charge at the start, a fraction of full."""
    recharge_time_s: Duration = 600.0
    """Time for one recharge to full at the depot, s."""
    altitude_m: Duration = 30.0
    """Flight altitude above the depot, m; every sortie climbs to it and descends from it (0:
    take-off and landing not modelled)."""
    climb_rate_m_s: Speed = 3.0
    """Vertical speed of the take-off climb, m/s (PX4's default MPC_Z_VEL_MAX_UP)."""
    descent_rate_m_s: Speed = 1.0
    """Vertical speed of the descent to land, m/s (PX4's default MPC_Z_VEL_MAX_DN)."""

    @model_validator(mode="wrap")
    @classmethod
    def _range_names_the_drone(cls, data: Any, handler: Callable[[Any], Any]) -> Any:
        """A value out of range is an error of the drone (``drones.0``), naming the key; a
        wrong type or key stays at the key (``drones.0.speed_m_s``)."""
        try:
            return handler(data)
        except ValidationError as error:
            errors = error.errors()
            flight = [e for e in errors if e["type"] == "out_of_range" and len(e["loc"]) == 1]
            if flight and len(flight) == len(errors):
                raise PydanticCustomError("drone_range", "drone {key} {allowed}",
                                          {"key": flight[0]["loc"][0],
                                           "allowed": flight[0]["msg"]}) from None
            raise

    @property
    def has_battery_limit(self) -> bool:
        """Whether the flight time is finite."""
        return math.isfinite(self.flight_time_s)

    @property
    def climb_s(self) -> float:
        """Seconds of the take-off climb from the depot to ``altitude_m``."""
        return self.altitude_m / self.climb_rate_m_s

    @property
    def descent_s(self) -> float:
        """Seconds of the descent from ``altitude_m`` to land."""
        return self.altitude_m / self.descent_rate_m_s

    @property
    def takeoff_landing_s(self) -> float:
        """Air time of one sortie's vertical legs, seconds: the climb from the depot to
        ``altitude_m`` and the descent back, ``h / climb_rate + h / descent_rate``."""
        return self.climb_s + self.descent_s

    def usable_s(self, charge: float, reserve: float = BATTERY_RESERVE) -> float:
        """Seconds of flying/hovering from ``charge`` before reaching the ``reserve``."""
        if not self.has_battery_limit:
            return math.inf
        return max(0.0, (charge - reserve) * self.flight_time_s)

    def to_dict(self) -> dict[str, Any]:
        """The keys of a ``[[drone]]`` table (``flight_time_s`` may be ``inf``)."""
        return self.model_dump()


class DroneTable(DroneSpec):
    """A ``[[drone]]`` table of a drone file, or a drone object of the app: the drone's
    parameters and optionally its own depot (take-off, recharge and landing point)."""

    depot: Depot | None = None
    """This drone's own depot: [lat, lon] degrees (WGS84 waypoints) or [x, y] metres."""

    def flight(self) -> DroneSpec:
        """The drone's flight parameters (without the depot)."""
        return DroneSpec(**self.model_dump(exclude={"depot"}))


class _DroneFileTables(BaseModel):
    """A drone file: one ``[[drone]]`` table per drone."""

    model_config = ConfigDict(extra="forbid", frozen=True, title="rocsafe-dbn drone file")

    drone: tuple[DroneTable, ...] = Field(min_length=1, description="one table per drone")


def describe(error: ErrorDetails) -> str:
    """The message of a drone's validation error (relative to the drone)."""
    loc = error["loc"]
    if error["type"] == "drone_range":
        return error["msg"]
    if loc and loc[0] == "depot":
        return f"depot {error['msg']}"
    if error["type"] in UNKNOWN:
        return f"unknown key {loc[-1]!r}; allowed keys: {', '.join(DroneTable.model_fields)}"
    key = ".".join(str(p) for p in loc)
    return type_message(error, f"drone {key}") or f"drone {key}: {error['msg']}"


def _describe_file(error: ErrorDetails) -> str:
    loc = error["loc"]
    if error["type"] in UNKNOWN and len(loc) == 1:
        return f"unknown top-level key {loc[0]!r}; allowed: [[drone]] tables"
    if len(loc) <= 2 and (error["type"] in (*TABLE, "missing", "too_short") or len(loc) == 1):
        return "expected one or more [[drone]] tables"
    # Drones are numbered from 0, as in their mission files; the table's place is counted
    # from 1, as an editor shows it.
    k = int(loc[1])
    message = describe({**error, "loc": loc[2:]}).removeprefix("drone ")
    return f"drone {k} ([[drone]] table {k + 1}): {message}"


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

    KIND: ClassVar[str] = "drone"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "drone config") -> Self:
        """Validate a drone file given as a dictionary (``{"drone": [tables]}``).

        Only the shape of ``depot`` is checked here (two finite numbers); whether it is a
        latitude/longitude in range depends on the waypoints' frame and is checked by the
        caller (``rocsafe-dbn plan``).

        Raises
        ------
        ValueError
            A missing or empty ``drone`` array, unknown keys (top level or in a table), or
            values out of range; the message names ``source``, the drone (from 0), the key and
            what is allowed.
        """
        try:
            tables = _ADAPTER.validate_python(data)
        except ValidationError as error:
            raise ValueError(f"{source}: {_describe_file(first_error(error.errors()))}") from None
        return cls(tuple(t.flight() for t in tables.drone), tuple(t.depot for t in tables.drone))

    @classmethod
    def parse(cls, text: str, source: str = "drone config") -> Self:
        """A drone file from its TOML text (see :meth:`from_dict`)."""
        return cls.from_dict(parse_toml(text, source), source)

    @classmethod
    def load(cls, path: str | Path) -> Self:
        """A drone file from disk (see :meth:`from_dict`); errors name the file."""
        return cls.from_dict(load_toml(path, cls.KIND), str(path))

    def to_dict(self) -> dict[str, Any]:
        """``{"drone": [tables]}``, as :meth:`from_dict` reads it (``depot`` where given)."""
        tables = []
        for spec, depot in zip(self.drones, self.depots):
            table = spec.to_dict()
            if depot is not None:
                table["depot"] = list(depot)
            tables.append(table)
        return {"drone": tables}


_ADAPTER: TypeAdapter[_DroneFileTables] = TypeAdapter(_DroneFileTables)
