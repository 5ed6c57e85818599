"""Nearest-neighbour routes with a spatial index (the source's Algorithm 5).

The nearest *unvisited* waypoint is found with a :class:`scipy.spatial.cKDTree` over the
waypoints that were unvisited when the tree was last built: a query asks for the ``k``
nearest and skips visited ones, doubling ``k`` when all are visited, and the tree is
rebuilt over the remaining waypoints once half of its points are gone. Each rebuild
costs ``O(m log m)`` for ``m`` remaining points and halves ``m``, so the whole route costs
``O(n log n)`` tree work plus the skipped candidates, instead of the ``O(n^2)`` of a scan.

Ties (equal distances, common on a lattice) go to the lowest waypoint index, so routes
are deterministic and can be derived by hand.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from rocsafe_dbn.survey.drones import DroneSpec
from rocsafe_dbn.survey.routing.plan import SurveyProblem

__all__ = [
    "UnvisitedIndex",
    "nearest_neighbour_path",
    "round_robin_routes",
    "round_robin_sorties",
    "split_into_sorties",
    "tour_split_sorties",
]

# Distances closer than this (relative to the distance itself) count as ties.
_TIE_RTOL = 1e-12


class UnvisitedIndex:
    """Nearest-unvisited-waypoint queries over a fixed point set, with removal.

    Parameters
    ----------
    xy:
        ``(n, 2)`` float array of waypoint coordinates (metres, planar).

    Notes
    -----
    This object is mutable by design (it records which waypoints are taken); it is a
    working structure inside one route construction, never part of a result.
    """

    def __init__(self, xy: np.ndarray) -> None:
        points = np.asarray(xy, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(f"waypoints must be an (n, 2) array, got shape {points.shape}")
        if not np.isfinite(points).all():
            raise ValueError("waypoint coordinates must be finite")
        self._xy = points
        self._visited = np.zeros(len(points), dtype=bool)
        self._remaining = len(points)
        self._rebuild()

    @property
    def remaining(self) -> int:
        """Number of waypoints not yet removed."""
        return self._remaining

    def _rebuild(self) -> None:
        self._ids = np.flatnonzero(~self._visited)
        self._tree = cKDTree(self._xy[self._ids]) if len(self._ids) else None
        self._gone_since_build = 0

    def remove(self, index: int) -> None:
        """Mark waypoint ``index`` visited."""
        if self._visited[index]:
            raise ValueError(f"waypoint {index} was already visited")
        self._visited[index] = True
        self._remaining -= 1
        self._gone_since_build += 1
        if self._tree is not None and 2 * self._gone_since_build >= len(self._ids):
            self._rebuild()

    def nearest(self, point: Sequence[float]) -> tuple[int, float]:
        """The nearest unvisited waypoint to ``point`` and its distance (lowest index on ties)."""
        if self._remaining == 0 or self._tree is None:
            raise ValueError("no unvisited waypoints remain")
        size = len(self._ids)
        k = min(8, size)
        while True:
            dist, pos = self._tree.query(point, k=k)
            dist = np.atleast_1d(dist)
            pos = np.atleast_1d(pos)
            ids = self._ids[pos]
            alive = ~self._visited[ids]
            if alive.any():
                best = dist[alive].min()
                tied = alive & (dist <= best * (1 + _TIE_RTOL) + 1e-12)
                # Every candidate tied with the best must be in view before choosing the
                # lowest index; if the k-th candidate is itself tied, look further.
                if k == size or dist[-1] > best * (1 + _TIE_RTOL) + 1e-12:
                    return int(ids[tied].min()), float(best)
            if k == size:
                raise AssertionError("unvisited waypoint missing from the index")
            k = min(2 * k, size)

    def pop_nearest(self, point: Sequence[float]) -> tuple[int, float]:
        """Like :meth:`nearest`, and remove the waypoint found."""
        index, dist = self.nearest(point)
        self.remove(index)
        return index, dist


def nearest_neighbour_path(xy: np.ndarray, start: int = 0) -> np.ndarray:
    """Open nearest-neighbour path over all waypoints, beginning at waypoint ``start``.

    Parameters
    ----------
    xy:
        ``(n, 2)`` planar coordinates in metres.
    start:
        Index of the first waypoint.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` int64 permutation of ``0 .. n-1`` beginning with ``start``.

    Examples
    --------
    >>> nearest_neighbour_path(np.array([[0.0, 0.0], [5.0, 0.0], [1.0, 0.0]])).tolist()
    [0, 2, 1]
    """
    points = np.asarray(xy, dtype=float)
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if not (0 <= start < n):
        raise ValueError(f"start must be a waypoint index in 0..{n - 1}, got {start}")
    index = UnvisitedIndex(points)
    order = [start]
    index.remove(start)
    while index.remaining:
        nxt, _ = index.pop_nearest(points[order[-1]])
        order.append(nxt)
    return np.asarray(order, dtype=np.int64)


def round_robin_routes(xy: np.ndarray, depot: Sequence[float] | np.ndarray, drones: int) -> list[np.ndarray]:
    """The source's nearest-neighbour round robin, without battery limits.

    Drones take turns in the order ``0, 1, ..., K-1, 0, ...``; on its turn a drone appends
    to its own route the unvisited waypoint nearest to its current position (its depot
    before its first waypoint).

    Parameters
    ----------
    xy:
        ``(n, 2)`` planar coordinates in metres.
    depot:
        ``(2,)`` depot coordinates in the same frame, shared by every drone, or ``(K, 2)``:
        one depot per drone.
    drones:
        Number of drones ``K >= 1``.

    Returns
    -------
    list of numpy.ndarray
        ``K`` int64 arrays of waypoint indices, one route per drone (depot legs implied).

    Examples
    --------
    Two drones from the origin over four points on a line:

    >>> xy = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    >>> [r.tolist() for r in round_robin_routes(xy, (0.0, 0.0), 2)]
    [[0, 2], [1, 3]]
    """
    if not isinstance(drones, (int, np.integer)) or drones < 1:
        raise ValueError(f"drones must be a positive integer, got {drones!r}")
    points = np.asarray(xy, dtype=float)
    homes = np.asarray(depot, dtype=float)
    if homes.shape == (2,):
        homes = np.repeat(homes[None], drones, axis=0)
    if homes.shape != (drones, 2):
        raise ValueError(f"depot must be (2,) or ({drones}, 2), got shape {homes.shape}")
    here = list(homes)
    routes: list[list[int]] = [[] for _ in range(drones)]
    if len(points) == 0:
        return [np.zeros(0, dtype=np.int64) for _ in range(drones)]
    index = UnvisitedIndex(points)
    turn = 0
    while index.remaining:
        nxt, _ = index.pop_nearest(here[turn])
        routes[turn].append(nxt)
        here[turn] = points[nxt]
        turn = (turn + 1) % drones
    return [np.asarray(r, dtype=np.int64) for r in routes]


def _air_s(spec: DroneSpec, metres: float, waypoints: int) -> float:
    return metres / spec.speed_m_s + waypoints * spec.sample_time_s


def round_robin_sorties(problem: SurveyProblem, earliest_first: bool = False) -> list[list[list[int]]]:
    """Nearest-neighbour round robin with battery limits.

    With ``earliest_first`` the turn goes to the drone whose route time so far (flight,
    sampling, recharges) is smallest, lowest number on ties, instead of strictly in turn:
    a better start for solvers when drones differ.

    As :func:`round_robin_routes`, but on its turn a drone first checks it can fly to its
    nearest unvisited waypoint, sample it and fly back to its own depot without its charge
    falling below the reserve; if not, it flies home, recharges to full and takes the
    nearest unvisited waypoint from its depot instead. A drone that cannot reach that
    waypoint even on a full battery sits the turn out.

    Returns
    -------
    list
        Per drone, a list of sorties, each a list of waypoint indices.

    Raises
    ------
    ValueError
        If some waypoint cannot be reached and returned from by any drone.
    """
    xy, homes, home_dist = problem.xy, problem.depots, problem.home_distance
    K = problem.k
    here = list(homes)
    at_depot = [True] * K
    left = [d.usable_s(d.initial_charge, problem.reserve) for d in problem.drones]
    sorties: list[list[list[int]]] = [[[]] for _ in range(K)]
    index = UnvisitedIndex(xy)
    clock = problem.ready_s.tolist()  # zeros but in a re-plan
    out_of_range = [False] * K
    turn = 0
    idle = 0  # consecutive drones that could not move
    while index.remaining:
        if earliest_first:
            turn = min((k for k in range(K) if not out_of_range[k]), key=lambda k: (clock[k], k))
        spec = problem.drones[turn]
        c = spec.takeoff_landing_s  # paid when a sortie starts: its climb and its landing
        w, d = index.nearest(here[turn])
        start_c = c if at_depot[turn] else 0.0
        need = start_c + _air_s(spec, d + home_dist[turn, w], 1)
        if need > left[turn] and not at_depot[turn]:
            # Fly home and recharge; then take the nearest waypoint from the depot.
            sorties[turn].append([])
            clock[turn] += _air_s(spec, home_dist[turn, sorties[turn][-2][-1]], 0)
            clock[turn] += spec.recharge_time_s
            here[turn], at_depot[turn] = homes[turn], True
            left[turn] = spec.usable_s(1.0, problem.reserve)
            w, d = index.nearest(homes[turn])
            start_c = c
            need = c + _air_s(spec, 2 * d, 1)
        if need > left[turn] and at_depot[turn]:
            full = spec.usable_s(1.0, problem.reserve)
            if need <= full:
                left[turn] = full
                clock[turn] += spec.recharge_time_s
                if sorties[turn][-1]:
                    sorties[turn].append([])
            else:
                idle += 1
                out_of_range[turn] = True
                if idle >= K or all(out_of_range):
                    raise ValueError(
                        f"waypoint {w} is {home_dist[:, w].min():.1f} m from the nearest depot: "
                        "no drone can reach it and return within its battery"
                    )
                turn = (turn + 1) % K
                continue
        idle = 0
        out_of_range = [False] * K
        clock[turn] += start_c + _air_s(spec, d, 1)
        index.remove(w)
        sorties[turn][-1].append(w)
        left[turn] -= start_c + _air_s(spec, d, 1)
        here[turn], at_depot[turn] = xy[w], False
        turn = (turn + 1) % K
    return [[s for s in drone if s] for drone in sorties]


def split_into_sorties(problem: SurveyProblem, drone: int, order: Sequence[int]) -> list[list[int]]:
    """Cut a fixed visiting order into sorties that respect drone ``drone``'s battery.

    Greedy: keep appending the next waypoint while the drone could still return to its
    depot above the reserve; otherwise return, recharge and start a new sortie. A first
    sortie that the initial charge cannot even begin starts after a recharge (which
    :func:`~rocsafe_dbn.survey.routing.plan.evaluate_route` accounts for).

    Raises
    ------
    ValueError
        If a waypoint is out of range on a full battery.
    """
    spec = problem.drones[drone]
    xy, dist0 = problem.xy, problem.home_distance[drone]
    full = spec.usable_s(1.0, problem.reserve)
    left = spec.usable_s(spec.initial_charge, problem.reserve)
    c = spec.takeoff_landing_s  # paid when a sortie starts
    sorties: list[list[int]] = [[]]
    prev = None
    for w in (int(i) for i in order):
        leg = dist0[w] if prev is None else float(np.linalg.norm(xy[w] - xy[prev]))
        start_c = c if prev is None else 0.0
        if start_c + _air_s(spec, leg + dist0[w], 1) > left:
            if c + _air_s(spec, 2 * dist0[w], 1) > full:
                raise ValueError(
                    f"waypoint {w} is {dist0[w]:.1f} m from its depot: drone {drone} cannot "
                    "reach it and return within its battery"
                )
            if sorties[-1]:
                sorties.append([])
            left, leg, start_c = full, dist0[w], c
        sorties[-1].append(w)
        left -= start_c + _air_s(spec, leg, 1)
        prev = w
    return [s for s in sorties if s]


def tour_split_sorties(problem: SurveyProblem, upper_s: float, lower_s: float = 0.0) -> list[list[list[int]]]:
    """Cut one nearest-neighbour tour into consecutive stretches, one per drone.

    A start for the solvers when batteries differ: the round robin hands work to every
    drone in turn, so a drone with little charge soon needs a recharge (``R`` seconds
    that local search rarely removes again, since the longest route only shrinks once
    the whole extra sortie is gone). Here the tour (nearest neighbour from the waypoint
    nearest drone 0's depot) is cut so that each drone's stretch, split into sorties by
    the same greedy rule as :func:`split_into_sorties`, fits a target ``T``; ``T`` is
    bisected between ``lower_s`` and ``upper_s`` over every order of the drones
    (``K <= 4``; otherwise the ``K`` rotations) and both directions of the tour. A
    stretch's time grows with every waypoint added (triangle inequality), so each drone
    takes the longest stretch that fits.

    Returns
    -------
    list
        Per drone, a list of sorties (waypoint indices); the plan whose longest route is
        at most the least feasible ``T`` found, or the round robin's if none is
        feasible below ``upper_s``.
    """
    import itertools

    xy = problem.xy
    K = problem.k
    first = int(np.argmin(problem.home_distance[0]))
    tour = nearest_neighbour_path(xy, first)
    homes = problem.home_distance.tolist()
    specs = problem.drones
    full = [d.usable_s(1.0, problem.reserve) for d in specs]
    start_left = [d.usable_s(d.initial_charge, problem.reserve) for d in specs]
    ready = problem.ready_s.tolist()
    if K <= 4:
        orders = list(itertools.permutations(range(K)))
    else:
        orders = [tuple((j + r) % K for j in range(K)) for r in range(K)]

    def stretch(k: int, order: list[int], legs: list[float], i: int, T: float) -> tuple[int, list[list[int]]]:
        """Longest stretch ``order[i:j]`` drone ``k`` flies within ``T``: (j, sorties)."""
        spec, home = specs[k], homes[k]
        v, s, R, c = spec.speed_m_s, spec.sample_time_s, spec.recharge_time_s, spec.takeoff_landing_s
        left, t, prev = start_left[k], ready[k], -1
        sorties: list[list[int]] = []
        j = i
        while j < len(order):
            w = order[j]
            # A sortie's climb and landing (c) are paid when it starts.
            if prev < 0:
                leg, start_c = home[w], c
                if c + (2 * home[w]) / v + s > left:  # first sortie needs a recharge first
                    if c + 2 * home[w] / v + s > full[k]:
                        break
                    t, left = t + R, full[k]
            else:
                leg, start_c = legs[j - 1], 0.0
            new_t, new_left = t + start_c + leg / v + s, left - start_c - leg / v - s
            if new_left < home[w] / v - 1e-12:  # cannot get home from w: recharge first
                if prev < 0 or c + 2 * home[w] / v + s > full[k]:
                    break
                t = t + home[prev] / v + R
                new_t, new_left = t + c + home[w] / v + s, full[k] - c - home[w] / v - s
                if new_t + home[w] / v > T:
                    break
                sorties.append([])
            elif new_t + home[w] / v > T:
                break
            if not sorties:
                sorties.append([])
            sorties[-1].append(w)
            t, left, prev = new_t, new_left, w
            j += 1
        return j, sorties

    def attempt(T: float):
        for direction in (tour, tour[::-1]):
            order = direction.tolist()
            legs = np.linalg.norm(np.diff(xy[direction], axis=0), axis=1).tolist()
            for drones in orders:
                i = 0
                out: list[list[list[int]]] = [[] for _ in range(K)]
                for k in drones:
                    i, out[k] = stretch(k, order, legs, i, T)
                if i == len(order):
                    return out
        return None

    best = attempt(upper_s)
    if best is None:
        return round_robin_sorties(problem)
    lo, hi = lower_s, upper_s
    for _ in range(40):
        if hi - lo <= 1e-4 * hi:
            break
        mid = 0.5 * (lo + hi)
        found = attempt(mid)
        if found is None:
            lo = mid
        else:
            hi, best = mid, found
    return best
