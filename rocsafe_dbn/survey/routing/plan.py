"""Route-planning problem and result types, and the evaluation of routes against them.

Frames: waypoints and depots are planar metres (for WGS84 input, a local
azimuthal-equidistant projection; see :mod:`rocsafe_dbn.survey.geodesy`).

Every drone has a *depot* (its home: launch, recharge and landing point); by default all
drones share ``SurveyProblem.depot``, and ``SurveyProblem.depots`` gives each its own.
A drone's route is a sequence of *sorties*; each sortie leaves the drone's depot, visits
its waypoints in order and returns there. Between consecutive sorties the drone recharges to full
(``recharge_time_s``); before the first sortie it recharges only if its initial charge
cannot cover that sortie. A sortie's air time is its take-off climb to ``altitude_m`` and
its descent and landing (:attr:`~rocsafe_dbn.survey.drones.DroneSpec.takeoff_landing_s`)
+ horizontal flight at speed + ``sample_time_s`` at every waypoint; route time = the
sorties' air time + recharge time. Charge is spent by climbing, flying and hovering alike
(``flight_time_s`` seconds from full) and may never fall below the reserve (5 %) away
from the depot.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rocsafe_dbn.survey.drones import BATTERY_RESERVE, DroneSpec

__all__ = ["DroneRoute", "Method", "RoutePlan", "SurveyProblem", "evaluate_route", "make_plan"]


class Method(enum.Enum):
    """How a plan was made."""

    NEAREST = "nearest"
    SOLVER = "solver"


@dataclass(frozen=True, eq=False)
class SurveyProblem:
    """Waypoints, depots and a team of drones.

    Attributes
    ----------
    xy:
        ``(n, 2)`` float waypoint coordinates, planar metres (read-only copy).
    depot:
        ``(2,)`` float coordinates of the shared (default) depot, same frame.
    drones:
        One :class:`~rocsafe_dbn.survey.drones.DroneSpec` per drone (``K >= 1``).
    reserve:
        Charge fraction below which a drone must be at its depot.
    depots:
        ``(K, 2)`` float per-drone depot (start, recharge and finish) coordinates; given
        as ``None`` (every drone at ``depot``) or a length-``K`` sequence whose entries
        are a point or ``None`` (that drone at ``depot``). Always ``(K, 2)`` after
        construction.
    ready_s:
        ``(K,)`` float seconds from now until drone ``k`` is on the ground at its depot,
        ready to fly: zero (the default, given as ``None``) except in a re-plan, where a
        drone still in the air first flies home (:mod:`rocsafe_dbn.survey.replan`). Route
        times count from now, so each includes its drone's ``ready_s``.
    depot_distance:
        ``(n,)`` distance from ``depot`` to every waypoint.
    home_distance:
        ``(K, n)`` distance from drone ``k``'s depot to every waypoint.
    """

    xy: np.ndarray
    depot: np.ndarray
    drones: tuple[DroneSpec, ...]
    reserve: float = BATTERY_RESERVE
    # Given as None or a sequence (see above), stored as a (K, 2) array: typed as stored.
    depots: np.ndarray = None  # type: ignore[assignment]
    ready_s: np.ndarray = None  # type: ignore[assignment]
    depot_distance: np.ndarray = field(init=False, repr=False)
    home_distance: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        xy = np.array(self.xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0:
            raise ValueError(f"waypoints must be a non-empty (n, 2) array, got shape {xy.shape}")
        if not np.isfinite(xy).all():
            raise ValueError("waypoint coordinates must be finite")
        depot = np.array(self.depot, dtype=float).reshape(-1)
        if depot.shape != (2,) or not np.isfinite(depot).all():
            raise ValueError(f"depot must be two finite coordinates, got {self.depot!r}")
        drones = tuple(self.drones)
        if not drones or not all(isinstance(d, DroneSpec) for d in drones):
            raise ValueError(f"drones must be a non-empty sequence of DroneSpec, got {self.drones!r}")
        if not (0 <= self.reserve < 1):
            raise ValueError(f"reserve must be a fraction in [0, 1), got {self.reserve!r}")
        if self.depots is None:
            depots = np.repeat(depot[None], len(drones), axis=0)
        else:
            given = list(self.depots)
            if len(given) != len(drones):
                raise ValueError(f"depots must give one entry per drone ({len(drones)}), got {len(given)}")
            rows = []
            for k, point in enumerate(given):
                row = depot if point is None else np.array(point, dtype=float).reshape(-1)
                if row.shape != (2,) or not np.isfinite(row).all():
                    raise ValueError(f"depot of drone {k} must be two finite coordinates, got {point!r}")
                rows.append(row)
            depots = np.array(rows, dtype=float)
        if self.ready_s is None:
            ready = np.zeros(len(drones))
        else:
            ready = np.array(self.ready_s, dtype=float).reshape(-1)
            if ready.shape != (len(drones),) or not (np.isfinite(ready).all() and (ready >= 0).all()):
                raise ValueError(
                    f"ready_s must give one finite, non-negative time per drone ({len(drones)}), "
                    f"got {self.ready_s!r}"
                )
        dist = np.linalg.norm(xy - depot, axis=1)
        home = np.linalg.norm(xy[None, :, :] - depots[:, None, :], axis=2)
        for array in (xy, depot, dist, depots, home, ready):
            array.setflags(write=False)
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "depot", depot)
        object.__setattr__(self, "drones", drones)
        object.__setattr__(self, "depots", depots)
        object.__setattr__(self, "ready_s", ready)
        object.__setattr__(self, "depot_distance", dist)
        object.__setattr__(self, "home_distance", home)

    @property
    def n(self) -> int:
        """Number of waypoints."""
        return len(self.xy)

    @property
    def k(self) -> int:
        """Number of drones."""
        return len(self.drones)

    @property
    def shared_depot(self) -> bool:
        """Whether every drone's depot is at the same point."""
        return bool((self.depots == self.depots[0]).all())

    def subset(self, drones: Sequence[int]) -> SurveyProblem:
        """The same waypoints with only the listed drones (and their depots)."""
        ids = list(drones)
        return SurveyProblem(
            self.xy, self.depot, tuple(self.drones[k] for k in ids), self.reserve, self.depots[ids],
            self.ready_s[ids],
        )

    @property
    def starts_late(self) -> bool:
        """Whether some drone is not ready at its depot now (``ready_s > 0``)."""
        return bool((self.ready_s > 0).any())

    @property
    def has_battery_limits(self) -> bool:
        """Whether any drone has a finite flight time."""
        return any(d.has_battery_limit for d in self.drones)


