"""Brute-force reference for battery-limited survey routes (tests only).

The exact least longest route time of a small instance, written from the problem's
rules and nothing of the package beyond the input types:

* A sortie of drone ``k`` flies depot -> its waypoints in some order -> depot; its air
  time is ``c_k + length / v_k + |S| s_k`` (``c_k``: take-off climb and landing, 0 unless
  given) and must not exceed ``(1 - reserve) * F_k`` (full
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

from rocsafe_dbn.survey.drones import DroneSpec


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
        # Extend every path ending in S by one waypoint t outside S.
        step = (best[S][:, None] + d).min(axis=0)
        for t in range(n):
            if not S >> t & 1:
                T = S | 1 << t
                best[T, t] = min(best[T, t], step[t])
    out = np.zeros(full)
    for S in range(1, full):
        out[S] = min(best[S, j] + d0[j] for j in range(n) if S >> j & 1)
    return out


def drone_times(xy, depot, speed, sample, flight, charge0, recharge, lift=0.0, reserve=0.05) -> np.ndarray:
    """Least time of one drone for every bitmask of waypoints (``inf`` if impossible)."""
    n = len(xy)
    full = 1 << n
    lengths = sortie_lengths(xy, depot)
    counts = np.array([bin(S).count("1") for S in range(full)])
    air = lift + lengths / speed + counts * sample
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


def _least_longest(tables: list[np.ndarray], n: int) -> float:
    """Least over all assignments of ``n`` waypoints to the drones (every owner vector in
    ``range(K)^n``) of the largest ``tables[k][mask of drone k]``."""
    K = len(tables)
    owners = np.array(list(itertools.product(range(K), repeat=n)), dtype=np.int64).reshape(-1, n)
    bits = 1 << np.arange(n, dtype=np.int64)
    longest = np.zeros(len(owners))
    for k, table in enumerate(tables):
        masks = ((owners == k) * bits).sum(axis=1)
        longest = np.maximum(longest, table[masks])
    return float(longest.min())


def optimum(xy, depots, drones, reserve=0.05, ready=None) -> float:
    """Exact least longest route time; ``drones`` are ``(speed, sample, flight, charge0,
    recharge[, lift])`` tuples, ``depots`` one point per drone. ``ready`` (one time per
    drone, a re-plan's): drone ``k`` is at its depot only ``ready[k]`` seconds from now, so
    every one of its times, its empty route's included, is that much longer."""
    table = [drone_times(xy, np.asarray(o, float), *spec, reserve=reserve) for o, spec in zip(depots, drones)]
    if ready is not None:
        table = [t + z for t, z in zip(table, ready)]
    return _least_longest(table, len(xy))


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
    return _least_longest(single, n)


def drone_tuples(specs) -> list[tuple]:
    """``(speed, sample, flight, charge0, recharge)`` of each ``DroneSpec``."""
    return [(d.speed_m_s, d.sample_time_s, d.flight_time_s, d.initial_charge, d.recharge_time_s) for d in specs]


def recharge_instance(seed: int):
    """A random instance (8-10 waypoints in a 200 m square, 2-3 drones with different
    speeds, batteries, charges and recharge times) that cannot be flown without a
    recharge and whose every waypoint is in range."""
    rng = np.random.default_rng(seed)
    while True:
        n, k = int(rng.integers(8, 11)), int(rng.integers(2, 4))
        xy = rng.uniform(0, 200, size=(n, 2))
        depot = np.array([0.0, 0.0]) if rng.random() < 0.5 else np.array([100.0, 100.0])
        specs = tuple(
            DroneSpec(
                altitude_m=0.0,  # horizontal flight only, as the optimum below
                speed_m_s=float(rng.choice([4.0, 5.0, 6.0])),
                sample_time_s=2.0,
                flight_time_s=float(rng.uniform(150, 300)),
                initial_charge=float(rng.uniform(0.3, 1.0)),
                recharge_time_s=float(rng.uniform(30, 200)),
            )
            for _ in range(k)
        )
        far = np.linalg.norm(xy - depot, axis=1).max()
        if any(2 * far / d.speed_m_s + d.sample_time_s > 0.95 * d.flight_time_s for d in specs):
            continue
        if math.isfinite(optimum_without_recharges(xy, [depot] * k, drone_tuples(specs))):
            continue
        return xy, depot, specs
