"""Brute-force reference for battery-limited survey routes (tests only).

The exact least longest route time of a small instance, written from the problem's
rules and nothing of the package beyond the input types:

* A sortie of drone ``k`` flies depot -> its waypoints in some order -> depot; its air
  time is ``length / v_k + |S| s_k`` and must not exceed ``(1 - reserve) * F_k`` (full
  battery down to the reserve). Its least length is the Held-Karp dynamic programme over
  subsets (``best[S][j]``: shortest path from the depot through ``S`` ending at ``j``).
* A drone recharges to full (``R_k``) between sorties, and before its first sortie
  unless that sortie fits its initial charge, ``(c0_k - reserve) * F_k``. It may fly its
  sorties in any order, so a drone with ``q`` sorties takes
  ``sum(air) + R_k * (q - 1 + [no sortie fits the initial charge])``. Its least time for a
  set ``X`` of waypoints is a dynamic programme over the partitions of ``X`` into
  sorties (each step peels off the sortie holding ``X``'s lowest waypoint), with a flag
  for "some sortie fits the initial charge".
* The optimum is the least, over every assignment of the waypoints to the drones
  (``K^n`` of them, as bitmask partitions), of the largest drone time.

Exponential (``3^n`` per drone): for ``n <= 10``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def sortie_lengths(xy: np.ndarray, depot: np.ndarray) -> np.ndarray:
    """Held-Karp: least closed-walk length depot -> S -> depot for every bitmask ``S``."""
    n = len(xy)
    full = 1 << n
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    d0 = np.linalg.norm(xy - depot, axis=1)
    best = np.full((full, n), math.inf)
    for j in range(n):
        best[1 << j, j] = d0[j]
    for S in range(1, full):
        for j in range(n):
            if not S >> j & 1 or best[S, j] == math.inf:
                continue
            for t in range(n):
                if S >> t & 1:
                    continue
                T = S | 1 << t
                value = best[S, j] + d[j, t]
                if value < best[T, t]:
                    best[T, t] = value
    out = np.zeros(full)
    for S in range(1, full):
        out[S] = min(best[S, j] + d0[j] for j in range(n) if S >> j & 1)
    return out


def drone_times(xy, depot, speed, sample, flight, charge0, recharge, reserve=0.05) -> np.ndarray:
    """Least time of one drone for every bitmask of waypoints (``inf`` if impossible)."""
    n = len(xy)
    full = 1 << n
    lengths = sortie_lengths(xy, depot)
    counts = np.array([bin(S).count("1") for S in range(full)])
    air = lengths / speed + counts * sample
    usable = (1 - reserve) * flight
    usable0 = (charge0 - reserve) * flight
    ok = air <= usable + 1e-9
    fits = air <= usable0 + 1e-9
    # h[f][X]: least sum(air) + recharge * (number of sorties) with f = some sortie fits.
    h = np.full((2, full), math.inf)
    h[0, 0] = 0.0
    for X in range(1, full):
        low = X & -X
        rest = X ^ low
        sub = rest
        while True:
            S = sub | low
            if ok[S]:
                before = X ^ S
                cost = air[S] + recharge
                if fits[S]:
                    h[1, X] = min(h[1, X], h[0, before] + cost, h[1, before] + cost)
                else:
                    h[0, X] = min(h[0, X], h[0, before] + cost)
                    h[1, X] = min(h[1, X], h[1, before] + cost)
            if sub == 0:
                break
            sub = (sub - 1) & rest
    times = np.minimum(h[1] - recharge, h[0])
    times[0] = 0.0
    return times


def optimum(xy, depots, drones, reserve=0.05) -> float:
    """Exact least longest route time; ``drones`` are ``(speed, sample, flight, charge0,
    recharge)`` tuples, ``depots`` one point per drone."""
    n = len(xy)
    table = [drone_times(xy, np.asarray(o, float), *spec, reserve=reserve) for o, spec in zip(depots, drones)]
    best = math.inf
    for owners in itertools.product(range(len(drones)), repeat=n):
        masks = [0] * len(drones)
        for w, k in enumerate(owners):
            masks[k] |= 1 << w
        best = min(best, max(table[k][m] for k, m in enumerate(masks)))
    return best


def optimum_without_recharges(xy, depots, drones, reserve=0.05) -> float:
    """Least longest route when every drone flies at most one sortie within its initial
    charge (``inf`` if impossible): an instance "needs recharges" when this is ``inf``."""
    n = len(xy)
    single = []
    for o, (speed, sample, flight, charge0, _) in zip(depots, drones):
        lengths = sortie_lengths(xy, np.asarray(o, float))
        counts = np.array([bin(S).count("1") for S in range(1 << n)])
        air = lengths / speed + counts * sample
        single.append(np.where(air <= (charge0 - reserve) * flight + 1e-9, air, math.inf))
    best = math.inf
    for owners in itertools.product(range(len(drones)), repeat=n):
        masks = [0] * len(drones)
        for w, k in enumerate(owners):
            masks[k] |= 1 << w
        best = min(best, max(single[k][m] for k, m in enumerate(masks)))
    return best
