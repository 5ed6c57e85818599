"""The compiled kernel on a moving target, against the batched exact filter on the vectorised
loop (the reference): the two draw the target's steps differently, so they agree in
distribution, not run for run. Every strategy, with the motion known to the agents and
ignored by them (they assume a static target)."""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.simulation import build_scenario, config_from_dict, kernels, run_block, teams

STRATEGIES = ["random", "sweep", "epsilon_greedy", "saccadic", "cost_weighted"]
RUNS = 500


def within_3_se(a: np.ndarray, b: np.ndarray, name: str) -> None:
    # Two independent samples: the difference of means has SE sqrt(var_a/n_a + var_b/n_b).
    a, b = a.astype(float), b.astype(float)
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    # Seeded, so deterministic; about 40 comparisons at 3 SE: a few seeds in a hundred would
    # fail one by chance (seed 11 block 1 did, at 3.04 SE for random's TTD; block 2 of the
    # same seed and 2 x 2000 runs of another agreed within 1.4 SE).
    assert abs(a.mean() - b.mean()) <= 3 * max(se, 1e-12), (name, a.mean(), b.mean(), se)


@pytest.mark.parametrize("motion", ["known", "ignored"])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_the_kernel_on_a_moving_target_agrees_in_distribution(strategy, motion, kernel_calls):
    raw = {"grid": {"rows": 4, "cols": 4},
           "world": {"motion": "random_walk", "stay": 0.8},
           "model": {"motion": "random_walk" if motion == "known" else "static", "stay": 0.8},
           "search": {"strategy": strategy},
           "run": {"runs": RUNS, "block_size": RUNS, "seed": 11, "max_steps": 400}}
    config = config_from_dict(raw)
    team = teams(config)[0]
    compiled = run_block(build_scenario(config), team, 2, RUNS)
    assert kernel_calls  # the compiled side ran the kernel
    reference = run_block(build_scenario(config), team, 2, RUNS, compiled=False)
    assert len(kernel_calls) == 1
    within_3_se(compiled.ttd, reference.ttd, "ttd")
    within_3_se(compiled.correct[:, 0], reference.correct[:, 0], "correct")
    within_3_se(compiled.n_found == 0, reference.n_found == 0, "concluded absent")
    within_3_se(compiled.distance, reference.distance, "distance")


def test_two_agents_on_a_moving_target_with_perfect_comms_agree(kernel_calls):
    raw = {"grid": {"rows": 4, "cols": 4}, "world": {"motion": "random_walk", "stay": 0.8},
           "model": {"motion": "random_walk", "stay": 0.8},
           "search": {"strategy": "saccadic", "agents": 2},
           "run": {"runs": RUNS, "block_size": RUNS, "seed": 12, "max_steps": 400}}
    config = config_from_dict(raw)
    team = teams(config)[0]
    compiled = run_block(build_scenario(config), team, 2, RUNS)
    assert kernel_calls
    reference = run_block(build_scenario(config), team, 2, RUNS, compiled=False)
    within_3_se(compiled.ttd, reference.ttd, "ttd")
    within_3_se(compiled.correct[:, 0], reference.correct[:, 0], "correct")


def test_a_static_world_is_unchanged_by_the_motion_lowering(kernel_calls):
    # The agents assume motion, the world is static: the kernel still runs it (and a static
    # agent model on a static world stays record for record, tests/simulation/
    # test_simulation_compiled_engine.py).
    raw = {"grid": {"rows": 4, "cols": 4}, "model": {"motion": "random_walk", "stay": 0.8},
           "search": {"strategy": "saccadic"},
           "run": {"runs": RUNS, "block_size": RUNS, "seed": 13, "max_steps": 400}}
    config = config_from_dict(raw)
    team = teams(config)[0]
    compiled = run_block(build_scenario(config), team, 2, RUNS)
    assert kernel_calls
    reference = run_block(build_scenario(config), team, 2, RUNS, compiled=False)
    within_3_se(compiled.ttd, reference.ttd, "ttd")
    within_3_se(compiled.correct[:, 0], reference.correct[:, 0], "correct")


def test_lossy_links_on_a_moving_target_give_each_agent_the_filter_of_what_it_holds(monkeypatch):
    # With lossy links a reading may arrive steps late; the kernel then filters the receiver
    # again from its prior. Check every agent still searching at the end (truncated runs)
    # against a dense numpy forward filter written here: for s = 1..T, predict with the
    # random walk's matrix, multiply by the likelihood of every reading of step s the agent
    # holds (reader k's reading i was taken at step i + 1), zero the cells it recorded at s.
    # Random moves keep the agents apart, so links are lost (saccadic agents flock together).
    from rocsafe_dbn.models import Grid, RandomWalk

    captured = {}
    original = kernels.run_search

    def keep(plan, state, rng, on_chunk=None):
        captured["plan"], captured["state"] = plan, state
        out = original(plan, state, rng, on_chunk)
        captured["out"] = out
        return out

    monkeypatch.setattr(kernels, "run_search", keep)
    raw = {"grid": {"rows": 3, "cols": 4}, "world": {"motion": "random_walk", "stay": 0.7},
           "model": {"motion": "random_walk", "stay": 0.7},
           "search": {"strategy": "random", "agents": 3, "targets": 1, "max_targets": 2},
           "comms": {"model": "inverse_distance", "range": 1.5},
           "sprt": {"alpha": 1e-6, "beta": 1e-6},
           "run": {"runs": 40, "block_size": 40, "seed": 3, "max_steps": 25}}
    config = config_from_dict(raw)
    run_block(build_scenario(config), teams(config)[0], 0, 40)
    out = captured["out"]
    grid = Grid.lattice(3, 4)
    n, A = grid.n_cells, 3
    M = RandomWalk(0.7, 4).matrix(grid).toarray()  # column j: the law of the next state
    fpr, fnr = config.model.fpr, config.model.fnr
    T = int(out.clock[0])
    late_somewhere = False
    checked = 0
    for r in range(40):
        for j in range(A):
            if not out.agent_active[r, j]:
                continue
            if any(out.known[r, j, k] < out.n_read[r, k] for k in range(A)):
                late_somewhere = True  # it is missing readings another agent took
            belief = np.append(np.full(n, 0.5 / n), 0.5)
            for s in range(1, T + 1):
                belief = M @ belief
                for k in range(A):
                    if out.known[r, j, k] > s - 1:
                        cell = out.history_cell[r, k, s - 1]
                        value = out.history_value[r, k, s - 1]
                        likelihood = np.full(n + 1, fpr if value else 1 - fpr)
                        likelihood[cell] = (1 - fnr) if value else fnr
                        belief = belief * likelihood
                for f in range(out.agent_n_found[r, j]):
                    if out.found_step[r, j, f] == s:
                        belief[out.agent_found[r, j, f]] = 0.0
                belief /= belief.sum()
            w = out.w[r * A + j]
            kernel = np.exp(w - w.max())
            np.testing.assert_allclose(kernel / kernel.sum(), belief, rtol=1e-8, atol=1e-12)
            checked += 1
    assert checked > 10 and late_somewhere  # links were lost, so readings arrived late
