"""The compiled team kernel against the vectorised engine loop, its reference.

Both draw the same variates in the same order (strategies group by group, then the world's
readings, then the exchange's), so every per-run record must agree: integers (TTD, each
agent's and the team's returned cells, readings, truncation) exactly, floats (distance,
traces, snapshots) to rounding, since the kernel compares log-weights where the loop compares
normalised beliefs.
"""

from __future__ import annotations

import pytest
from records import assert_same_block

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, teams

GRID = {"rows": 5, "cols": 6}
RUNS = 150

# Teams of several agents: the same strategy, mixed strategies, heterogeneous sensors.
TEAMS = {
    "2 saccadic": {"search": {"strategy": "saccadic", "agents": 2}},
    "3 saccadic": {"search": {"strategy": "saccadic", "agents": 3}},
    "2 random": {"search": {"strategy": "random", "agents": 2}},
    "3 sweep": {"search": {"strategy": "sweep", "agents": 3}},
    "2 epsilon_greedy": {"search": {"strategy": "epsilon_greedy", "agents": 2}},
    "2 cost_weighted": {"search": {"strategy": "cost_weighted", "agents": 2}},
    "mixed, heterogeneous sensors": {"agent": [
        {"strategy": "saccadic", "fpr": 0.1, "fnr": 0.1},
        {"strategy": "random", "fpr": 0.3, "fnr": 0.2, "true_fpr": 0.25, "true_fnr": 0.1},
        {"strategy": "epsilon_greedy"}]},
    "mixed with a sweep, fixed starts": {"agent": [
        {"strategy": "cost_weighted", "start": [4, 5]},
        {"strategy": "sweep", "start": [0, 0], "true_fpr": 0.1},
        {"strategy": "saccadic"},
        {"strategy": "sweep", "fpr": 0.25, "fnr": 0.3}]},
}
COMMS = {
    "perfect": {},
    "inverse distance within 3 cells": {"comms": {"model": "inverse_distance", "range": 3.0}},
}
VARIANTS = {
    "three targets": {"search": {"targets": 3}},
    "likelihood SPRT, Gaussian prior": {"sprt": {"statistic": "likelihood"},
                                        "model": {"prior": "gaussian", "p_present": 0.25}},
    "model differs from the truth": {"model": {"fpr": 0.05, "fnr": 0.02},
                                     "sensor": {"fpr": 0.3, "fnr": 0.25}},
    "truncated by max_steps": {"run": {"max_steps": 12}},
    # Long runs: weights drift far enough to be rebased, logs grow past their first capacity.
    "tiny error bounds, two targets": {"sprt": {"alpha": 1e-30, "beta": 1e-30},
                                       "search": {"targets": 2}},
    # The thresholds are points of the statistic's lattice (the SPRT's tolerance decides).
    "thresholds on the lattice": {"sensor": {"fpr": 0.3, "fnr": 0.3},
                                  "model": {"fpr": 0.3, "fnr": 0.3},
                                  "sprt": {"alpha": 0.3, "beta": 0.3}},
    "no target present": {"search": {"targets": 0, "max_targets": 1}},
    "over-estimated sensor model, lossy links": {
        "model": {"fpr": 0.4, "fnr": 0.4},
        "comms": {"model": "inverse_distance", "range": 2.5}},
}


def make_config(*sections: dict, seed: int = 17):
    raw: dict = {"grid": dict(GRID), "run": {"runs": RUNS, "block_size": RUNS, "seed": seed}}
    for extra in sections:
        for section, values in extra.items():
            if isinstance(values, list):
                raw[section] = values
            else:
                raw.setdefault(section, {}).update(values)
    return config_from_dict(raw)


def check(config, blocks=(0,)) -> None:
    team = teams(config)[0]
    assert team.size > 1
    for block in blocks:
        assert_same_block(run_block(build_scenario(config), team, block, RUNS, compiled=True),
                          run_block(build_scenario(config), team, block, RUNS, compiled=False))


@pytest.mark.parametrize("comms", list(COMMS))
@pytest.mark.parametrize("team", list(TEAMS))
def test_the_team_kernel_gives_the_vectorised_results(team: str, comms: str, kernel_calls):
    # Block 0 records traces and snapshots; block 2 does not.
    check(make_config(TEAMS[team], COMMS[comms]), blocks=(0, 2) if comms == "perfect" else (0,))
    assert kernel_calls  # the compiled side ran the kernel


@pytest.mark.parametrize("team", ["3 saccadic", "mixed, heterogeneous sensors"])
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_team_kernel_agrees_on_every_variant(team: str, variant: str, kernel_calls):
    config = make_config(TEAMS[team], VARIANTS[variant])
    check(config)
    assert len(kernel_calls) == 1
    result = run_block(build_scenario(config), teams(config)[0], 0, RUNS)
    if variant == "tiny error bounds, two targets":
        assert result.agent_ttd.max() > 64  # past the logs' first capacity
    if variant == "truncated by max_steps":
        assert result.truncated.any()


def test_the_team_kernel_agrees_on_the_default_grid(kernel_calls):
    # The default experiment's 10 x 10 grid with the multi-agent study's teams.
    for strategy in ("saccadic", "random"):
        config = config_from_dict({"search": {"strategy": strategy, "agents": 3},
                                   "run": {"runs": 200, "block_size": 200, "seed": 5}})
        team = teams(config)[0]
        assert_same_block(run_block(build_scenario(config), team, 0, 200, compiled=True),
                          run_block(build_scenario(config), team, 0, 200, compiled=False))
    assert len(kernel_calls) == 2


def test_an_observer_keeps_a_team_on_the_vectorised_loop(kernel_calls):
    config = make_config(TEAMS["2 saccadic"])
    team = teams(config)[0]
    seen = []
    run_block(build_scenario(config), team, 0, 20, observer=lambda view: seen.append(view.step))
    assert seen and not kernel_calls
