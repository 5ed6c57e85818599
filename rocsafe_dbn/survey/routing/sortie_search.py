"""Battery-aware sortie search: an optimal split of a giant tour, then local search.

The toolkit's own contribution (hand-written, since neither OR-Tools nor PyVRP models
this objective: PyVRP's reloads refill a node-based capacity, while a battery drains
along the *edges*, and OR-Tools' span search with optional recharge nodes was measured
never to leave its start on recharge instances). Notation as in
:mod:`rocsafe_dbn.survey.routing.plan`: drone ``k`` has speed ``v_k``, sample time
``s_k``, recharge time ``R_k``, usable air time ``u_k`` from full and ``u0_k`` from its
initial charge (both down to the reserve).

*Route time of a drone.* A sortie ``S`` of drone ``k`` takes
``a_k(S) = c_k + len(o_k, S, o_k) / v_k + |S| s_k`` seconds of air time (``c_k`` the
take-off climb and the landing descent) and needs
``a_k(S) <= u_k``. With ``q`` sorties the drone recharges between them, and once more
before the first unless some sortie fits the initial charge (``a_k <= u0_k``; that one
is flown first), so its time is ``sum a_k + R_k (q - 1 + [no sortie fits u0_k])``: it
depends on the set of sorties, not their order.

*Split* (route first, cluster second). For a giant tour ``t_1..t_n`` and an order of the
drones, each drone takes a consecutive stretch of the tour, cut into consecutive
sorties. For a target ``T`` the drones in turn take the longest stretch they can fly
within ``T``; the least time of a stretch is a dynamic programme over its last cut
(states: whether a sortie fitting ``u0_k`` has been used), and it never decreases as
the stretch grows (triangle inequality), so the greedy longest stretch is optimal for
that order. ``T`` is bisected; every drone order is tried for ``K <= 3`` (rotations
beyond) and both directions of each tour.

*Local search* with a granular neighbourhood (each waypoint's nearest waypoints): move
a waypoint next to a neighbour (within or across sorties and drones), swap two,
2-opt within a sortie, 2-opt* between sorties (exchange of tails, both orientations),
and, per sortie, merging two sorties of a drone or handing a sortie to another drone.
Every move keeps each sortie within its drone's battery. The objective is the longest
route time plus ``1e-3`` times the sum of route times (so that moves on drones other
than the longest one are not invisible). An iterated local search perturbs the best
plans by removing a cluster of nearby waypoints (sometimes a whole sortie) and
reinserting them one by one at the cheapest feasible place (a new sortie included),
with "blinks" (each place skipped with probability 0.1; for small plans sometimes a
whole drone's route is removed), accepting slightly worse plans early on; the best plan
is kept. Finally every sortie is
made 2-opt optimal on its own (:func:`two_opt_order`), so no sortie crosses itself.
"""

from __future__ import annotations

import itertools
import math
import time
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from rocsafe_dbn.survey.routing.plan import SurveyProblem

__all__ = ["sortie_search", "split_tour", "two_opt_order"]

_EPS = 1e-3  # weight of the sum of route times in the objective
_TOL = 1e-9  # seconds: battery and improvement tolerance (conservative side)
_NEIGHBOURS = 10


def two_opt_order(xy: np.ndarray, depot: np.ndarray, order: Sequence[int]) -> list[int]:
    """``order`` (waypoint indices of one sortie) improved by 2-opt until no exchange of
    two legs shortens the closed path ``depot -> order -> depot``.

    A 2-opt optimal path has no two legs that cross properly: uncrossing them would
    shorten it (triangle inequality), so the result never crosses itself.
    """
    seq = [int(w) for w in order]
    if len(seq) < 3:
        return seq
    path = np.vstack([depot, xy[seq], depot])
    ids = np.array([-1, *seq, -1])
    m = len(path)
    improved = True
    while improved:
        improved = False
        for i in range(m - 3):
            a, b = path[i], path[i + 1]
            c, d = path[i + 2 : m - 1], path[i + 3 : m]
            # Legs (i, i+1) and (j, j+1) for j = i+2..m-2 become (i, j) and (i+1, j+1).
            delta = (
                np.hypot(*(c - a).T) + np.hypot(*(d - b).T) - np.hypot(*(b - a)) - np.hypot(*(d - c).T)
            )
            j = int(np.argmin(delta))
            if delta[j] < -1e-9:
                j += i + 2
                path[i + 1 : j + 1] = path[i + 1 : j + 1][::-1]
                ids[i + 1 : j + 1] = ids[i + 1 : j + 1][::-1]
                improved = True
    return [int(w) for w in ids[1:-1]]


