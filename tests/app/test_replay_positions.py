"""The search view's replay gives the drones' cells per frame and the run's largest belief,
which the page's belief map draws (the drones, a fixed colour scale)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import wait

FPR = FNR = 0.1
# Reading 1 multiplies the read cell's belief by (1 - fnr) and every other state's by fpr;
# reading 0 by fnr and (1 - fpr). After renormalising, the read cell's belief has grown
# against the others' by (1 - fnr) / fpr = 9, or by fnr / (1 - fpr) = 1/9.
LOG_FACTOR = math.log((1 - FNR) / FPR)


def _search(client, strategies, agents: int) -> dict:
    config = {
        "grid": {"rows": 4, "cols": 4},
        "search": {"strategy": strategies, "agents": agents},
        "sensor": {"fpr": FPR, "fnr": FNR},
        "model": {"fpr": FPR, "fnr": FNR},
        "run": {"runs": 4, "block_size": 4, "seed": 5},
    }
    response = client.post("/api/search", json={"config": config})
    assert response.status_code == 202, response.text
    job = wait(client, response.json()["job"])
    assert job["state"] == "done", job["error"]
    return job["view"]


def _full_beliefs(replay: dict, n: int) -> np.ndarray:
    """Every frame's belief over the cells and ``absent``, after the prior (p_present 0.5,
    uniform: 0.5 / n per cell)."""
    prior = np.append(np.full(n, 0.5 / n), 0.5)
    frames = [np.append(b, 1.0 - p) for b, p in zip(replay["belief"], replay["presence"])]
    return np.vstack([prior, *frames])


def _deviations(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Per cell, log of its belief's growth against the common growth of the others."""
    ratio = np.log(after) - np.log(before)
    return ratio[:-1] - np.median(ratio)


@pytest.mark.parametrize("strategy", ["random", "sweep"])
def test_one_drone_is_over_the_cell_its_belief_update_singles_out(client, strategy):
    view = _search(client, [strategy], agents=1)
    (replay,) = view["replays"]
    n = len(view["cells"])
    assert replay["steps"] == list(range(1, len(replay["steps"]) + 1)), "a short run: every step kept"
    beliefs = _full_beliefs(replay, n)
    for t, cells in enumerate(replay["positions"]):
        assert len(cells) == 1
        deviation = _deviations(beliefs[t], beliefs[t + 1])
        read = int(np.argmax(np.abs(deviation)))
        assert read == cells[0], f"step {t + 1}"
        assert abs(deviation[read]) == pytest.approx(LOG_FACTOR, rel=2e-3)


def test_two_drones_positions_explain_the_shared_update(client):
    view = _search(client, ["random"], agents=2)
    (replay,) = view["replays"]
    n = len(view["cells"])
    beliefs = _full_beliefs(replay, n)
    for t, cells in enumerate(replay["positions"]):
        assert len(cells) == 2 and all(0 <= c < n for c in cells)
        deviation = _deviations(beliefs[t], beliefs[t + 1])
        moved = set(np.flatnonzero(np.abs(deviation) > 0.1 * LOG_FACTOR).tolist())
        # Agent 0 applied its own reading and its team-mate's: only their cells stand out,
        # each by a whole number of readings' factors (two readings at one cell may cancel).
        assert moved <= set(cells), f"step {t + 1}"
        for c in moved:
            k = deviation[c] / LOG_FACTOR
            assert k == pytest.approx(round(k), abs=5e-3) and round(k) != 0


def test_belief_max_is_the_largest_cell_belief_of_the_run(client):
    view = _search(client, ["saccadic"], agents=1)
    (replay,) = view["replays"]
    # Every step is kept on a 4 x 4 grid, so the largest is over the frames sent.
    largest = max(max(frame) for frame in replay["belief"])
    assert replay["belief_max"] == pytest.approx(largest, rel=1e-3)
    assert replay["belief_max"] > max(replay["belief"][0])
