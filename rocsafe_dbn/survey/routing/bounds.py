"""Lower bounds on the longest route time of any plan.

Notation: waypoints ``w_1..w_n``, drone ``k`` with depot ``o_k`` (all ``o_k`` equal for a
shared depot; ``O`` = the set of distinct depots), speed ``v_k``, sample time ``s_k``,
recharge time ``R_k``, take-off and landing time ``c_k`` per sortie, usable air time
``u0_k`` from its initial charge and ``u_k`` from full (down to the reserve). A plan with longest route time ``T`` gives every drone at
most ``T`` seconds.

*Air time available.* With ``r`` recharges drone ``k`` spends ``r R_k`` seconds charging
and can fly at most ``u0_k + r u_k`` seconds, so within ``T`` it flies at most
``A_k(T) = max_r min(T - r R_k, u0_k + r u_k)`` (``A_k(T) = T`` without a battery limit).

1. *Farthest waypoint* (the least round trip). If drone ``k`` visits ``w_i``, the sortie
   holding ``w_i`` is a closed walk ``o_k -> ... -> w_i -> ... -> o_k``, at least
   ``2 d(o_k, w_i)`` long (triangle inequality on each half), so it needs
   ``t_k(i) = c_k + 2 d(o_k, w_i) / v_k + s_k`` seconds of air time in one sortie, plus ``R_k``
   if that exceeds ``u0_k`` (it must recharge first); ``t_k(i) = inf`` if it exceeds
   ``u_k`` (out of range). Some drone visits ``w_i`` and its route takes at least
   ``t_k(i)``, so ``T >= min_k t_k(i)`` for every ``i``: ``T >= max_i min_k t_k(i)``. With
   a shared depot this is twice the farthest waypoint's distance; with distinct depots
   each waypoint counts with the drone whose round trip to it is cheapest.

2. *Spanning forest rooted at the depots.* Each drone's route is a closed walk through
   its own depot ``o_k``, so the union of all routes is a multigraph on the depots and
   the waypoints in which every connected component contains a depot; hence it contains
   a forest spanning ``{w_1..w_n}`` whose every tree holds a depot (the routes need
   *not* join the depots to one another: a tree through all depots would overestimate).
   Merging all depots into one node ``O*`` (edge ``O*-w_i`` of length
   ``min_k d(o_k, w_i)``) turns that forest into a connected graph on
   ``{O*, w_1..w_n}`` no longer than the forest, so the total flown length
   ``sum_k l_k >= MST*``, the MST of the merged graph (:func:`rooted_mst_length`); for a
   shared depot ``MST*`` is the MST of ``{o, w_1..w_n}``. With
   ``m_k`` waypoints for drone ``k``, ``l_k / v_k + m_k s_k + c_k [m_k > 0] <= A_k(T)``,
   ``sum m_k = n``; since ``m_k <= n``, ``[m_k > 0] >= m_k / n`` keeps it linear:
   ``l_k / v_k + m_k (s_k + c_k / n) <= A_k(T)``.
   ``T`` is feasible only if this linear programme in ``(l_k, m_k) >= 0`` is; ``T >=`` the
   least such ``T`` (bisection; feasibility is monotone in ``T`` since ``A_k`` is
   non-decreasing). For identical drones without battery limits this is
   ``(MST* / v + n s) / K``.

3. *Every leg at least the spacing* (the lattice bound; ``delta`` = smallest distance
   between two waypoints, the lattice spacing on a lattice, and ``d0_k`` = smallest
   distance from drone ``k``'s depot to a waypoint). A drone visiting ``m_k >= 1``
   waypoints in ``q`` sorties flies ``m_k - q`` waypoint-to-waypoint legs (``>= delta``
   each) and ``2q`` depot legs; the two depot legs at each of the ``q - 1`` sortie
   changes together are ``>= delta`` (triangle inequality through ``o_k``) and the first
   and last are ``>= d0_k``, so
   ``l_k >= (m_k - 1) delta + 2 d0_k`` and its air time is ``>= m_k r_k + c_k`` with
   ``r_k = delta / v_k + s_k``, ``e_k = c_k + (2 d0_k - delta) / v_k`` (one sortie's
   take-off and landing at least). Hence ``m_k <= floor((A_k(T) - e_k) / r_k)`` (or 0), and ``T`` is feasible only if these
   capacities sum to at least ``n``.

4. *Sorties forced by the batteries* (the recharges they imply). Let ``r_i`` be the
   distance from ``w_i`` to its nearest depot, ``delta`` as in 3.

   a. *How many sorties.* A sortie that visits ``m`` waypoints at least ``rho`` from
      every depot flies out to the first of them (``>= rho``), between them
      (``m - 1`` legs ``>= delta``) and back from the last (``>= rho``), and samples
      each, and takes off and lands, so its air time is
      ``>= c_k + (2 rho + (m - 1) delta) / v_k + m s_k``, which must be ``<= u_k``:
      ``m <= c(rho) = max_k floor((u_k - c_k - (2 rho - delta) / v_k) / (delta / v_k + s_k))``. The ``|F(rho)|`` waypoints with ``r_i >= rho`` need at
      least ``ceil(|F(rho)| / c(rho))`` sorties, so every plan has
      ``Q >= Q* = max_rho ceil(|F(rho)| / c(rho))`` sorties (``rho`` over the ``r_i``).
   b. *How far they fly.* Drop the last leg (last waypoint -> depot) of every sortie:
      what remains of the ``Q`` sorties is ``Q`` paths out of the depots that share no
      waypoint, a forest spanning the waypoints with every tree holding a depot, so it
      is ``>= MST*`` (bound 2); the ``Q`` legs dropped leave ``Q`` distinct waypoints, so
      they are ``>= sigma(Q)``, the sum of the ``Q`` smallest ``r_i``. Also, every sortie
      flies out to its farthest waypoint and back, ``>= 2 rmax(S)``, and
      ``sum_S rmax(S) = integral over rho of #{S : rmax(S) >= rho} >= integral of N(rho)``
      with ``N(rho) = ceil(|F(rho)| / c(rho))`` as in a (evaluated at the lower end of
      each interval between consecutive ``r_i``, where ``c`` is largest). The total flown
      is ``sum_k l_k >= L(Q) = max(MST* + sigma(Q), 2 integral N)``.
   c. *What a drone can fly in* ``T`` *with* ``q`` *sorties:* it recharges at least
      ``q - 1`` times (``q`` if its first sortie does not fit the initial charge), so its
      air time is at most ``B_k(T, q) = max(min(T - (q - 1) R_k, u0_k + (q - 1) u_k),
      min(T - q R_k, q u_k))`` (``0`` for ``q = 0``).
   Since ``l_k / v_k + m_k s_k + q_k c_k <= B_k(T, q_k)`` and ``v_k <= v_max``,
   ``s_k >= s_min``, summing gives ``L(Q) / v_max + n s_min <= sum_k (B_k(T, q_k) - q_k c_k)`` with
   ``Q = sum_k q_k >= Q*``. ``T`` is feasible only if some such ``(q_k)`` exists (a
   dynamic programme over the drones on ``Q``); ``T >=`` the least feasible ``T``
   (bisection; ``B_k`` is non-decreasing in ``T``). Without battery limits ``Q* = 1``
   and this is bound 2 for identical drones with ``sigma(1)`` added.

5. *Ready times* (a re-plan): drone ``k`` is on the ground at its depot only
   ``z_k = ready_s[k]`` seconds from now, so its route time is ``z_k`` plus what it flies
   after, and ``T >= max_k z_k``. In bounds 1-4 each drone has ``T - z_k`` seconds: ``A_k``
   and ``B_k`` are taken at ``T - z_k`` (no air time when negative) and ``t_k(i)``
   grows by ``z_k``. All ``z_k`` are zero in a plan from the start.

The bound is the largest of these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import Delaunay, QhullError, cKDTree
from scipy.spatial.distance import cdist, pdist, squareform

from rocsafe_dbn.survey.routing.plan import SurveyProblem

__all__ = ["Bounds", "euclidean_mst_length", "lower_bound", "min_sorties", "rooted_mst_length"]

# Dense distance matrices up to this many points; Delaunay edges beyond.
_DENSE_MST_MAX = 2500
# Added to every edge of the merged-depot graph so that zero lengths survive (metres).
_EPS = 1e-6  # scipy drops dense entries within 1e-8 of zero


@dataclass(frozen=True)
class Bounds:
    """Lower bounds on the longest route time, seconds (see the module docstring).

    Attributes
    ----------
    farthest_s, spanning_tree_s, spacing_s, sorties_s, ready_s:
        Bounds 1, 2, 3, 4 and 5.
    mst_m:
        ``MST*``: minimum spanning forest of the waypoints with every tree rooted at a
        depot (the Euclidean MST of the depot and waypoints for a shared depot), metres.
    min_spacing_m:
        Smallest distance between two waypoints.
    min_sorties:
        ``Q*`` of bound 4: the least number of sorties any plan flies.
    """

    farthest_s: float
    spanning_tree_s: float
    spacing_s: float
    mst_m: float
    min_spacing_m: float
    sorties_s: float = 0.0
    min_sorties: int = 1
    ready_s: float = 0.0

    @property
    def time_s(self) -> float:
        """The lower bound: the largest of the five."""
        return max(self.farthest_s, self.spanning_tree_s, self.spacing_s, self.sorties_s, self.ready_s)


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


def rooted_mst_length(depots: np.ndarray, waypoints: np.ndarray) -> float:
    """``MST*``: least total length of a forest spanning ``waypoints`` in which every tree
    holds one of ``depots`` (``(p, 2)`` and ``(n, 2)`` points).

    Equal to the MST of the waypoints plus one node standing for all depots merged. With
    one distinct depot it is :func:`euclidean_mst_length` of the depot and waypoints.
    Beyond 2500 points the candidate edges are those of the Delaunay triangulation of
    depots and waypoints: an edge Kruskal takes in the merged graph has no point in its
    lune (else two shorter edges, or a zero-length depot merge, would already join its
    ends), so it is a relative-neighbourhood, hence Delaunay, edge.
    """
    homes = np.unique(np.asarray(depots, dtype=float).reshape(-1, 2), axis=0)
    pts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(homes) == 1:
        return euclidean_mst_length(np.vstack([homes, pts]))
    pts = np.unique(pts, axis=0)
    n = len(pts)
    if n == 0:
        return 0.0
    # Node 0 is the merged depot; waypoint i is node i + 1. Zero lengths (a waypoint on a
    # depot, a duplicate point) would vanish from a sparse graph, so every edge gets
    # _EPS added and the n * _EPS total taken off again: the result stays a lower bound.
    if n + len(homes) <= _DENSE_MST_MAX:
        graph = np.empty((n + 1, n + 1))
        graph[1:, 1:] = squareform(pdist(pts))
        graph[0, 1:] = graph[1:, 0] = cdist(homes, pts).min(axis=0)
        graph += _EPS
        np.fill_diagonal(graph, 0.0)
    else:
        both = np.vstack([homes, pts])
        tri = Delaunay(both)
        s = tri.simplices
        edges = np.vstack([s[:, [0, 1]], s[:, [1, 2]], s[:, [0, 2]]])
        w = np.linalg.norm(both[edges[:, 0]] - both[edges[:, 1]], axis=1)
        # Depot vertices 0..p-1 become node 0; waypoint vertex p + i becomes node i + 1.
        ids = np.maximum(edges - len(homes) + 1, 0)
        keep = ids[:, 0] != ids[:, 1]
        ids, w = np.sort(ids[keep], axis=1), w[keep]
        order = np.lexsort((w, ids[:, 1], ids[:, 0]))
        ids, w = ids[order], w[order]
        first = np.ones(len(ids), dtype=bool)
        first[1:] = (ids[1:] != ids[:-1]).any(axis=1)
        graph = coo_matrix((w[first] + _EPS, (ids[first, 0], ids[first, 1])), shape=(n + 1, n + 1))
    return max(0.0, float(minimum_spanning_tree(graph).sum()) - n * _EPS)


def _air_available(problem: SurveyProblem, T: float) -> np.ndarray:
    """``A_k(T - z_k)`` for every drone, ``(K,)`` (``z_k`` its ready time)."""
    out = np.empty(problem.k)
    for k, (d, z) in enumerate(zip(problem.drones, problem.ready_s.tolist())):
        T_k = T - z if z > 0 else T
        if T_k <= 0 < z:
            out[k] = 0.0
            continue
        if not d.has_battery_limit:
            out[k] = T_k
            continue
        u0, u = d.usable_s(d.initial_charge, problem.reserve), d.usable_s(1.0, problem.reserve)
        if d.recharge_time_s == 0:
            out[k] = T_k if u > 0 else min(T_k, u0)
            continue
        # min(T - r R, u0 + r u) is maximised where the two lines cross; check the
        # integers on either side (and r = 0).
        cross = (T_k - u0) / (d.recharge_time_s + u) if u + d.recharge_time_s > 0 else 0.0
        best = min(T_k, u0)
        for r in {0, max(0, math.floor(cross)), max(0, math.ceil(cross))}:
            best = max(best, min(T_k - r * d.recharge_time_s, u0 + r * u))
        out[k] = max(best, 0.0)
    return out


def _farthest_bound(problem: SurveyProblem) -> float:
    # t_k(i) for every drone and waypoint at once, (K, n); exact (no candidate pruning).
    v = np.array([d.speed_m_s for d in problem.drones])[:, None]
    s = np.array([d.sample_time_s for d in problem.drones])[:, None]
    u0 = np.array([d.usable_s(d.initial_charge, problem.reserve) for d in problem.drones])[:, None]
    u = np.array([d.usable_s(1.0, problem.reserve) for d in problem.drones])[:, None]
    R = np.array([d.recharge_time_s for d in problem.drones])[:, None]
    c = np.array([d.takeoff_landing_s for d in problem.drones])[:, None]
    need = c + 2 * problem.home_distance / v + s
    t = np.where(need > u0 + 1e-9, need + R, need)
    t = np.where(need > u + 1e-9, np.inf, t)
    if problem.starts_late:
        t = t + problem.ready_s[:, None]
    best = t.min(axis=0)
    if not np.isfinite(best).all():
        i = int(np.flatnonzero(~np.isfinite(best))[0])
        k = int(np.argmin(need[:, i]))  # the drone that comes closest
        flight = 2 * problem.home_distance[k, i] / v[k, 0]
        raise ValueError(
            f"waypoint {i} is {problem.home_distance[:, i].min():.1f} m from the nearest depot: no drone "
            f"can fly there and back and sample it on a full battery (down to the "
            f"{problem.reserve:.0%} reserve): drone {k} needs {flight:.1f} s of flight + "
            f"{s[k, 0]:g} s of sampling + {c[k, 0]:g} s of take-off and landing but has {u[k, 0]:.1f} s usable; raise flight_time_s or "
            f"lower sample_time_s or altitude_m"
        )
    return float(best.max())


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
    # A drone with m_k > 0 waypoints flies at least one sortie: c_k [m_k > 0] >= c_k m_k / n.
    s = np.array([d.sample_time_s + d.takeoff_landing_s / n for d in problem.drones])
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
    d0 = problem.home_distance.min(axis=1)
    v = np.array([d.speed_m_s for d in problem.drones])
    s = np.array([d.sample_time_s for d in problem.drones])
    lift = np.array([d.takeoff_landing_s for d in problem.drones])
    r = delta / v + s
    c = lift + (2 * d0 - delta) / v
    first = lift + 2 * d0 / v + s  # air time of a drone's first waypoint: m_k >= 1 needs this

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


def _capacity(problem: SurveyProblem, rho: float, delta: float) -> float:
    """``c(rho)`` of bound 4a: most waypoints at least ``rho`` from every depot that one
    sortie can visit (``inf`` if a drone has no battery limit)."""
    cap = 0.0
    for d in problem.drones:
        u = d.usable_s(1.0, problem.reserve)
        if not math.isfinite(u):
            return math.inf
        per = delta / d.speed_m_s + d.sample_time_s
        room = u - d.takeoff_landing_s - (2 * rho - delta) / d.speed_m_s
        if room < per - 1e-9:
            continue  # cannot even reach and sample one waypoint this far out
        cap = max(cap, math.inf if per <= 0 else math.floor(room / per + 1e-9))
    return cap


def min_sorties(problem: SurveyProblem, delta: float) -> tuple[int, float]:
    """``Q*`` of bound 4a and the integral of ``N(rho)`` of bound 4b, metres."""
    r = np.sort(problem.home_distance.min(axis=0))[::-1].tolist()  # far first
    need, integral = 1, 0.0
    for i, rho in enumerate(r):
        cap = _capacity(problem, rho, delta)
        if cap == 0:
            continue  # out of range: bound 1 reports it
        need = max(need, math.ceil((i + 1) / cap))
        # On (r[i+1], r[i]] exactly i + 1 waypoints are at least rho out; c is largest
        # at the lower end.
        low = r[i + 1] if i + 1 < len(r) else 0.0
        cap_low = _capacity(problem, low, delta)
        if cap_low > 0:
            integral += (rho - low) * math.ceil((i + 1) / cap_low)
    return min(need, problem.n), integral


def _sortie_budget(d, problem: SurveyProblem, T: float, q: int) -> float:
    """``B_k(T, q)`` of bound 4c."""
    if q == 0:
        return 0.0
    u0, u, R = d.usable_s(d.initial_charge, problem.reserve), d.usable_s(1.0, problem.reserve), d.recharge_time_s
    if T < (q - 1) * R:
        return -math.inf
    best = min(T - (q - 1) * R, u0 + (q - 1) * u)
    if T >= q * R:
        best = max(best, min(T - q * R, q * u))
    return max(best, 0.0)


def _sortie_bound(problem: SurveyProblem, mst: float, q_min: int, reach_m: float, hi: float) -> float:
    v_max = max(d.speed_m_s for d in problem.drones)
    s_min = min(d.sample_time_s for d in problem.drones)
    r = np.sort(problem.home_distance.min(axis=0))
    sigma = np.concatenate([[0.0], np.cumsum(r)])  # sigma[Q]: the Q smallest r_i
    work = np.maximum(mst + sigma, 2 * reach_m) / v_max + problem.n * s_min  # work[Q], Q = 0..n
    n = problem.n

    def feasible(T: float) -> bool:
        # best[Q]: the most air time the drones fly within T in Q sorties in all.
        best = np.full(n + 1, -math.inf)
        best[0] = 0.0
        for d, z in zip(problem.drones, problem.ready_s.tolist()):
            T_k = T - z if z > 0 else T
            R = d.recharge_time_s
            q_max = 0 if T_k <= 0 < z else n if R <= 0 else min(n, int(T_k // R) + 1)
            # Every sortie takes off and lands: q of them spend q c_k of the budget.
            budgets = np.array(
                [_sortie_budget(d, problem, T_k, q) - q * d.takeoff_landing_s for q in range(q_max + 1)]
            )
            new = np.full(n + 1, -math.inf)
            for q, b in enumerate(budgets.tolist()):
                if b == -math.inf:
                    continue
                new[q:] = np.maximum(new[q:], best[: n + 1 - q] + b)
            best = new
        ok = best[q_min:] >= work[q_min:] - 1e-9
        return bool(ok.any())

    return _bisect(feasible, hi)


def lower_bound(problem: SurveyProblem) -> Bounds:
    """The lower bounds of the module docstring for ``problem``.

    Raises
    ------
    ValueError
        If some waypoint is out of every drone's battery range.
    """
    far = _farthest_bound(problem)
    mst = rooted_mst_length(problem.depots, problem.xy)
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
    hi = max(1.0, 2 * (mst / v_min + problem.n * s_max)) + float(problem.ready_s.max())
    tree = _spanning_tree_bound(problem, mst, hi)
    spacing = _spacing_bound(problem, delta, hi)
    q_min, reach = min_sorties(problem, delta)
    sorties = _sortie_bound(problem, mst, q_min, reach, hi)
    return Bounds(
        farthest_s=float(far),
        spanning_tree_s=tree,
        spacing_s=spacing,
        mst_m=mst,
        min_spacing_m=delta,
        sorties_s=sorties,
        min_sorties=q_min,
        ready_s=float(problem.ready_s.max()),
    )