class _Fleet:
    """Per-drone constants and the coordinates of waypoints and depots (plain lists:
    the search reads them one at a time, where Python floats are fastest)."""

    def __init__(self, problem: SurveyProblem) -> None:
        n, K = problem.n, problem.k
        self.n, self.k = n, K
        pts = np.vstack([problem.xy, problem.depots])  # depot of drone k is node n + k
        self.x, self.y = pts[:, 0].tolist(), pts[:, 1].tolist()
        self.v = [d.speed_m_s for d in problem.drones]
        self.s = [d.sample_time_s for d in problem.drones]
        self.c = [d.takeoff_landing_s for d in problem.drones]
        self.R = [d.recharge_time_s for d in problem.drones]
        self.u = [d.usable_s(1.0, problem.reserve) for d in problem.drones]
        self.u0 = [d.usable_s(d.initial_charge, problem.reserve) for d in problem.drones]
        self.ready = problem.ready_s.tolist()  # zeros but in a re-plan

    def d(self, a: int, b: int) -> float:
        return math.hypot(self.x[a] - self.x[b], self.y[a] - self.y[b])

    def drone_time(self, k: int, total_air: float, count: int, fitting: int) -> float:
        if count == 0:
            return self.ready[k]
        return self.ready[k] + total_air + self.R[k] * (count - 1 + (fitting == 0))

    def fits(self, k: int, air: float) -> bool:
        return air <= self.u0[k] - _TOL


def _sortie_air(fleet: _Fleet, k: int, sortie: Sequence[int]) -> float:
    home = fleet.n + k
    nodes = [home, *sortie, home]
    length = sum(fleet.d(a, b) for a, b in itertools.pairwise(nodes))
    return fleet.c[k] + length / fleet.v[k] + len(sortie) * fleet.s[k]


def plan_time(fleet: _Fleet, routes: Sequence[Sequence[Sequence[int]]]) -> tuple[float, bool]:
    """Longest route time of ``routes`` and whether every sortie is within its battery."""
    longest, ok = 0.0, True
    for k, sorties in enumerate(routes):
        airs = [_sortie_air(fleet, k, s) for s in sorties if len(s)]
        ok = ok and all(a <= fleet.u[k] - _TOL for a in airs)
        t = fleet.drone_time(k, sum(airs), len(airs), sum(fleet.fits(k, a) for a in airs))
        longest = max(longest, t)
    return longest, ok


# --------------------------------------------------------------------------- split


