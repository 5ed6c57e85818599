"""Independent numpy references of the default search, for whole-process timings.

    python benchmarks/reference_search.py {loop,vectorised} --strategy saccadic --agents 1 --runs 2000 [--stay 0.9]

What a new user could write in numpy in an afternoon, without the toolkit (nothing of
``rocsafe_dbn`` is imported): a 10 x 10 lattice, true and modelled sensor fpr 0.2, fnr 0.15,
a uniform prior with ``p_present`` 0.5, the posterior SPRT with alpha 0.1, beta 0.15 (stop when
the belief in presence is >= 0.895 or <= 0.143), random starts and target, perfect
communication (each agent reads and tests, then applies the others' readings of the step).
With ``--stay`` the target takes a lazy random walk (stays with that probability, else moves
to a uniform 4-neighbour) and the agents know it: the belief is pushed through the walk's
matrix before every reading.

- ``loop``: one run at a time, the belief a numpy vector, every reading an O(n)
  multiply-and-renormalise, the strategy and the SPRT in plain Python;
- ``vectorised``: one loop over steps, every run still searching at once as rows of a
  ``(runs, agents, n+1)`` array.

Prints one JSON line: runs, readings, mean time to decision, seconds of CPU in the search.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

ROWS = COLS = 10
FPR, FNR = 0.2, 0.15
ALPHA, BETA = 0.1, 0.15
UPPER = (1 - BETA) / ALPHA  # posterior odds of presence
LOWER = BETA / (1 - ALPHA)
TIE = 1e-12


def lattice() -> tuple[np.ndarray, np.ndarray]:
    """Cell centres ``(n, 2)`` and pairwise distances ``(n, n)``."""
    rc = np.array([(r, c) for r in range(ROWS) for c in range(COLS)], dtype=float)
    return rc, np.hypot(*(rc[:, None, :] - rc[None, :, :]).transpose(2, 0, 1))


def walk(stay: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """The lazy walk's ``(n+1, n+1)`` matrix (column j: the law of the next state from j,
    ``absent`` last and absorbing) and each cell's 4-neighbours."""
    n = ROWS * COLS
    neighbours = []
    matrix = np.zeros((n + 1, n + 1))
    for r in range(ROWS):
        for c in range(COLS):
            near = [(r + dr) * COLS + c + dc for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                    if 0 <= r + dr < ROWS and 0 <= c + dc < COLS]
            j = r * COLS + c
            neighbours.append(np.array(near))
            matrix[j, j] = stay
            matrix[near, j] = (1 - stay) / len(near)
    matrix[n, n] = 1.0
    return matrix, neighbours


def loop(runs: int, strategy: str, agents: int, stay: float | None,
         rng: np.random.Generator) -> list[int]:
    n = ROWS * COLS
    _, dist = lattice()
    matrix, neighbours = walk(stay) if stay is not None else (None, None)
    ttd = []
    readings = 0
    for _ in range(runs):
        target = int(rng.integers(n))
        positions = [int(rng.integers(n)) for _ in range(agents)]
        beliefs = [np.append(np.full(n, 0.5 / n), 0.5) for _ in range(agents)]
        active = [True] * agents
        step = 0
        while any(active) and step < 20000:
            step += 1
            if matrix is not None:
                if rng.random() >= stay:
                    target = int(rng.choice(neighbours[target]))
                beliefs = [matrix @ b if on else b for b, on in zip(beliefs, active)]
            taken = []
            for a in range(agents):
                if not active[a]:
                    continue
                if strategy == "random":
                    cell = int(rng.integers(n))
                else:
                    cells = beliefs[a][:n]
                    tied = np.flatnonzero(cells >= cells.max() * (1 - TIE))
                    d = dist[positions[a], tied]
                    nearest = tied[d <= d.min() + 1e-12]
                    cell = int(nearest[rng.integers(len(nearest))])
                positions[a] = cell
                value = rng.random() < (1 - FNR if cell == target else FPR)
                readings += 1
                taken.append((a, cell, value))
                beliefs[a] = update(beliefs[a], cell, value)
                odds = (1 - beliefs[a][n]) / beliefs[a][n]
                active[a] = LOWER < odds < UPPER
            for a in range(agents):
                if active[a]:
                    for reader, cell, value in taken:
                        if reader != a:
                            beliefs[a] = update(beliefs[a], cell, value)
        ttd.append(step)
    return [readings, *ttd]