@dataclass(frozen=True, eq=False)
class DroneRoute:
    """One drone's route.

    Attributes
    ----------
    drone:
        Drone number (position in :attr:`SurveyProblem.drones`).
    sorties:
        Tuple of int64 arrays of waypoint indices, one per flight from the drone's depot and back;
        no empty sortie.
    recharges:
        Number of recharges (between sorties, and possibly one before the first).
    length_m:
        Flown distance, depot legs included, metres.
    air_time_s:
        Take-off, flying, sampling and landing time, seconds.
    time_s:
        ``air_time_s`` plus recharge time, plus the drone's
        :attr:`SurveyProblem.ready_s` (zero but in a re-plan).
    min_charge:
        Lowest charge fraction on the route (on landing), 1.0 without a battery limit.
    battery_ok:
        Whether the charge never falls below the reserve away from the depot.
    sortie_air_s:
        Air time of every sortie, seconds: take-off and climb, horizontal flight,
        sampling, descent and landing (what each exported mission takes to fly).
    """

    drone: int
    sorties: tuple[np.ndarray, ...]
    recharges: int
    length_m: float
    air_time_s: float
    time_s: float
    min_charge: float
    battery_ok: bool
    sortie_air_s: tuple[float, ...] = ()

    @property
    def waypoints(self) -> np.ndarray:
        """All waypoints in visiting order, ``(m,)`` int64."""
        if not self.sorties:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate(self.sorties)