def _stretch_times(fleet: _Fleet, k: int, tour: np.ndarray, legs: np.ndarray, i: int, T: float) -> tuple[int, list]:
    """Longest stretch ``tour[i:j]`` drone ``k`` flies within ``T``, and its sorties.

    ``h[f][j]``: least ``sum a + R * (sorties)`` over cuts of ``tour[i:j]`` with flag
    ``f`` = some sortie fits the initial charge; the stretch's time is
    ``min(h[1] - R, h[0])``.
    """
    n = len(tour)
    v, s, R, u, u0, c = fleet.v[k], fleet.s[k], fleet.R[k], fleet.u[k], fleet.u0[k], fleet.c[k]
    T = T - fleet.ready[k]  # the drone's own time: it is ready at its depot that late
    home = np.hypot(np.asarray(fleet.x[: fleet.n])[tour] - fleet.x[fleet.n + k],
                    np.asarray(fleet.y[: fleet.n])[tour] - fleet.y[fleet.n + k])
    cum = np.concatenate([[0.0], np.cumsum(legs)])  # cum[p]: tour length from t_0 to t_p
    inf = math.inf
    h = [[inf] * (n + 1), [inf] * (n + 1)]
    back: list[list[tuple[int, int]]] = [[(-1, -1)] * (n + 1), [(-1, -1)] * (n + 1)]
    h[0][i] = 0.0
    lo = i
    best_j = i
    if not math.isfinite(u):
        # No battery limit: one sortie is never longer than several (triangle inequality).
        j = i
        while j < n:
            air = c + (home[i] + cum[j] - cum[i] + home[j]) / v + (j + 1 - i) * s
            if air > T:
                break
            j += 1
        return j, ([list(tour[i:j])] if j > i else [])
    for j in range(i + 1, n + 1):
        # Sorties tour[c:j] for c in [lo, j): air time, vectorised over c.
        while lo < j and c + (home[lo] + cum[j - 1] - cum[lo] + home[j - 1]) / v + (j - lo) * s > u - _TOL:
            lo += 1
        if lo == j:
            break
        cs = np.arange(lo, j)
        air = c + (home[cs] + cum[j - 1] - cum[cs] + home[j - 1]) / v + (j - cs) * s
        fit = air <= u0 - _TOL
        h0 = np.asarray(h[0][lo:j])
        h1 = np.asarray(h[1][lo:j])
        cand0 = np.where(fit, inf, h0 + air + R)  # still no fitting sortie
        cand1 = np.minimum(h1 + air + R, np.where(fit, h0 + air + R, inf))
        a0, a1 = int(np.argmin(cand0)), int(np.argmin(cand1))
        h[0][j], h[1][j] = float(cand0[a0]), float(cand1[a1])
        back[0][j] = (lo + a0, 0)
        # Which flag the predecessor had: from h1 unless the fitting sortie is the last.
        from_h1 = h1[a1] + air[a1] + R
        back[1][j] = (lo + a1, 1 if from_h1 <= cand1[a1] else 0)
        if min(h[1][j] - R, h[0][j]) > T + _TOL:
            break
        best_j = j
    if best_j == i:
        return i, []
    f = 1 if h[1][best_j] - R <= h[0][best_j] else 0
    cuts = []
    j = best_j
    while j > i:
        c, prev_f = back[f][j]
        cuts.append((c, j))
        j, f = c, prev_f
    return best_j, [list(tour[c:j]) for c, j in reversed(cuts)]


def split_tour(problem: SurveyProblem, tour: Sequence[int] | np.ndarray, upper_s: float) -> tuple[float, list[list[list[int]]]] | None:
    """The least-longest-route split of ``tour`` into consecutive stretches per drone and
    sorties per stretch (see the module docstring), or ``None`` if no split is within
    ``upper_s``.

    Returns
    -------
    tuple
        ``(longest route time, sorties per drone)``.
    """
    fleet = _Fleet(problem)
    K = problem.k
    orders = list(itertools.permutations(range(K))) if K <= 3 else [
        tuple((j + r) % K for j in range(K)) for r in range(K)
    ]
    base = np.asarray(tour, dtype=np.int64)
    directions = []
    for t in (base, base[::-1].copy()):
        legs = np.hypot(*np.diff(problem.xy[t], axis=0).T)
        directions.append((t, legs))

    def attempt(T: float):
        for t, legs in directions:
            for drones in orders:
                i = 0
                out: list[list[list[int]]] = [[] for _ in range(K)]
                for k in drones:
                    i, out[k] = _stretch_times(fleet, k, t, legs, i, T)
                    if i == len(t):
                        break
                if i == len(t):
                    return out
        return None

    best = attempt(upper_s)
    if best is None:
        return None
    lo, hi = 0.0, plan_time(fleet, best)[0]
    while hi - lo > 1e-3 * hi:
        mid = 0.5 * (lo + hi)
        found = attempt(mid)
        if found is None:
            lo = mid
        else:
            best, hi = found, plan_time(fleet, found)[0]
    return hi, [[[int(w) for w in s] for s in sorties] for sorties in best]


