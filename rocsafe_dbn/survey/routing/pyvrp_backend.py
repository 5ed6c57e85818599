"""PyVRP backend: a search on a cap on every drone's route time (no battery limits).

PyVRP minimises a sum of costs, not the longest route, so the longest route is reached
by a search on a cap ``C``: every vehicle gets ``shift_duration = C`` (violations are
penalised inside PyVRP's search and reported as infeasible), the objective is the total
duration, and each trial starts from the best plan so far. Each trial asks for a cap a
step below the incumbent's longest route (never below the proven lower bound). PyVRP
returns the candidate of least *total* duration, but its iterated local search passes
through many complete plans on the way, some with a shorter longest route: a callback
keeps the one with the least longest route, whether or not it met the cap. A trial ends
as soon as that meets the cap (the next asks for the same step below it), or when it has
not improved for a while (the step is halved, down to a thousandth), so no time is spent
polishing the total duration under a cap that has already been met. On a 1000-waypoint
lattice with 3 drones this reaches about 1.03x the lower bound in 60 s, against
1.04-1.06x with fixed 10 s trials that kept only PyVRP's least-total plan and about 3x
for OR-Tools' global-span objective (README, survey routes).

Times are integer centiseconds inside PyVRP (``_SCALE``); every plan is re-evaluated
in floating point by :func:`~rocsafe_dbn.survey.routing.plan.evaluate_route`.
Heterogeneous drones become one vehicle type per distinct (spec, depot) pair: its own
duration matrix (``profile``, one per distinct spec: leg time at its speed plus its
sample time on arrival at a waypoint, and the take-off and landing time on the leg out of the
depot) and its own start and end depot (PyVRP's
multi-depot ``start_depot``/``end_depot``), so drones at distinct depots are modelled
natively.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial.distance import cdist

from rocsafe_dbn.survey.routing.plan import SurveyProblem

__all__ = ["cap_search"]

_SCALE = 100  # centiseconds
# The least step of the cap below the incumbent: smaller steps than a thousandth only
# restart the search more often for gains the next trial would make anyway.
_MIN_STEP = 1e-3


def _params(ils):
    import pyvrp
    from pyvrp.search import NeighbourhoodParams

    # On a lattice the 10 nearest neighbours (the 8 around a waypoint and 2 more) hold the
    # useful moves; a smaller neighbourhood makes each local search cheaper than with the
    # default 50, and on 1000-waypoint lattices 10 gained more per second than 20.
    return pyvrp.SolveParams(ils=ils, neighbourhood=NeighbourhoodParams(num_neighbours=10))


def _build(problem: SurveyProblem):
    import pyvrp

    homes, home_of = np.unique(problem.depots, axis=0, return_inverse=True)
    home_of = np.asarray(home_of).reshape(-1)
    P = len(homes)
    pts = np.vstack([homes, problem.xy])
    dist = cdist(pts, pts)
    specs: list = []
    profile_of: list[int] = []
    for spec in problem.drones:
        if spec not in specs:
            specs.append(spec)
        profile_of.append(specs.index(spec))
    # One vehicle type per distinct (profile, depot, ready time): groups[t] lists its drones.
    keys: list[tuple[int, int, float]] = []
    groups: list[list[int]] = []
    for k in range(problem.k):
        key = (profile_of[k], int(home_of[k]), float(problem.ready_s[k]))
        if key in keys:
            groups[keys.index(key)].append(k)
        else:
            keys.append(key)
            groups.append([k])
    matrices = []
    for spec in specs:
        dur = dist / spec.speed_m_s
        dur[:, P:] += spec.sample_time_s
        # Each route (a sortie) leaves its depot once: its take-off and landing time.
        dur[:P, P:] += spec.takeoff_landing_s
        np.fill_diagonal(dur, 0.0)
        matrices.append(np.rint(dur * _SCALE).astype(np.int64))
    locations = [pyvrp.Location(x=float(x), y=float(y)) for x, y in pts]
    # Client i (0-based, as in routes) sits at location P + i; locations 0..P-1 are depots.
    clients = [pyvrp.Client(location=P + i) for i in range(problem.n)]
    depots = [pyvrp.Depot(location=j) for j in range(P)]
    return locations, clients, depots, keys, groups, matrices, P


def cap_search(
    problem: SurveyProblem,
    initial: Sequence[Sequence[int]],
    lower_s: float,
    time_limit_s: float,
    seed: int = 0,
    on_progress: Callable[[float, float], None] | None = None,
    air_limit_s: Sequence[float] | None = None,
) -> list[list[int]]:
    """Single-sortie routes minimising the longest route time within ``time_limit_s``.

    Parameters
    ----------
    problem:
        The instance; battery limits are ignored here (the caller uses OR-Tools for those).
    initial:
        A route (waypoint indices) per drone to start from, e.g. nearest neighbour.
    lower_s:
        A lower bound on the longest route time; the search stops at it.
    time_limit_s:
        Wall-clock budget, seconds.
    seed:
        PyVRP's random seed.
    on_progress:
        Called as ``on_progress(elapsed_s, best_longest_s)`` after every trial.
    air_limit_s:
        Optional per-drone hard limit on the route time, seconds (``inf`` for none): with
        battery drones, the air time their *initial* charge allows, so that the routes
        need no recharge (single sorties). A drone's shift is the smaller of the cap and
        its limit, and a result is kept only if every route is within its limit (minus
        the worst-case centisecond rounding of its legs). ``initial`` must satisfy it.

    Returns
    -------
    list of list of int
        The best routes found (never worse than ``initial``).
    """
    import pyvrp
    from pyvrp.exceptions import PenaltyBoundWarning
    from pyvrp.IteratedLocalSearch import IteratedLocalSearchCallbacks, IteratedLocalSearchParams

    start = time.perf_counter()
    locations, clients, depots, keys, groups, matrices, P = _build(problem)
    drone_type = {k: t for t, ks in enumerate(groups) for k in ks}
    # A drone ready at its depot only later (a re-plan) has that much less shift; its
    # vehicle type is its own (_build groups by ready time too).
    ready_cs = (problem.ready_s * _SCALE).tolist()
    type_ready = [ready_cs[ks[0]] for ks in groups]
    last_ready = max(ready_cs)

    def route_time(k: int, route: Sequence[int]) -> float:
        profile, home = keys[drone_type[k]][:2]
        m = matrices[profile]
        nodes = [home, *[w + P for w in route], home]
        return float(sum(m[a, b] for a, b in itertools.pairwise(nodes))) if route else 0.0

    def longest(routes: Sequence[Sequence[int]]) -> float:
        return max(ready_cs[k] + route_time(k, r) for k, r in enumerate(routes))

    limits = [math.inf] * problem.k if air_limit_s is None else [float(a) for a in air_limit_s]
    # Each leg's duration is rounded to the nearest centisecond: at most 0.5 per leg.
    limit_cs = [a * _SCALE - 0.5 * (problem.n + 1) for a in limits]
    type_limit = [limit_cs[ks[0]] for ks in groups]

    def within(routes: Sequence[Sequence[int]]) -> bool:
        return all(route_time(k, r) <= limit_cs[k] for k, r in enumerate(routes))

    class Watch(IteratedLocalSearchCallbacks):
        """The complete candidate with the least longest route seen in one trial."""

        def __init__(self, bar: float) -> None:
            self.longest, self.solution, self.when = bar, None, time.perf_counter()

        def see(self, solution) -> None:
            routes = solution.routes()
            value = max((type_ready[r.vehicle_type()] + r.duration() for r in routes), default=0)
            value = max(value, last_ready)
            if (
                value < self.longest
                and solution.is_complete()
                and all(r.duration() <= type_limit[r.vehicle_type()] for r in routes)
            ):
                self.longest, self.solution, self.when = value, solution, time.perf_counter()

        def on_iteration(self, current, candidate, best, cost_evaluator) -> None:
            self.see(candidate)

        def on_best(self, best) -> None:
            self.see(best)  # after the exhaustive search, which on_iteration does not see

    best = [list(map(int, r)) for r in initial]
    hi = longest(best)
    floor = lower_s * _SCALE
    # Ask for ``hi * (1 - step)``; reaching it keeps the step, a trial that stalls short
    # of it halves the step. Plain bisection from the lower bound wastes the budget on
    # caps no heuristic reaches, and a failed cap proves nothing, so it must not become a
    # hard lower end.
    step = max(_MIN_STEP, min(0.02, 0.5 * (hi - floor) / hi)) if hi > floor else 0.0
    # A trial that finds no shorter longest route for this long is stalled.
    patience_s = min(5.0, max(0.5, time_limit_s / 12))
    trial = 0
    while True:
        elapsed = time.perf_counter() - start
        remaining = time_limit_s - elapsed
        if remaining < 0.5 or hi <= floor * 1.0001:
            break
        cap = int(max(floor, hi * (1 - step)))
        slice_s = max(0.5, min(remaining, time_limit_s / 4))
        vehicle_types = [
            pyvrp.VehicleType(
                num_available=len(groups[t]),
                shift_duration=int(min(cap - type_ready[t], max(0.0, limit_cs[groups[t][0]]))),
                unit_distance_cost=0,
                unit_duration_cost=1,
                profile=keys[t][0],
                start_depot=keys[t][1],
                end_depot=keys[t][1],
            )
            for t in range(len(groups))
        ]
        data = pyvrp.ProblemData(
            locations=locations,
            clients=clients,
            depots=depots,
            vehicle_types=vehicle_types,
            distance_matrices=matrices,
            duration_matrices=matrices,
        )
        init = _to_solution(pyvrp, data, best, groups)
        watch = Watch(hi)
        deadline = time.perf_counter() + min(slice_s, remaining)

        def stop(
            best_cost: int, watch: Watch = watch, deadline: float = deadline, cap: int = cap
        ) -> bool:
            now = time.perf_counter()
            return now > deadline or watch.longest <= cap or now - watch.when > patience_s

        params = _params(IteratedLocalSearchParams(callbacks=watch))
        with warnings.catch_warnings():
            # A cap beyond the search's reach is expected here; PyVRP's warning that its
            # penalty hit the maximum says no more than that.
            warnings.simplefilter("ignore", PenaltyBoundWarning)
            pyvrp.solve(
                data,
                stop=stop,
                seed=seed + trial,
                collect_stats=False,
                display=False,
                initial_solution=init,
                params=params,
            )
        trial += 1
        reached = False
        if watch.solution is not None:
            routes = _from_solution(watch.solution, groups, problem.k)
            value = longest(routes)
            if value < hi and within(routes):
                best, hi = routes, value
                reached = value <= cap
        if not reached:
            step = max(_MIN_STEP, step / 2)
        if on_progress is not None:
            on_progress(time.perf_counter() - start, hi / _SCALE)
    return best


def _to_solution(pyvrp, data, routes: Sequence[Sequence[int]], groups: list[list[int]]):
    out = []
    for t, ks in enumerate(groups):
        for k in ks:
            if routes[k]:
                out.append(pyvrp.Route(data, [int(w) for w in routes[k]], t))
    return pyvrp.Solution(data, out)


def _from_solution(solution, groups: list[list[int]], drones: int) -> list[list[int]]:
    routes: list[list[int]] = [[] for _ in range(drones)]
    free = {t: list(ks) for t, ks in enumerate(groups)}
    for route in solution.routes():
        k = free[route.vehicle_type()].pop(0)
        routes[k] = [int(a.idx) for a in route if a.is_client()]
    return routes


def battery_sorties(
    problem: SurveyProblem, time_limit_s: float, seed: int = 0
) -> list[list[list[int]]] | None:
    """Sorties within every drone's full battery, from PyVRP, dealt out to the drones.

    Each sortie is a PyVRP route: one vehicle type per drone type and depot, as many
    vehicles as waypoints, ``shift_duration`` the drone's usable air time from full, and
    the total air time plus the recharge time per sortie (``fixed_cost``) as the
    objective: for identical drones a balanced plan's longest route is
    ``(total air + R (sorties - K)) / K``, so this is what balancing then spreads (and
    PyVRP is good at it, a duration-limited VRP). Its routes are then dealt to the drones of their type, longest
    first, each to the drone whose time so far (air plus a recharge per extra sortie) is
    least: a start for :func:`~rocsafe_dbn.survey.routing.sortie_search.sortie_search`,
    which balances the drones and accounts for initial charges. ``None`` if PyVRP finds
    no feasible plan in time.
    """
    import pyvrp
    from pyvrp.stop import MaxRuntime

    locations, clients, depots, keys, groups, matrices, _ = _build(problem)
    vehicle_types = []
    for t, ks in enumerate(groups):
        spec = problem.drones[ks[0]]
        # Each leg is rounded to the nearest centisecond: keep 0.5 per leg in hand.
        usable = spec.usable_s(1.0, problem.reserve) * _SCALE - 0.5 * (problem.n + 1)
        vehicle_types.append(
            pyvrp.VehicleType(
                num_available=problem.n,
                shift_duration=int(max(0.0, usable)) if math.isfinite(usable) else 2**62,
                fixed_cost=round(spec.recharge_time_s * _SCALE),
                unit_distance_cost=0,
                unit_duration_cost=1,
                profile=keys[t][0],
                start_depot=keys[t][1],
                end_depot=keys[t][1],
            )
        )
    data = pyvrp.ProblemData(
        locations=locations,
        clients=clients,
        depots=depots,
        vehicle_types=vehicle_types,
        distance_matrices=matrices,
        duration_matrices=matrices,
    )
    result = pyvrp.solve(
        data, stop=MaxRuntime(max(0.1, time_limit_s)), seed=seed, collect_stats=False, display=False,
        params=_params(pyvrp.IteratedLocalSearchParams()),
    )
    if not result.best.is_feasible():
        return None
    out: list[list[list[int]]] = [[] for _ in range(problem.k)]
    clock = problem.ready_s.tolist()  # zeros but in a re-plan
    routes = sorted(result.best.routes(), key=lambda r: -r.duration())
    for route in routes:
        ks = groups[route.vehicle_type()]
        k = min(ks, key=lambda j: (clock[j], j))
        spec = problem.drones[k]
        clock[k] += route.duration() / _SCALE + (spec.recharge_time_s if out[k] else 0.0)
        out[k].append([int(a.idx) for a in route if a.is_client()])
    return out
