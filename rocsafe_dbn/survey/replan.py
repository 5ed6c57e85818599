"""Re-planning a survey in flight: the waypoints not yet visited, among the drones left.

A plan (:func:`~rocsafe_dbn.survey.routing.plan_routes`) is flown; some waypoints are done,
some drones are lost. :func:`replan` plans the rest with the same planner and bound:

* *Done* waypoints are left out; the others are re-planned.
* *Lost* drones get no route (their waypoints not done go to the others).
* Every other drone starts from where it is now with the charge it has now. By default it is
  over the last done waypoint of its own route (on the ground at its depot if none is done),
  with the charge the plan leaves it there: its charge at the start of that sortie (its initial
  charge, or full after a recharge, as
  :func:`~rocsafe_dbn.survey.routing.evaluate_route` counts it) less the air time flown in
  that sortie up to the end of the hover there (climb, legs at its speed, one sample per
  waypoint) over its ``flight_time_s``. Either can be given instead (``at``, ``charge``).
* A drone in the air flies straight home and lands (``d(here, depot) / speed`` plus the
  descent ``altitude_m / descent_rate_m_s``), which must leave it above the battery reserve;
  it is then ready at its depot that many seconds from now
  (:attr:`~rocsafe_dbn.survey.routing.SurveyProblem.ready_s`) with the charge left, and flies
  its new sorties from there, recharging as any plan does. So the new route times, the
  longest route and the lower bound all count from now, the flight home included, and every
  new sortie is a mission from the depot (the exports of :mod:`~rocsafe_dbn.survey.route_export`).

Drone numbers and waypoint indices stay those of the first plan: the result's routes index
the same points file and name the same drones, so the exports, the maps and a further
re-plan read it as they read the first plan.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from typing import Any

import numpy as np

from rocsafe_dbn.spec.drones import DroneSpec
from rocsafe_dbn.survey.grid import WaypointGrid
from rocsafe_dbn.survey.routing.plan import (
    DroneRoute,
    Method,
    RoutePlan,
    SurveyProblem,
    evaluate_route,
)
from rocsafe_dbn.survey.routing.planner import Backend, plan_routes

__all__ = [
    "DroneState",
    "PlanDocument",
    "Replan",
    "ReplanError",
    "ReplanStart",
    "charge_at",
    "prepare_replan",
    "read_done_csv",
    "read_plan_document",
    "replan",
]

# Lengths in a plan document are rounded to the millimetre (RoutePlan.to_dict).
_PLAN_MATCH_M = 0.01


class ReplanError(ValueError):
    """A re-plan's input refused.

    Attributes
    ----------
    key:
        Which input: ``"plan"``, ``"done"``, ``"lost"``, ``"at"`` or ``"charge"``.
    """

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class DroneState:
    """Where a drone left in a re-plan is now, and what it has left.

    Attributes
    ----------
    drone:
        Its number in the first plan.
    at:
        ``(x, y)`` local metres of the drone in the air, or ``None`` on the ground at its depot.
    charge:
        Its charge now, a fraction of full.
    charge_from:
        ``"given"``, or ``"plan"``: computed from the air time its route flew (module docstring).
    home_s:
        Air time of the flight home and the landing, seconds (0 on the ground): the
        drone's ``ready_s`` in the re-plan.
    charge_at_depot:
        Its charge on landing (its initial charge in the re-plan).
    """

    drone: int
    at: tuple[float, float] | None
    charge: float
    charge_from: str
    home_s: float
    charge_at_depot: float


@dataclass(frozen=True, eq=False)
class Replan:
    """A re-plan and what it started from.

    Attributes
    ----------
    plan:
        The new routes, numbered as the first plan (waypoint indices of its points, drone
        numbers of its fleet); lost drones have no route. Route times count from now and
        include the flight home (:attr:`DroneState.home_s`).
    problem:
        The first plan's problem (every waypoint and drone): what the exports take with ``plan``.
    done:
        Sorted waypoint indices left out as done.
    lost:
        Sorted numbers of the lost drones.
    states:
        One :class:`DroneState` per drone left, in drone order.
    """

    plan: RoutePlan
    problem: SurveyProblem
    done: tuple[int, ...]
    lost: tuple[int, ...]
    states: tuple[DroneState, ...]

    def to_dict(self, grid: WaypointGrid | None = None) -> dict[str, Any]:
        """The plan document (:meth:`RoutePlan.to_dict`) with a ``replan`` member: ``done``,
        ``lost`` and per drone left ``drone``, ``at`` (``[lat, lon]`` for a WGS84 ``grid``,
        ``[x, y]`` metres otherwise; ``null`` on the ground), ``charge``, ``charge_from``,
        ``home_s`` and ``charge_at_depot``."""
        out = self.plan.to_dict()
        drones = []
        for state in self.states:
            at: list[float] | None = None
            if state.at is not None:
                at = [float(state.at[0]), float(state.at[1])]
                if grid is not None and grid.projection is not None:
                    lon, lat = grid.projection.to_lonlat(*state.at)
                    at = [float(lat), float(lon)]
            drones.append({
                "drone": state.drone,
                "at": at,
                "charge": round(state.charge, 6),
                "charge_from": state.charge_from,
                "home_s": round(state.home_s, 3),
                "charge_at_depot": round(state.charge_at_depot, 6),
            })
        out["replan"] = {"done": list(self.done), "lost": list(self.lost), "drones": drones}
        return out


def charge_at(problem: SurveyProblem, drone: int, sorties: Sequence[Sequence[int]], last: int) -> float:
    """Charge of ``drone`` flying ``sorties`` at the end of its hover over waypoint ``last``
    (one of them): the charge its sortie started with less the air time flown since take-off.

    The sortie's starting charge follows :func:`~rocsafe_dbn.survey.routing.evaluate_route`:
    the initial charge for the first sortie unless it does not fit (then a recharge), full
    after every recharge. Without a battery limit the charge never falls.
    """
    spec = problem.drones[drone]
    clean = [np.asarray(s, dtype=np.int64) for s in sorties if len(s)]
    if not spec.has_battery_limit:
        return spec.initial_charge
    depot = problem.depots[drone]
    charge = spec.initial_charge
    for number, sortie in enumerate(clean):
        path = np.vstack([depot, problem.xy[sortie], depot])
        legs = np.linalg.norm(np.diff(path, axis=0), axis=1)
        air = spec.takeoff_landing_s + legs.sum() / spec.speed_m_s + len(sortie) * spec.sample_time_s
        used = air / spec.flight_time_s
        if number > 0 or charge - used < problem.reserve - 1e-12:
            charge = 1.0
        where = np.flatnonzero(sortie == last)
        if len(where):
            i = int(where[0])
            flown = (spec.climb_s + legs[: i + 1].sum() / spec.speed_m_s
                     + (i + 1) * spec.sample_time_s)
            return charge - flown / spec.flight_time_s
        charge -= used
    raise ValueError(f"waypoint {last} is not on drone {drone}'s route")


@dataclass(frozen=True, eq=False)
class ReplanStart:
    """The re-plan instance, checked and built (:func:`prepare_replan`).

    Attributes
    ----------
    problem:
        The first plan's problem.
    todo:
        ``(m,)`` int64 indices (in ``problem``) of the waypoints not done.
    left:
        Numbers of the drones not lost.
    sub:
        The instance planned: the waypoints ``todo``, the drones ``left`` with the charges
        they land with as initial charges and their flights home as ``ready_s``.
    done, lost, states:
        As :class:`Replan`.
    """

    problem: SurveyProblem
    todo: np.ndarray
    left: tuple[int, ...]
    sub: SurveyProblem
    done: tuple[int, ...]
    lost: tuple[int, ...]
    states: tuple[DroneState, ...]


def prepare_replan(
    problem: SurveyProblem,
    routes: Sequence[Sequence[Sequence[int]]],
    done: Iterable[int] = (),
    lost: Iterable[int] = (),
    at: Sequence[tuple[float, float] | None] | None = None,
    charge: Sequence[float] | None = None,
) -> ReplanStart:
    """Check a re-plan's inputs and build its instance (cheap: nothing is planned).

    Parameters are those of :func:`replan`.

    Raises
    ------
    ReplanError
        As :func:`replan`, with the input at fault as its ``key``.
    """
    K, n = problem.k, problem.n
    if len(routes) != K:
        raise ReplanError("plan", f"routes must give the sorties of every drone ({K}), got {len(routes)}")
    lost_set = set()
    for k in lost:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < K:
            raise ReplanError("lost", f"lost drone {k!r}: no such drone; the plan has drones 0 to {K - 1}")
        lost_set.add(int(k))
    left = [k for k in range(K) if k not in lost_set]
    if not left:
        raise ReplanError("lost", f"every drone is lost ({', '.join(map(str, sorted(lost_set)))}): none "
                          "is left to fly the rest")
    done_set = set()
    for w in done:
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 0 <= w < n:
            raise ReplanError("done", f"done waypoint {w!r} is not in the plan, whose waypoints are 0 to {n - 1}")
        done_set.add(int(w))
    todo = np.array([w for w in range(n) if w not in done_set], dtype=np.int64)
    if len(todo) == 0:
        raise ReplanError("done", f"all {n} waypoints are done: nothing is left to re-plan")
    names = ", ".join(map(str, left))
    if at is not None and len(at) != len(left):
        raise ReplanError("at", f"give one position (--at) per drone left ({len(left)}: drones {names}), "
                          f"got {len(at)}")
    if charge is not None and len(charge) != len(left):
        raise ReplanError("charge", f"give one charge per drone left ({len(left)}: drones {names}), "
                          f"got {len(charge)}")

    states = []
    for j, k in enumerate(left):
        spec = problem.drones[k]
        order = [int(w) for s in routes[k] for w in s]
        visited = [w for w in order if w in done_set]
        here: tuple[float, float] | None
        if at is not None:
            here = None if at[j] is None else (float(at[j][0]), float(at[j][1]))  # type: ignore[index]
        else:
            here = None if not visited else tuple(problem.xy[visited[-1]].tolist())  # type: ignore[assignment]
        if charge is not None:
            now, source = float(charge[j]), "given"
            if not 0 <= now <= 1:
                raise ReplanError("charge", f"charge of drone {k} must be a fraction in [0, 1], got {charge[j]!r}")
        else:
            now = charge_at(problem, k, routes[k], visited[-1]) if visited else spec.initial_charge
            source = "plan"
        home_s = 0.0
        if here is not None:
            home_m = math.hypot(here[0] - problem.depots[k][0], here[1] - problem.depots[k][1])
            home_s = home_m / spec.speed_m_s + spec.descent_s
        landed = now - home_s / spec.flight_time_s if spec.has_battery_limit else now
        if spec.has_battery_limit and landed < problem.reserve - 1e-9:
            raise ReplanError(
                "charge" if charge is not None else "at",
                f"drone {k} has {now:.1%} charge and needs {home_s:.1f} s to fly home and land, "
                f"which leaves {landed:.1%}, below the {problem.reserve:.0%} reserve: give it a "
                "larger charge, a position nearer its depot, or count it as lost",
            )
        states.append(DroneState(k, here, float(now), source, float(home_s), float(min(1.0, max(0.0, landed)))))

    drones = tuple(DroneSpec(**{**problem.drones[s.drone].to_dict(), "initial_charge": s.charge_at_depot})
                   for s in states)
    sub = SurveyProblem(problem.xy[todo], problem.depot, drones, problem.reserve,
                        problem.depots[left], [s.home_s for s in states])  # type: ignore[arg-type]
    return ReplanStart(problem, todo, tuple(left), sub, tuple(sorted(done_set)), tuple(sorted(lost_set)),
                       tuple(states))


def replan(
    problem: SurveyProblem,
    routes: Sequence[Sequence[Sequence[int]]],
    done: Iterable[int] = (),
    lost: Iterable[int] = (),
    at: Sequence[tuple[float, float] | None] | None = None,
    charge: Sequence[float] | None = None,
    method: Method = Method.SOLVER,
    time_limit_s: float = 30.0,
    backend: Backend = Backend.AUTO,
    progress: bool = False,
    seed: int = 0,
) -> Replan:
    """Re-plan the waypoints not done among the drones not lost (module docstring).

    Parameters
    ----------
    problem:
        The first plan's problem: every waypoint, depot and drone.
    routes:
        Per drone of ``problem``, the sorties (waypoint indices) of the plan being flown
        (empty for a drone without a route); the defaults of ``at`` and ``charge`` come from them.
    done:
        Indices of the waypoints already visited.
    lost:
        Numbers of the drones lost.
    at:
        Per drone left (in drone order), its ``(x, y)`` position in ``problem``'s metres, in the
        air, or ``None`` for on the ground at its depot; default: over its last done waypoint.
    charge:
        Per drone left, its charge now (a fraction of full); default: from the plan.
    method, time_limit_s, backend, progress, seed:
        As :func:`~rocsafe_dbn.survey.routing.plan_routes`.

    Returns
    -------
    Replan
        The new routes in the first plan's numbering, and each drone's state.

    Raises
    ------
    ReplanError
        (a ``ValueError``) On an unknown drone or waypoint, every drone lost, every waypoint
        done, ``at`` or ``charge`` not one per drone left, a charge outside ``[0, 1]``, or a
        drone in the air that cannot reach its depot above the battery reserve.
    ValueError
        From :func:`~rocsafe_dbn.survey.routing.plan_routes` (a waypoint out of every
        battery's range, the OR-Tools backend with drones in the air).
    """
    start = prepare_replan(problem, routes, done, lost, at, charge)
    return solve_replan(start, method, time_limit_s, backend, progress, seed)


def solve_replan(
    start: ReplanStart,
    method: Method = Method.SOLVER,
    time_limit_s: float = 30.0,
    backend: Backend = Backend.AUTO,
    progress: bool = False,
    seed: int = 0,
) -> Replan:
    """Plan a :class:`ReplanStart` (what :func:`replan` does after checking its inputs)."""
    new = plan_routes(start.sub, method, time_limit_s=time_limit_s, backend=backend, progress=progress, seed=seed)
    left, todo = start.left, start.todo
    mapped = tuple(
        DroneRoute(
            drone=left[r.drone],
            sorties=tuple(todo[s] for s in r.sorties),
            recharges=r.recharges,
            length_m=r.length_m,
            air_time_s=r.air_time_s,
            time_s=r.time_s,
            min_charge=r.min_charge,
            battery_ok=r.battery_ok,
            sortie_air_s=r.sortie_air_s,
        )
        for r in new.routes
    )
    plan = RoutePlan(mapped, new.method, new.backend, new.longest_time_s, new.lower_bound_time_s,
                     new.even_split_time_s)
    return Replan(plan, start.problem, start.done, start.lost, start.states)


@dataclass(frozen=True)
class PlanDocument:
    """What a plan document says (:func:`read_plan_document`).

    Attributes
    ----------
    routes:
        Per drone of the fleet, its sorties (empty for a drone without a route).
    done:
        Waypoints an earlier re-plan recorded as done (empty for a first plan).
    lost:
        Drones an earlier re-plan recorded as lost.
    landed:
        Per drone of an earlier re-plan, the charge it landed with (``charge_at_depot``):
        its charge at the start of its new route.
    """

    routes: list[list[list[int]]]
    done: set[int]
    lost: set[int]
    landed: dict[int, float]

    def problem_for(self, problem: SurveyProblem) -> SurveyProblem:
        """``problem`` with the drones of an earlier re-plan starting at the charge they landed
        with (the default charges of the next re-plan count from it); ``problem`` itself for a
        first plan."""
        if not self.landed:
            return problem
        specs = list(problem.drones)
        for k, value in self.landed.items():
            specs[k] = DroneSpec(**{**specs[k].to_dict(), "initial_charge": value})
        return SurveyProblem(problem.xy, problem.depot, tuple(specs), problem.reserve, problem.depots)


def read_plan_document(document: Mapping[str, Any], problem: SurveyProblem, source: str = "plan") -> PlanDocument:
    """The sorties per drone of a plan document (``rocsafe-dbn plan --json``, the app's
    ``plan.json``, or a re-plan's), with what an earlier re-plan recorded (its ``replan``
    member: the waypoints done, the drones lost, the charges they landed with).

    Every route is checked against ``problem``: its length must be the one the document gives
    (to 1 cm), so a plan read with other points, depots or drones is refused.

    Raises
    ------
    ReplanError
        (key ``"plan"``) Naming the member of ``document`` that is malformed or does not
        match ``problem``.
    """
    if not isinstance(document, Mapping) or not isinstance(document.get("routes"), list):
        raise ReplanError("plan", f"{source}: not a plan (a JSON object with a routes list, as "
                         "`rocsafe-dbn plan --json` writes)")
    K, n = problem.k, problem.n
    routes: list[list[list[int]]] = [[] for _ in range(K)]
    seen: dict[int, int] = {}
    given: set[int] = set()
    for j, route in enumerate(document["routes"]):
        where = f"{source}: routes.{j}"
        if not isinstance(route, Mapping):
            raise ReplanError("plan", f"{where}: must be an object with drone and sorties")
        k = route.get("drone")
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < K:
            raise ReplanError("plan", f"{where}.drone: {k!r} is not a drone of the fleet given (0 to {K - 1})")
        if k in given:
            raise ReplanError("plan", f"{where}.drone: drone {k} has two routes")
        given.add(k)
        sorties = route.get("sorties")
        if not isinstance(sorties, list) or not all(isinstance(s, list) for s in sorties):
            raise ReplanError("plan", f"{where}.sorties: must be a list of lists of waypoint indices")
        for s in sorties:
            for w in s:
                if isinstance(w, bool) or not isinstance(w, int) or not 0 <= w < n:
                    raise ReplanError("plan", f"{where}.sorties: waypoint {w!r} is not one of the {n} points given")
                if w in seen:
                    raise ReplanError("plan", f"{where}.sorties: waypoint {w} is also on drone {seen[w]}'s route")
                seen[w] = k
        routes[k] = [list(s) for s in sorties if s]
        length = route.get("length_m")
        if isinstance(length, (int, float)) and not isinstance(length, bool) and routes[k]:
            flown = evaluate_route(problem, k, routes[k]).length_m
            if abs(flown - length) > _PLAN_MATCH_M:
                raise ReplanError(
                    "plan",
                    f"{where}: drone {k}'s route is {flown:.3f} m long on the points, depots and "
                    f"drones given, but the plan says {length:.3f} m: give the points file, "
                    "drones and depot the plan was made with"
                )
    previous = document.get("replan") or {}
    if not isinstance(previous, Mapping):
        raise ReplanError("plan", f"{source}: replan must be an object (done, lost, drones)")
    done: set[int] = set()
    lost: set[int] = set()
    landed: dict[int, float] = {}
    for name, into, limit in (("done", done, n), ("lost", lost, K)):
        for v in previous.get(name, []):
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < limit:
                raise ReplanError("plan", f"{source}: replan.{name}: {v!r} is not one of the plan's "
                                  f"{'waypoints' if name == 'done' else 'drones'} (0 to {limit - 1})")
            into.add(v)
    for entry in previous.get("drones", []):
        k = entry.get("drone") if isinstance(entry, Mapping) else None
        value = entry.get("charge_at_depot") if isinstance(entry, Mapping) else None
        if (isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < K
                or isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1):
            raise ReplanError("plan", f"{source}: replan.drones: {entry!r} is not a drone number with "
                              "its charge_at_depot")
        landed[k] = float(value)
    missing = [w for w in range(n) if w not in seen and w not in done]
    if missing:
        raise ReplanError("plan", f"{source}: waypoint {missing[0]} is on no route and not done: the plan "
                         f"was made for other points ({len(missing)} such waypoints)")
    return PlanDocument(routes, done, lost, landed)


def read_done_csv(path: str | PathLike[str], grid: WaypointGrid) -> list[int]:
    """Waypoint indices from a CSV of done waypoints, one per row.

    The first line names the columns: ``waypoint`` (the index in the points file), or
    ``lat`` and ``lon`` (``x`` and ``y`` metres for planar points), matched to the nearest
    waypoint, which must be within half the smaller grid spacing. Other columns (a time, a
    drone) are ignored; a row may leave ``waypoint`` empty and give the coordinates. Blank
    lines and lines starting with ``#`` are skipped.

    Raises
    ------
    ValueError
        Naming the file and line of a row that is not a number or matches no waypoint.
    """
    from scipy.spatial import cKDTree

    with open(path, newline="", encoding="utf-8") as handle:
        # Comment and blank lines are skipped; the rest keep their line numbers for messages.
        lines = [(number, text) for number, text in enumerate(handle.read().splitlines(), start=1)
                 if text.strip() and not text.lstrip().startswith("#")]
    rows = list(csv.reader(text for _, text in lines))
    fields = [f.strip().lower() for f in rows[0]] if rows else []
    a, b = ("lat", "lon") if grid.projection is not None else ("x", "y")
    if "waypoint" not in fields and not {a, b} <= set(fields):
        raise ValueError(f"{path}: the first line must name a waypoint column, or {a} and {b} "
                         f"columns; got {', '.join(fields) or 'nothing'}")
    tree = cKDTree(grid.xy)
    tolerance = 0.5 * min(grid.spacing)
    out = []
    for (line, _), values in zip(lines[1:], rows[1:]):
        row = dict(zip(fields, (v.strip() for v in values)))
        index = row.get("waypoint") or ""
        if index:
            try:
                w = int(index)
            except ValueError:
                raise ValueError(f"{path}: line {line}: waypoint {index!r} is not an index") from None
            if not 0 <= w < grid.n_points:
                raise ValueError(f"{path}: line {line}: waypoint {w} is not in the plan, whose "
                                 f"waypoints are 0 to {grid.n_points - 1}")
            out.append(w)
            continue
        try:
            p, q = float(row.get(a) or "nan"), float(row.get(b) or "nan")
        except ValueError:
            raise ValueError(f"{path}: line {line}: {a}, {b} must be numbers, got "
                             f"{row.get(a)!r}, {row.get(b)!r}") from None
        if not (math.isfinite(p) and math.isfinite(q)):
            raise ValueError(f"{path}: line {line}: give a waypoint index or {a} and {b}")
        x, y = (grid.projection.to_local(q, p) if grid.projection is not None else (p, q))
        distance, nearest = tree.query([float(x), float(y)])
        if distance > tolerance:
            raise ValueError(
                f"{path}: line {line}: {a} {p}, {b} {q} is {distance:.1f} m from the nearest "
                f"waypoint ({int(nearest)}), more than half the spacing ({tolerance:.1f} m): not a "
                "waypoint of the plan"
            )
        out.append(int(nearest))
    return out