# ---------------------------------------------------------------------- local search


class _Search:
    """Mutable working state of the local search over one problem (never a result).

    Sortie ``sid`` holds ``seq[sid]`` (waypoints in order), its drone ``owner[sid]``,
    ``cum[sid][p]`` (length from the depot to its ``p``-th waypoint), ``length`` and
    ``air``; waypoint ``w`` sits at ``seq[where_sid[w]][where_pos[w]]``.
    """

    def __init__(self, problem: SurveyProblem, rng: np.random.Generator) -> None:
        self.f = _Fleet(problem)
        self.rng = rng
        n = problem.n
        m = min(_NEIGHBOURS, n - 1)
        if m > 0:
            _, idx = cKDTree(problem.xy).query(problem.xy, k=m + 1)
            self.near = [[int(j) for j in row if j != i][:m] for i, row in enumerate(np.atleast_2d(idx))]
        else:
            self.near = [[] for _ in range(n)]
        self.small = n <= 60  # exhaustive insertion positions

    # ---- state
    def load(self, routes: Sequence[Sequence[Sequence[int]]]) -> None:
        f = self.f
        self.seq: list[list[int]] = []
        self.owner: list[int] = []
        self.cum: list[list[float]] = []
        self.length: list[float] = []
        self.air: list[float] = []
        self.free: list[int] = []
        self.by_drone: list[list[int]] = [[] for _ in range(f.k)]
        self.where_sid = [-1] * f.n
        self.where_pos = [-1] * f.n
        self.total = [0.0] * f.k
        self.count = [0] * f.k
        self.fitting = [0] * f.k
        for k, sorties in enumerate(routes):
            for s in sorties:
                if len(s):
                    self._new(k, [int(w) for w in s])
        self._times()

    def snapshot(self) -> list[list[list[int]]]:
        return [[list(self.seq[sid]) for sid in self.by_drone[k]] for k in range(self.f.k)]

    def _times(self) -> None:
        f = self.f
        self.time = [f.drone_time(k, self.total[k], self.count[k], self.fitting[k]) for k in range(f.k)]
        self.value = max(self.time) + _EPS * sum(self.time)

    def _measure(self, k: int, seq: list[int]) -> tuple[list[float], float, float]:
        f = self.f
        home = f.n + k
        cum = []
        run = 0.0
        prev = home
        for w in seq:
            run += f.d(prev, w)
            cum.append(run)
            prev = w
        length = run + f.d(prev, home)
        return cum, length, f.c[k] + length / f.v[k] + len(seq) * f.s[k]

    def _account(self, sid: int, sign: int) -> None:
        k = self.owner[sid]
        self.total[k] += sign * self.air[sid]
        self.count[k] += sign
        self.fitting[k] += sign * self.f.fits(k, self.air[sid])

    def _new(self, k: int, seq: list[int]) -> int:
        sid = self.free.pop() if self.free else len(self.seq)
        if sid == len(self.seq):
            self.seq.append([])
            self.owner.append(k)
            self.cum.append([])
            self.length.append(0.0)
            self.air.append(0.0)
        self.owner[sid] = k
        self.by_drone[k].append(sid)
        self._set(sid, seq, account=False)
        self._account(sid, +1)
        return sid

    def _set(self, sid: int, seq: list[int], account: bool = True) -> None:
        if account:
            self._account(sid, -1)
        k = self.owner[sid]
        self.seq[sid] = seq
        if not seq:
            self.by_drone[k].remove(sid)
            self.free.append(sid)
            self.cum[sid], self.length[sid], self.air[sid] = [], 0.0, 0.0
            return
        self.cum[sid], self.length[sid], self.air[sid] = self._measure(k, seq)
        for p, w in enumerate(seq):
            self.where_sid[w] = sid
            self.where_pos[w] = p
        if account:
            self._account(sid, +1)

    # ---- move evaluation: a change replaces sortie sid (or adds one to drone k, sid -1)
    # by a chain of pieces: (sid, first, last, reversed) runs of an existing sortie, or a
    # bare waypoint (int).
    def _chain(self, k: int, pieces) -> tuple[float, int]:
        f = self.f
        prev = f.n + k
        length = 0.0
        count = 0
        for piece in pieces:
            if isinstance(piece, int):
                length += f.d(prev, piece)
                prev = piece
                count += 1
                continue
            sid, a, b, rev = piece
            seq, cum = self.seq[sid], self.cum[sid]
            first, last = (seq[b], seq[a]) if rev else (seq[a], seq[b])
            length += f.d(prev, first) + cum[b] - cum[a]
            prev = last
            count += b - a + 1
        if count == 0:
            return 0.0, 0
        return length + f.d(prev, f.n + k), count

    def _evaluate(self, changes) -> float:
        """Objective after ``changes`` (list of ``(sid or -1, drone, pieces)``), ``inf``
        if a sortie would exceed its battery."""
        f = self.f
        total, count, fitting = {}, {}, {}
        for sid, k, pieces in changes:
            length, m = self._chain(k, pieces)
            if k not in total:
                total[k], count[k], fitting[k] = self.total[k], self.count[k], self.fitting[k]
            if sid >= 0:
                ok = self.owner[sid]
                if ok not in total:
                    total[ok], count[ok], fitting[ok] = self.total[ok], self.count[ok], self.fitting[ok]
                total[ok] -= self.air[sid]
                count[ok] -= 1
                fitting[ok] -= f.fits(ok, self.air[sid])
            if m:
                air = f.c[k] + length / f.v[k] + m * f.s[k]
                if air > f.u[k] - _TOL:
                    return math.inf
                total[k] += air
                count[k] += 1
                fitting[k] += f.fits(k, air)
        longest, summed = 0.0, 0.0
        for k in range(f.k):
            t = f.drone_time(k, total[k], count[k], fitting[k]) if k in total else self.time[k]
            longest = max(longest, t)
            summed += t
        return longest + _EPS * summed

    def _materialise(self, k: int, pieces) -> list[int]:
        out: list[int] = []
        for piece in pieces:
            if isinstance(piece, int):
                out.append(piece)
                continue
            sid, a, b, rev = piece
            run = self.seq[sid][a : b + 1]
            out.extend(reversed(run) if rev else run)
        return out

    def _apply(self, changes) -> None:
        built = [(sid, k, self._materialise(k, pieces)) for sid, k, pieces in changes]
        for sid, k, seq in built:
            if sid >= 0 and self.owner[sid] != k:
                self._set(sid, [])
                if seq:
                    self._new(k, seq)
            elif sid >= 0:
                self._set(sid, seq)
            elif seq:
                self._new(k, seq)
        self._times()

    # ---- neighbourhood of one waypoint
    def _moves(self, u: int):
        """Candidate changes that put waypoint ``u`` next to one of its neighbours."""
        su, i = self.where_sid[u], self.where_pos[u]
        ku, A = self.owner[su], self.seq[su]
        LA = len(A)
        for w in self.near[u]:
            sw, j = self.where_sid[w], self.where_pos[w]
            if sw < 0:
                continue
            kw, B = self.owner[sw], self.seq[sw]
            LB = len(B)
            if sw != su:
                rest_a = _without(su, i, LA)
                # Move u before or after w.
                yield [(su, ku, rest_a), (sw, kw, _runs(sw, 0, j - 1) + [u] + _runs(sw, j, LB - 1))]
                yield [(su, ku, rest_a), (sw, kw, _runs(sw, 0, j) + [u] + _runs(sw, j + 1, LB - 1))]
                # Swap u and w.
                yield [
                    (su, ku, _runs(su, 0, i - 1) + [w] + _runs(su, i + 1, LA - 1)),
                    (sw, kw, _runs(sw, 0, j - 1) + [u] + _runs(sw, j + 1, LB - 1)),
                ]
                # 2-opt*: u's head joins w's tail (and w's head u's tail), or u's head
                # joins w's head reversed (and u's tail reversed w's tail).
                yield [
                    (su, ku, _runs(su, 0, i) + _runs(sw, j, LB - 1)),
                    (sw, kw, _runs(sw, 0, j - 1) + _runs(su, i + 1, LA - 1)),
                ]
                yield [
                    (su, ku, _runs(su, 0, i) + _runs(sw, 0, j, rev=True)),
                    (sw, kw, _runs(su, i + 1, LA - 1, rev=True) + _runs(sw, j + 1, LB - 1)),
                ]
            else:
                a, b = (i, j) if i < j else (j, i)
                if b - a >= 2:
                    # Move u next to w within the sortie.
                    if i < j:
                        yield [(su, ku, _runs(su, 0, i - 1) + _runs(su, i + 1, j) + [u] + _runs(su, j + 1, LA - 1))]
                        yield [(su, ku, _runs(su, 0, i - 1) + _runs(su, i + 1, j - 1) + [u] + _runs(su, j, LA - 1))]
                    else:
                        yield [(su, ku, _runs(su, 0, j - 1) + [u] + _runs(su, j, i - 1) + _runs(su, i + 1, LA - 1))]
                        yield [(su, ku, _runs(su, 0, j) + [u] + _runs(su, j + 1, i - 1) + _runs(su, i + 1, LA - 1))]
                    # Swap.
                    yield [(su, ku, _runs(su, 0, a - 1) + [A[b]] + _runs(su, a + 1, b - 1) + [A[a]] + _runs(su, b + 1, LA - 1))]
                if b - a >= 1:
                    # 2-opt: reverse (a+1..b) making A[a], A[b] adjacent, or (a..b-1).
                    yield [(su, ku, _runs(su, 0, a) + _runs(su, a + 1, b, rev=True) + _runs(su, b + 1, LA - 1))]
                    yield [(su, ku, _runs(su, 0, a - 1) + _runs(su, a, b - 1, rev=True) + _runs(su, b, LA - 1))]

    def _sortie_moves(self):
        """Merge two sorties of one drone; hand a sortie to another drone."""
        f = self.f
        sids = [sid for k in range(f.k) for sid in self.by_drone[k]]
        for x, y in itertools.permutations(sids, 2):
            kx, ky = self.owner[x], self.owner[y]
            LX, LY = len(self.seq[x]), len(self.seq[y])
            if kx == ky and x < y:
                for rx, ry in ((False, False), (False, True), (True, False)):
                    yield [(x, kx, [(x, 0, LX - 1, rx), (y, 0, LY - 1, ry)]), (y, ky, [])]
        for x in sids:
            LX = len(self.seq[x])
            for k in range(f.k):
                if k != self.owner[x]:
                    yield [(x, k, [(x, 0, LX - 1, False)])]

    def improve(self, queue_nodes: Sequence[int], deadline: float) -> None:
        """Local search to a local optimum from the waypoints in ``queue_nodes``."""
        queue = deque(queue_nodes)
        queued = [False] * self.f.n
        for w in queue_nodes:
            queued[w] = True
        while True:
            while queue:
                if time.perf_counter() > deadline:
                    return
                u = queue.popleft()
                queued[u] = False
                for change in self._moves(u):
                    value = self._evaluate(change)
                    if value < self.value - _TOL:
                        ends = self._ends(change)
                        self._apply(change)
                        for w in {u, *ends}:
                            if not queued[w]:
                                queued[w] = True
                                queue.append(w)
                        break
            improved = False
            for change in self._sortie_moves():
                value = self._evaluate(change)
                if value < self.value - _TOL:
                    ends = self._ends(change)
                    self._apply(change)
                    for w in ends:
                        if not queued[w]:
                            queued[w] = True
                            queue.append(w)
                    improved = True
                    break
            if not improved:
                return

    def _ends(self, changes) -> list[int]:
        """Waypoints that get a new neighbour from ``changes`` (the ends of its pieces):
        where new improving moves may open."""
        out: list[int] = []
        for _, _, pieces in changes:
            for piece in pieces:
                if isinstance(piece, int):
                    out.append(piece)
                else:
                    sid, a, b, _ = piece
                    out.extend((self.seq[sid][a], self.seq[sid][b]))
        return out

    # ---- perturbation
    def ruin_recreate(self, progress: float) -> list[int]:
        """Remove a cluster of waypoints (or a sortie) and reinsert them greedily."""
        f, rng = self.f, self.rng
        active = [sid for k in range(f.k) for sid in self.by_drone[k]]
        pick = rng.random()
        if pick < 0.1 and f.k > 1 and f.n <= 200:
            # A whole drone's route: lets small plans change how many waypoints each gets.
            k = int(rng.integers(f.k))
            removed = [w for sid in self.by_drone[k] for w in self.seq[sid]] or [int(rng.integers(f.n))]
        elif pick < 0.25 and len(active) > 1:
            sid = active[int(rng.integers(len(active)))]
            removed = list(self.seq[sid])
        else:
            size = int(rng.integers(2, max(3, min(f.n // 2, 30)) + 1))
            centre = int(rng.integers(f.n))
            near = [centre, *self.near[centre]]
            removed = near[: min(size, len(near))]
            if size > len(near):  # grow by the neighbours of the cluster
                for w in list(removed):
                    for x in self.near[w]:
                        if x not in removed and len(removed) < size:
                            removed.append(x)
        gone = set(removed)
        for sid in {self.where_sid[w] for w in removed}:
            self._set(sid, [w for w in self.seq[sid] if w not in gone])
        for w in removed:
            self.where_sid[w] = -1
        order = list(removed)
        mode = rng.random()
        if mode < 0.4:
            rng.shuffle(order)
        else:
            # Far from its depot first (hard ones early), or near first.
            far = [min(f.d(w, f.n + k) for k in range(f.k)) for w in order]
            order = [w for _, w in sorted(zip(far, order), reverse=mode < 0.8)]
        self._times()
        for w in order:
            self._insert(w)
        self._times()
        return order

    def _insert(self, u: int) -> None:
        f = self.f
        if self.small:
            targets = {sid for k in range(f.k) for sid in self.by_drone[k]}
        else:
            targets = {self.where_sid[w] for w in self.near[u] if self.where_sid[w] >= 0}
        best_value, best_change = math.inf, None
        # Each place is skipped with a small probability ("blinks"): the greedy
        # reinsertion then does not always rebuild the same plan.
        blink = self.rng.random(sum(len(self.seq[sid]) + 1 for sid in targets) + f.k) < 0.1
        b = 0
        for sid in targets:
            k, L = self.owner[sid], len(self.seq[sid])
            for p in range(L + 1):
                b += 1
                if blink[b - 1]:
                    continue
                change = [(sid, k, _runs(sid, 0, p - 1) + [u] + _runs(sid, p, L - 1))]
                value = self._evaluate(change)
                if value < best_value:
                    best_value, best_change = value, change
        for k in range(f.k):
            b += 1
            change = [(-1, k, [u])]
            value = self._evaluate(change)
            if value < best_value and (not blink[b - 1] or best_change is None):
                best_value, best_change = value, change
        if best_change is None:  # no battery reaches it: cannot happen for a valid start
            raise AssertionError(f"waypoint {u} cannot be reinserted")
        self._apply(best_change)


def _runs(sid: int, a: int, b: int, rev: bool = False) -> list:
    return [(sid, a, b, rev)] if a <= b else []


def _without(sid: int, i: int, length: int) -> list:
    return _runs(sid, 0, i - 1) + _runs(sid, i + 1, length - 1)


def _order_sorties(fleet: _Fleet, routes: list[list[list[int]]]) -> list[list[list[int]]]:
    """Each drone's sorties with one that fits its initial charge first (if any)."""
    out = []
    for k, sorties in enumerate(routes):
        fitting = [j for j, s in enumerate(sorties) if fleet.fits(k, _sortie_air(fleet, k, s))]
        if fitting and fitting[0] != 0:
            j = fitting[0]
            sorties = [sorties[j], *sorties[:j], *sorties[j + 1 :]]
        out.append(sorties)
    return out


def sortie_search(
    problem: SurveyProblem,
    initial: Sequence[Sequence[Sequence[int]]],
    lower_s: float,
    time_limit_s: float,
    seed: int = 0,
    on_progress: Callable[[float, float], None] | None = None,
    max_stall: int | None = None,
    starts: Sequence[Sequence[Sequence[Sequence[int]]]] = (),
) -> list[list[list[int]]]:
    """Sorties per drone from the split and the iterated local search of the module
    docstring, started from the best of ``initial``, ``starts`` and the split of two
    giant tours (nearest neighbour, boustrophedon).

    Parameters
    ----------
    problem:
        Waypoints, depots and drones.
    initial:
        Sorties per drone of a feasible start (every sortie within its battery).
    lower_s:
        A lower bound on the longest route time: the search stops when it reaches it.
    time_limit_s:
        Wall-clock budget, seconds; the best plan so far is returned when it runs out.
    seed:
        Seed of the perturbations (same seed and no time-out: same plan).
    on_progress:
        Called as ``on_progress(elapsed_s, best_longest_s)`` when the best improves.
    max_stall:
        Stop after this many perturbations without a new best (default
        ``max(400, 10 n)``).
    starts:
        More feasible starts (sorties per drone), e.g. from
        :func:`~rocsafe_dbn.survey.routing.pyvrp_backend.battery_sorties`.

    Returns
    -------
    list
        Per drone, its sorties (lists of waypoints), the one flown first fitting the
        initial charge when any does; every sortie 2-opt optimal.
    """
    from rocsafe_dbn.survey.coverage import coverage_path
    from rocsafe_dbn.survey.routing.nearest import nearest_neighbour_path

    start = time.perf_counter()
    deadline = start + time_limit_s
    rng = np.random.default_rng(seed)
    fleet = _Fleet(problem)
    stall_limit = max_stall if max_stall is not None else max(1000, 20 * problem.n)

    candidates = [
        [[list(map(int, s)) for s in r if len(s)] for r in plan]
        for plan in (initial, *starts)
    ]
    candidates = [c for c in candidates if plan_time(fleet, c)[1]]
    upper = min(plan_time(fleet, c)[0] for c in candidates)
    first = int(np.argmin(problem.home_distance[0]))
    for tour in (nearest_neighbour_path(problem.xy, first), coverage_path(problem.xy, first)):
        if time.perf_counter() > start + 0.25 * time_limit_s:
            break
        found = split_tour(problem, tour, upper)
        if found is not None:
            candidates.append(found[1])
    best = min(candidates, key=lambda r: plan_time(fleet, r)[0])

    search = _Search(problem, rng)
    search.load(best)
    search.improve(range(problem.n), deadline)
    best, best_value, best_longest = search.snapshot(), search.value, max(search.time)
    current_value = best_value
    if on_progress is not None:
        on_progress(time.perf_counter() - start, max(search.time))
    stall = 0
    reported = time.perf_counter()
    while stall < stall_limit and max(search.time) > lower_s * (1 + 1e-9):
        now = time.perf_counter()
        if now > deadline:
            break
        if on_progress is not None and now - reported > 0.5:  # keep the bar moving
            on_progress(now - start, best_longest)
            reported = now
        progress = (now - start) / time_limit_s
        before = search.snapshot()
        removed = search.ruin_recreate(progress)
        search.improve(removed, deadline)
        stall += 1
        if search.value < best_value - _TOL:
            best, best_value, stall = search.snapshot(), search.value, 0
            best_longest = max(search.time)
            if on_progress is not None:
                on_progress(time.perf_counter() - start, max(search.time))
        # Threshold acceptance: a little worse than the current plan early on.
        threshold = 0.02 * max(0.0, 1.0 - progress) * float(rng.random())
        if search.value <= current_value * (1 + threshold):
            current_value = search.value
        else:
            search.load(before)
            current_value = search.value
    cleaned = []
    for k, sorties in enumerate(best):
        depot = problem.depots[k]
        cleaned.append([two_opt_order(problem.xy, depot, s) for s in sorties])
    # 2-opt only shortens a sortie, so batteries and times still hold.
    return _order_sorties(fleet, cleaned)