@dataclass(frozen=True, eq=False)
class RoutePlan:
    """Routes for every drone with their quality figures.

    Attributes
    ----------
    routes:
        One :class:`DroneRoute` per drone, in drone order.
    method:
        How the plan was made.
    backend:
        Which planner produced the routes (``"nearest"``, ``"ortools"``, ``"pyvrp"``).
    longest_time_s:
        The objective: the longest route time.
    lower_bound_time_s:
        A proven lower bound on the longest route time of any plan
        (:func:`rocsafe_dbn.survey.routing.bounds.lower_bound`).
    even_split_time_s:
        Time of a single-drone route (drone 0 alone, from its own depot) divided by ``K``.
    """

    routes: tuple[DroneRoute, ...]
    method: Method
    backend: str
    longest_time_s: float
    lower_bound_time_s: float
    even_split_time_s: float

    @property
    def ratio_to_bound(self) -> float:
        """``longest_time_s / lower_bound_time_s``."""
        return self.longest_time_s / self.lower_bound_time_s if self.lower_bound_time_s > 0 else math.inf

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``--json`` output of ``rocsafe-dbn plan``)."""
        return {
            "routes": [
                {
                    "drone": r.drone,
                    "waypoints": r.waypoints.tolist(),
                    "length_m": round(r.length_m, 3),
                    "time_s": round(r.time_s, 3),
                    "sorties": [s.tolist() for s in r.sorties],
                    "sortie_times_s": [round(a, 3) for a in r.sortie_air_s],
                    "recharges": r.recharges,
                }
                for r in self.routes
            ],
            "longest_time_s": round(self.longest_time_s, 3),
            "lower_bound_time_s": round(self.lower_bound_time_s, 3),
            "even_split_time_s": round(self.even_split_time_s, 3),
            "method": self.method.value,
            "backend": self.backend,
        }


def evaluate_route(problem: SurveyProblem, drone: int, sorties: Sequence[Sequence[int]]) -> DroneRoute:
    """Length, time and charge of drone ``drone`` flying ``sorties`` (empty sorties dropped).

    The charge is simulated leg by leg: each sortie starts with the charge after the
    previous landing, or full after a recharge; a recharge happens between sorties and
    before the first sortie when the initial charge would fall below the reserve.
    """
    spec = problem.drones[drone]
    xy, depot = problem.xy, problem.depots[drone]
    clean = tuple(np.asarray(s, dtype=np.int64) for s in sorties if len(s))
    length = 0.0
    air = 0.0
    recharges = 0
    charge = spec.initial_charge
    min_charge = 1.0 if not spec.has_battery_limit else charge
    ok = True
    airs = []
    for number, sortie in enumerate(clean):
        path = np.vstack([depot, xy[sortie], depot])
        sortie_len = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        sortie_air = spec.takeoff_landing_s + sortie_len / spec.speed_m_s + len(sortie) * spec.sample_time_s
        airs.append(sortie_air)
        if spec.has_battery_limit:
            used = sortie_air / spec.flight_time_s
            if number > 0 or charge - used < problem.reserve - 1e-12:
                recharges += 1
                charge = 1.0
            charge -= used
            min_charge = min(min_charge, charge)
            ok = ok and charge >= problem.reserve - 1e-9
        elif number > 0:
            recharges += 1
        length += sortie_len
        air += sortie_air
    return DroneRoute(
        drone=drone,
        sorties=clean,
        recharges=recharges,
        length_m=length,
        air_time_s=air,
        time_s=float(problem.ready_s[drone]) + air + recharges * spec.recharge_time_s,
        min_charge=float(min_charge),
        battery_ok=ok,
        sortie_air_s=tuple(airs),
    )


def make_plan(
    problem: SurveyProblem,
    sorties_per_drone: Sequence[Sequence[Sequence[int]]],
    method: Method,
    backend: str,
    lower_bound_time_s: float,
    even_split_time_s: float,
) -> RoutePlan:
    """Evaluate every drone's sorties into a :class:`RoutePlan`, checking full coverage.

    Raises
    ------
    ValueError
        If the routes do not visit every waypoint exactly once or a drone number is missing.
    """
    if len(sorties_per_drone) != problem.k:
        raise ValueError(f"expected routes for {problem.k} drones, got {len(sorties_per_drone)}")
    routes = tuple(evaluate_route(problem, k, s) for k, s in enumerate(sorties_per_drone))
    visits = np.concatenate([r.waypoints for r in routes] + [np.zeros(0, dtype=np.int64)])
    counts = np.bincount(visits, minlength=problem.n) if len(visits) else np.zeros(problem.n, int)
    if len(counts) != problem.n or not (counts == 1).all():
        bad = int(np.flatnonzero(counts != 1)[0])
        raise ValueError(f"waypoint {bad} is visited {int(counts[bad])} times, not exactly once")
    return RoutePlan(
        routes=routes,
        method=method,
        backend=backend,
        longest_time_s=max(r.time_s for r in routes),
        lower_bound_time_s=lower_bound_time_s,
        even_split_time_s=even_split_time_s,
    )
