"""OR-Tools routing backend: battery limits with recharges at the depot.

Model. Nodes ``0..K-1`` are the drones' depots (drone ``k`` starts and
ends at node ``k``, through ``RoutingIndexManager``'s per-vehicle starts and ends, so
drones may have distinct depots); nodes ``K..K+n-1`` are the waypoints; then, for every
drone with a finite flight time, a few optional *recharge nodes* (duplicates of that
drone's depot) only that drone may use.

* ``Time`` dimension, per-vehicle transits in centiseconds: flight at the drone's speed
  plus its sample time when leaving a waypoint, plus its take-off and landing time on an
  arc from a depot (or recharge node) to a waypoint (once per sortie), plus its recharge time when leaving one
  of its recharge nodes. Objective: the sum of route times plus a global-span cost on
  the end times (the longest route), weighted so that the span dominates.
* ``Charge`` dimension (battery drones): cumul = remaining charge in 1/10000 of full,
  transits are minus the air time over the flight time, rounded *up* so that the model
  never overestimates the charge. The start cumul is the initial charge, every cumul is
  at least the reserve (so a drone below 5 % can only be at a depot), and the slack, zero
  everywhere else, lets a recharge node raise the charge back to full.

The issue author measured that global-span first solutions put every waypoint on one
drone from about 400 waypoints, where local search accepts no move; so the search is
warm-started from the nearest-neighbour round robin (``ReadAssignmentFromRoutes`` after
``CloseModelWithParameters``) with guided local search until the time limit.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial.distance import cdist

from rocsafe_dbn.survey.routing.plan import SurveyProblem

__all__ = ["solve_ortools"]

_SCALE = 100  # centiseconds
_CHARGE_UNITS = 10_000
_SPAN_WEIGHT = 100


def solve_ortools(
    problem: SurveyProblem,
    initial: Sequence[Sequence[Sequence[int]]],
    time_limit_s: float,
    on_progress: Callable[[float, float], None] | None = None,
) -> list[list[list[int]]] | None:
    """Sorties per drone from OR-Tools, warm-started from ``initial`` (sorties per drone).

    Returns ``None`` if OR-Tools finds no solution within the time limit (the caller keeps
    the warm start).
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    start_clock = time.perf_counter()
    n, K = problem.n, problem.k
    W = K  # node of waypoint 0
    # Recharge nodes per battery drone: what the warm start uses plus slack for the search.
    extra = [0] * K
    for k, spec in enumerate(problem.drones):
        if spec.has_battery_limit:
            extra[k] = len(initial[k]) + 2
    owner = [k for k in range(K) for _ in range(extra[k])]
    R = W + n  # node of the first recharge node
    nodes = R + len(owner)
    pts = np.vstack([problem.depots, problem.xy, problem.depots[owner].reshape(-1, 2)])
    dist = cdist(pts, pts)

    manager = pywrapcp.RoutingIndexManager(nodes, K, list(range(K)), list(range(K)))
    routing = pywrapcp.RoutingModel(manager)

    time_cb, charge_cb = [], []
    for k, spec in enumerate(problem.drones):
        leave = np.zeros(nodes)
        leave[W:R] = spec.sample_time_s
        air = dist / spec.speed_m_s + leave[:, None]
        # Every sortie leaves a depot (start or recharge node) for a waypoint once: its
        # take-off climb and its landing descent are counted on that arc.
        depot_rows = np.r_[0:K, R:nodes]
        air[np.ix_(depot_rows, np.arange(W, R))] += spec.takeoff_landing_s
        service = np.zeros(nodes)
        for j, o in enumerate(owner):
            if o == k:
                service[R + j] = spec.recharge_time_s
        t = np.rint((air + service[:, None]) * _SCALE).astype(np.int64)
        np.fill_diagonal(t, 0)
        time_cb.append(routing.RegisterTransitMatrix(t.tolist()))
        if spec.has_battery_limit:
            c = -np.ceil(air / spec.flight_time_s * _CHARGE_UNITS).astype(np.int64)
            np.fill_diagonal(c, 0)
            charge_cb.append(routing.RegisterTransitMatrix(c.tolist()))
        else:
            charge_cb.append(routing.RegisterTransitMatrix(np.zeros((nodes, nodes), np.int64).tolist()))
        routing.SetArcCostEvaluatorOfVehicle(time_cb[k], k)

    horizon = int(dist[:K, W:R].max(axis=0).sum() * 2 / min(d.speed_m_s for d in problem.drones) * _SCALE)
    horizon += int(
        sum((d.sample_time_s * n + (d.recharge_time_s + d.takeoff_landing_s) * (extra[k] + 1))
            for k, d in enumerate(problem.drones))
        * _SCALE
    )
    routing.AddDimensionWithVehicleTransits(time_cb, 0, horizon, True, "Time")
    time_dim = routing.GetDimensionOrDie("Time")
    time_dim.SetGlobalSpanCostCoefficient(_SPAN_WEIGHT)

    if any(extra):
        routing.AddDimensionWithVehicleTransitAndCapacity(
            charge_cb, _CHARGE_UNITS, [_CHARGE_UNITS] * K, False, "Charge"
        )
        charge = routing.GetDimensionOrDie("Charge")
        floor = math.ceil(problem.reserve * _CHARGE_UNITS)
        recharge_nodes = set(range(R, nodes))
        for node in range(W, nodes):
            index = manager.NodeToIndex(node)
            if node not in recharge_nodes:
                charge.SlackVar(index).SetValue(0)
            charge.CumulVar(index).SetMin(floor)
        for j, o in enumerate(owner):
            index = manager.NodeToIndex(R + j)
            # Only its owner may use a recharge node (-1: the node is left out).
            routing.VehicleVar(index).SetValues([-1, o])
            routing.AddDisjunction([index], 0)
        for k, spec in enumerate(problem.drones):
            start, end = routing.Start(k), routing.End(k)
            level = math.floor(spec.initial_charge * _CHARGE_UNITS) if spec.has_battery_limit else _CHARGE_UNITS
            charge.CumulVar(start).SetValue(level)
            charge.SlackVar(start).SetValue(0)
            if spec.has_battery_limit:
                charge.CumulVar(end).SetMin(floor)

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    remaining = max(1.0, time_limit_s - (time.perf_counter() - start_clock))
    params.time_limit.FromMilliseconds(int(remaining * 1000))
    routing.CloseModelWithParameters(params)

    def on_solution() -> None:
        if on_progress is not None:
            ends = [time_dim.CumulVar(routing.End(k)).Value() for k in range(K)]
            on_progress(time.perf_counter() - start_clock, max(ends) / _SCALE)

    routing.AddAtSolutionCallback(on_solution)

    warm = []
    for k in range(K):
        mine = [R + j for j, o in enumerate(owner) if o == k]
        route: list[int] = []
        for number, sortie in enumerate(initial[k]):
            if number > 0 and mine:
                route.append(mine.pop(0))
            route.extend(int(w) + W for w in sortie)
        warm.append(route)
    # A first sortie the initial charge cannot cover needs a recharge node first.
    for k, spec in enumerate(problem.drones):
        if spec.has_battery_limit and initial[k]:
            first = [k, *[w + W for w in initial[k][0]], k]
            air = sum(dist[a, b] for a, b in itertools.pairwise(first)) / spec.speed_m_s
            air += len(initial[k][0]) * spec.sample_time_s + spec.takeoff_landing_s
            if air > spec.usable_s(spec.initial_charge, problem.reserve):
                used = set(warm[k])
                spare = [R + j for j, o in enumerate(owner) if o == k and R + j not in used]
                if spare:
                    warm[k].insert(0, spare[0])
    assignment = routing.ReadAssignmentFromRoutes(warm, True)
    if assignment is None:
        solution = routing.SolveWithParameters(params)
    else:
        solution = routing.SolveFromAssignmentWithParameters(assignment, params)
    if solution is None:
        return None

    out: list[list[list[int]]] = []
    for k in range(K):
        sorties: list[list[int]] = [[]]
        index = routing.Start(k)
        while not routing.IsEnd(index):
            index = solution.Value(routing.NextVar(index))
            node = manager.IndexToNode(index)
            if W <= node < R:
                sorties[-1].append(node - W)
            elif node >= R:
                sorties.append([])
        out.append([s for s in sorties if s])
    return out
