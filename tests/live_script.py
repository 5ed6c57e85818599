"""The scripted live session of the tests: fixed readings on a 6 x 6 grid, and what each one
must give, derived without the live session (the exact filter, the SPRT's closed-form
thresholds, the strategy's own rule written out).

Shared by the library, command-line and HTTP tests (imported by file name: no conftest)."""

from __future__ import annotations

import math

import numpy as np

from rocsafe_dbn.inference import ExactFilter
from rocsafe_dbn.models import BinarySensor, Grid, grid_search_model

ROWS = COLS = 6
FPR, FNR = 0.2, 0.15
ALPHA, BETA = 0.1, 0.15

# (drone, cell, reading, time_s). Drone 1's readings are used by the two-drone sessions only.
# A run of ones at cell 14 pushes the belief in presence over the upper threshold.
ONE_DRONE = [(0, 0, 0, 1.0), (0, 7, 0, 2.0), (0, 14, 1, 3.0), (0, 14, 1, 4.0), (0, 21, 0, 5.0),
             (0, 14, 1, 6.0), (0, 14, 1, 7.0), (0, 14, 1, 8.0)]
TWO_DRONES = [(0, 0, 0, 1.0), (1, 35, 0, 1.5), (0, 7, 0, 2.0), (1, 28, 1, 2.5), (0, 14, 1, 3.0),
              (1, 28, 0, 3.5), (0, 14, 1, 4.0), (1, 14, 1, 4.5), (0, 14, 1, 5.0)]


def config(agents: int, strategy: str = "saccadic", **extra) -> dict:
    """The session's configuration, as a ``simulate`` file's tables."""
    search = {"strategy": [strategy], "agents": agents, **extra.pop("search", {})}
    return {"grid": {"rows": ROWS, "cols": COLS},
            "model": {"fpr": FPR, "fnr": FNR, "p_present": 0.5, **extra.pop("model", {})},
            "sprt": {"alpha": ALPHA, "beta": BETA, "statistic": "posterior"},
            "search": search, **extra}


def config_toml(agents: int, strategy: str = "saccadic") -> str:
    return (f"[grid]\nrows = {ROWS}\ncols = {COLS}\n\n[model]\nfpr = {FPR}\nfnr = {FNR}\n"
            f"p_present = 0.5\n\n[sprt]\nalpha = {ALPHA}\nbeta = {BETA}\nstatistic = \"posterior\"\n\n"
            f"[search]\nstrategy = [\"{strategy}\"]\nagents = {agents}\n")


def expected(readings: list[tuple[int, int, int, float]], agents: int) -> list[dict]:
    """After each reading: ``p_present`` of the generic exact filter of an ``agents``-drone
    model fed the readings in time order, and the SPRT's decision from Wald's thresholds on
    the posterior odds: present when ``p / (1 - p) >= (1 - beta) / alpha``, absent when
    ``<= beta / (1 - alpha)`` (a single target: the first decision is final)."""
    grid = Grid.lattice(ROWS, COLS)
    model = grid_search_model(grid, [BinarySensor(FPR, FNR)] * agents, 0.5)
    filt = ExactFilter(model)
    upper, lower = (1 - BETA) / ALPHA, BETA / (1 - ALPHA)
    decision, out = "continue", []
    for drone, cell, reading, _ in sorted(readings, key=lambda r: r[3]):
        filt.update(cell, reading, agent=drone)
        p = filt.p_present
        odds = p / (1 - p)
        if decision == "continue":
            decision = "present" if odds >= upper else "absent" if odds <= lower else "continue"
        belief = filt.belief
        out.append({"p_present": p, "decision": decision, "belief": belief,
                    "most_probable_cell": int(np.argmax(belief[:-1]))})
    return out


def saccadic_choices(belief: np.ndarray, position: int) -> set[int]:
    """The cells saccadic may choose: the most probable cells (the drone's own included),
    of those the nearest to ``position`` (ties among them: uniformly at random)."""
    cells = np.asarray(belief)[:-1]
    best = np.flatnonzero(np.isclose(cells, cells.max(), rtol=1e-12, atol=0))
    r0, c0 = divmod(position, COLS)
    dist = [math.hypot(b // COLS - r0, b % COLS - c0) for b in best]
    return {int(b) for b, d in zip(best, dist) if math.isclose(d, min(dist))}
