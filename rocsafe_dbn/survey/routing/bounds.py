"""Lower bounds on the longest route time of any plan (SPEC section 10).

Notation: waypoints ``w_1..w_n``, depot ``o``, drone ``k`` with speed ``v_k``, sample time
``s_k``, recharge time ``R_k``, usable air time ``u0_k`` from its initial charge and ``u_k``
from full (down to the reserve). A plan with longest route time ``T`` gives every drone
at most ``T`` seconds.

*Air time available.* With ``r`` recharges drone ``k`` spends ``r R_k`` seconds charging
and can fly at most ``u0_k + r u_k`` seconds, so within ``T`` it flies at most
``A_k(T) = max_r min(T - r R_k, u0_k + r u_k)`` (``A_k(T) = T`` without a battery limit).

1. *Farthest waypoint.* Whoever visits ``w_i`` flies ``o -> w_i -> o`` at least
   (triangle inequality), so needs ``2 d(o, w_i) / v_k + s_k`` seconds of air time in one
   sortie, plus ``R_k`` if that exceeds ``u0_k`` (it must recharge first); drones with
   ``u_k`` below it cannot visit ``w_i`` at all. ``T >= max_i min_k (that time)``.

2. *Spanning tree.* The union of all routes is a connected multigraph through the depot
   and every waypoint (every sortie is a closed walk through ``o``), so it contains a
   spanning tree of ``{o, w_1..w_n}``: total flown length ``sum_k l_k >= MST``. With
   ``m_k`` waypoints for drone ``k``, ``l_k / v_k + m_k s_k <= A_k(T)``, ``sum m_k = n``.
   ``T`` is feasible only if this linear programme in ``(l_k, m_k) >= 0`` is; ``T >=`` the
   least such ``T`` (bisection; feasibility is monotone in ``T`` since ``A_k`` is
   non-decreasing). For identical drones without battery limits this is
   ``(MST / v + n s) / K``.

3. *Every leg at least the spacing* (the lattice bound; ``delta`` = smallest distance
   between two waypoints, the lattice spacing on a lattice, and ``d0`` = smallest
   depot-waypoint distance). A drone visiting ``m_k >= 1`` waypoints in ``q`` sorties flies
   ``m_k - q`` waypoint-to-waypoint legs (``>= delta`` each) and ``2q`` depot legs; the two
   depot legs at each of the ``q - 1`` sortie changes together are ``>= delta`` (triangle
   inequality) and the first and last are ``>= d0``, so
   ``l_k >= (m_k - 1) delta + 2 d0`` and its air time is ``>= m_k r_k + c_k`` with
   ``r_k = delta / v_k + s_k``, ``c_k = (2 d0 - delta) / v_k``. Hence
   ``m_k <= floor((A_k(T) - c_k) / r_k)`` (or 0), and ``T`` is feasible only if these
   capacities sum to at least ``n``.

The bound is the largest of the three.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import Delaunay, QhullError, cKDTree
from scipy.spatial.distance import pdist, squareform

from rocsafe_dbn.survey.routing.plan import SurveyProblem

__all__ = ["Bounds", "euclidean_mst_length", "lower_bound"]

# Dense distance matrices up to this many points; Delaunay edges beyond.
_DENSE_MST_MAX = 2500


@dataclass(frozen=True)
class Bounds:
    """Lower bounds on the longest route time, seconds (see the module docstring).

    Attributes
    ----------
    farthest_s, spanning_tree_s, spacing_s:
        Bounds 1, 2 and 3.
    mst_m:
        Euclidean minimum spanning tree length of the depot and waypoints, metres.
    min_spacing_m:
        Smallest distance between two waypoints.
    """

    farthest_s: float
    spanning_tree_s: float
    spacing_s: float
    mst_m: float
    min_spacing_m: float

    @property
    def time_s(self) -> float:
        """The lower bound: the largest of the three."""
        return max(self.farthest_s, self.spanning_tree_s, self.spacing_s)


def euclidean_mst_length(points: np.ndarray) -> float:
    """Length of the Euclidean minimum spanning tree of ``(m, 2)`` points.

    Duplicate points are merged first (their zero-length edges would otherwise vanish
    from the sparse graph). Up to 2500 distinct points the MST of the complete graph is
    computed; beyond, of the Delaunay triangulation, which contains a Euclidean MST.
    """
    pts = np.unique(np.asarray(points, dtype=float), axis=0)
    if len(pts) < 2:
        return 0.0
    if len(pts) <= _DENSE_MST_MAX:
        graph = squareform(pdist(pts))
    else:
        try:
            tri = Delaunay(pts)
        except QhullError:  # all points collinear: the MST is the sorted chain
            order = np.lexsort(pts.T[::-1])
            return float(np.linalg.norm(np.diff(pts[order], axis=0), axis=1).sum())
        s = tri.simplices
        edges = np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
        edges = np.unique(np.sort(edges, axis=1), axis=0)
        w = np.linalg.norm(pts[edges[:, 0]] - pts[edges[:, 1]], axis=1)
        graph = coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(len(pts), len(pts)))
    return float(minimum_spanning_tree(graph).sum())


def _air_available(problem: SurveyProblem, T: float) -> np.ndarray:
    """``A_k(T)`` for every drone, ``(K,)``."""
    out = np.empty(problem.k)
    for k, d in enumerate(problem.drones):
        if not d.has_battery_limit:
            out[k] = T
            continue
        u0, u = d.usable_s(d.initial_charge, problem.reserve), d.usable_s(1.0, problem.reserve)
        if d.recharge_time_s == 0:
            out[k] = T if u > 0 else min(T, u0)
            continue
        # min(T - r R, u0 + r u) is maximised where the two lines cross; check the
        # integers on either side (and r = 0).
        cross = (T - u0) / (d.recharge_time_s + u) if u + d.recharge_time_s > 0 else 0.0
        best = min(T, u0)
        for r in {0, max(0, math.floor(cross)), max(0, math.ceil(cross))}:
            best = max(best, min(T - r * d.recharge_time_s, u0 + r * u))
        out[k] = max(best, 0.0)
    return out


def _farthest_bound(problem: SurveyProblem) -> float:
    worst = 0.0
    for i in np.argsort(problem.depot_distance)[::-1][: max(1, min(problem.n, 64))]:
        # The farthest waypoint decides unless battery reachability differs by drone;
        # checking the few farthest keeps it exact in practice and cheap.
        d = problem.depot_distance[i]
        options = []
        for spec in problem.drones:
            need = 2 * d / spec.speed_m_s + spec.sample_time_s
            if need > spec.usable_s(1.0, problem.reserve) + 1e-9:
                continue
            extra = spec.recharge_time_s if need > spec.usable_s(spec.initial_charge, problem.reserve) + 1e-9 else 0.0
            options.append(need + extra)
        if not options:
            raise ValueError(
                f"waypoint {int(i)} is {d:.1f} m from the depot: no drone can fly there and back "
                f"on a full battery (down to the {problem.reserve:.0%} reserve)"
            )
        worst = max(worst, min(options))
    return worst


def _bisect(feasible, hi: float) -> float:
    """Least ``T`` in ``[0, hi]`` with ``feasible(T)`` (monotone), to 1e-7 relative."""
    lo = 0.0
    while not feasible(hi):
        lo, hi = hi, 2 * hi
    for _ in range(200):
        if hi - lo <= 1e-7 * hi:
            break
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return lo


def _spanning_tree_bound(problem: SurveyProblem, mst: float, hi: float) -> float:
    K, n = problem.k, problem.n
    v = np.array([d.speed_m_s for d in problem.drones])
    s = np.array([d.sample_time_s for d in problem.drones])
    # Variables (l_1..l_K, m_1..m_K); constraints l_k/v_k + m_k s_k <= A_k, -sum l <= -mst,
    # -sum m <= -n.
    A = np.zeros((K + 2, 2 * K))
    A[np.arange(K), np.arange(K)] = 1 / v
    A[np.arange(K), K + np.arange(K)] = s
    A[K, :K] = -1.0
    A[K + 1, K:] = -1.0

    def feasible(T: float) -> bool:
        b = np.concatenate([_air_available(problem, T), [-mst, -n]])
        res = linprog(np.zeros(2 * K), A_ub=A, b_ub=b, bounds=(0, None), method="highs")
        return res.status == 0

    return _bisect(feasible, hi)


def _spacing_bound(problem: SurveyProblem, delta: float, hi: float) -> float:
    d0 = float(problem.depot_distance.min())
    v = np.array([d.speed_m_s for d in problem.drones])
    s = np.array([d.sample_time_s for d in problem.drones])
    r = delta / v + s
    c = (2 * d0 - delta) / v
    first = 2 * d0 / v + s  # air time of a drone's first waypoint: m_k >= 1 needs this

    def feasible(T: float) -> bool:
        a = _air_available(problem, T)
        total = 0.0
        for k in range(problem.k):
            if a[k] < first[k] - 1e-9:
                continue
            if r[k] <= 0:
                return True
            total += math.floor((a[k] - c[k]) / r[k] + 1e-9)
        return total >= problem.n

    return _bisect(feasible, hi)


def lower_bound(problem: SurveyProblem) -> Bounds:
    """The three lower bounds of the module docstring for ``problem``.

    Raises
    ------
    ValueError
        If some waypoint is out of every drone's battery range.
    """
    far = _farthest_bound(problem)
    pts = np.vstack([problem.depot, problem.xy])
    mst = euclidean_mst_length(pts)
    if problem.n >= 2:
        dist, _ = cKDTree(problem.xy).query(problem.xy, k=2)
        delta = float(dist[:, 1].min())
    else:
        delta = 0.0
    # A starting upper end for the bisections: one drone doing everything on its own
    # is always an overestimate of the feasibility threshold... unless batteries make it
    # grow, which _bisect handles by doubling.
    v_min = min(d.speed_m_s for d in problem.drones)
    s_max = max(d.sample_time_s for d in problem.drones)
    hi = max(1.0, 2 * (mst / v_min + problem.n * s_max))
    tree = _spanning_tree_bound(problem, mst, hi)
    spacing = _spacing_bound(problem, delta, hi)
    return Bounds(
        farthest_s=float(far), spanning_tree_s=tree, spacing_s=spacing, mst_m=mst, min_spacing_m=delta
    )