def update(belief: np.ndarray, cell: int, value: bool) -> np.ndarray:
    likelihood = np.full(belief.shape, FPR if value else 1 - FPR)
    likelihood[cell] = 1 - FNR if value else FNR
    belief = belief * likelihood
    return belief / belief.sum()


def vectorised(runs: int, strategy: str, agents: int, stay: float | None,
               rng: np.random.Generator) -> list[int]:
    n, A = ROWS * COLS, agents
    _, dist = lattice()
    matrix, neighbours = walk(stay) if stay is not None else (None, None)
    if neighbours is not None:
        table = np.full((n, 4), -1)
        for j, near in enumerate(neighbours):
            table[j, : len(near)] = near
        counts = np.array([len(near) for near in neighbours])
    target = rng.integers(n, size=runs)
    positions = rng.integers(n, size=(runs, A))
    belief = np.tile(np.append(np.full(n, 0.5 / n), 0.5), (runs, A, 1))
    active = np.ones((runs, A), dtype=bool)
    ttd = np.zeros(runs, dtype=np.int64)
    readings = 0
    step = 0
    rows = np.arange(runs)
    while active.any() and step < 20000:
        step += 1
        live = rows[active.any(axis=1)]
        if matrix is not None:
            moves = rng.random(len(live)) >= stay
            go = live[moves]
            pick = (rng.random(len(go)) * counts[target[go]]).astype(int)
            target[go] = table[target[go], pick]
            belief[live] = belief[live] @ matrix.T
        b = belief[live]  # (L, A, n+1)
        if strategy == "random":
            cell = rng.integers(n, size=(len(live), A))
        else:
            cells = b[:, :, :n]
            tied = cells >= cells.max(axis=2, keepdims=True) * (1 - TIE)
            d = np.where(tied, dist[positions[live]], np.inf)
            nearest = d <= d.min(axis=2, keepdims=True) + 1e-12
            cell = np.argmax(nearest * rng.random(nearest.shape), axis=2)
        on = active[live]
        positions[live] = np.where(on, cell, positions[live])
        hit = cell == target[live, None]
        value = rng.random(cell.shape) < np.where(hit, 1 - FNR, FPR)
        readings += int(on.sum())
        # Every agent's own reading first, then the SPRT, then the others' readings.
        likelihood = np.where(value, FPR, 1 - FPR)[:, :, None] * np.ones(n + 1)
        np.put_along_axis(likelihood, cell[:, :, None],
                          np.where(value, 1 - FNR, FNR)[:, :, None], axis=2)
        b = np.where(on[:, :, None], b * likelihood, b)
        b /= b.sum(axis=2, keepdims=True)
        odds = (1 - b[:, :, n]) / b[:, :, n]
        still = on & (odds > LOWER) & (odds < UPPER)
        for k in range(A):  # reader k's reading reaches the other agents still searching
            others = still.copy()
            others[:, k] = False
            apply = others & on[:, k, None]
            b = np.where(apply[:, :, None], b * likelihood[:, k, None, :], b)
        b /= b.sum(axis=2, keepdims=True)
        belief[live] = b
        active[live] = still
        ttd[live] = step
    return [readings, *ttd.tolist()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("method", choices=["loop", "vectorised"])
    parser.add_argument("--strategy", choices=["random", "saccadic"], default="saccadic")
    parser.add_argument("--agents", type=int, default=1)
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--stay", type=float, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    start = time.process_time()
    run = loop if args.method == "loop" else vectorised
    readings, *ttd = run(args.runs, args.strategy, args.agents, args.stay, rng)
    print(json.dumps({"runs": args.runs, "readings": readings, "mean_ttd": float(np.mean(ttd)),
                      "cpu_s": time.process_time() - start}))


if __name__ == "__main__":
    main()
