"""Searches driven by declared models end to end: both sides of a run are 2-TBNs.

- the generic exact filter, forced on a static model, gives the fast path's records (engine and
  reference loop);
- a moving target: the engine agrees with the one-run reference loop in distribution, on one
  agent and several; an agent that ignores the motion is worse off;
- saved models given as files give the built-in configuration's results exactly;
- the configuration refuses bad [world] / [model] combinations, naming the key.

Statistical checks: |difference| < 4 standard errors (fixed seeds, so deterministic).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rocsafe_dbn.inference import FilterKind
from rocsafe_dbn.models import BinarySensor, Grid, grid_search_model, search_model, world_model
from rocsafe_dbn.simulation import (
    build_scenario,
    config_from_dict,
    run_block,
    run_experiment,
    teams,
)
from rocsafe_dbn.simulation.agent import Agent, World, search_once

Z = 4.0


def mean_se(x) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x)))


def assert_same_mean(a, b, what: str) -> None:
    (ma, sa), (mb, sb) = mean_se(a), mean_se(b)
    se = math.hypot(sa, sb)
    assert abs(ma - mb) < Z * se, f"{what}: {ma:.4f} vs {mb:.4f} differ by more than {Z} SE ({se:.4f})"


def assert_same_block(a, b) -> None:
    for key, value in a.arrays().items():
        other = b.arrays()[key]
        if value.dtype.kind == "f":
            np.testing.assert_allclose(value, other, rtol=1e-9, atol=1e-9, err_msg=key)
        else:
            np.testing.assert_array_equal(value, other, err_msg=key)


# ---- the generic filter on a static model gives the fast path's records -----------------------


@pytest.mark.parametrize("search", [
    {"strategy": "saccadic", "targets": 2},
    {"strategy": "epsilon_greedy", "agents": 2},
    {"strategy": "cost_weighted", "agents": 3, "targets": 0},
])
def test_the_exact_filter_forced_on_a_static_model_gives_the_fast_path_records(search):
    base = {"grid": {"rows": 3, "cols": 4}, "search": search, "run": {"seed": 4}}
    fast = config_from_dict(base)
    exact = config_from_dict({**base, "model": {"filter": "exact"}})
    team_fast, team_exact = teams(fast)[0], teams(exact)[0]
    assert build_scenario(fast).models_of(team_fast).filter is FilterKind.GRID
    assert build_scenario(exact).models_of(team_exact).filter is FilterKind.EXACT
    # The vectorised loop on both sides: the same variates in the same order.
    assert_same_block(run_block(build_scenario(fast), team_fast, 0, 150, compiled=False),
                      run_block(build_scenario(exact), team_exact, 0, 150))


def test_the_reference_loop_records_are_the_same_on_either_filter():
    grid = Grid.lattice(4, 4)
    fast = Agent.build(grid, "saccadic", fpr=0.2, fnr=0.15, max_targets=2)
    exact = Agent.build(grid, "saccadic", fpr=0.2, fnr=0.15, max_targets=2, filter=FilterKind.EXACT)
    assert (fast.filter_kind, exact.filter_kind) == (FilterKind.GRID, FilterKind.EXACT)
    from rocsafe_dbn.simulation.agent import World

    for seed in range(15):
        world = World(grid, targets=(5, 10), fpr=0.2, fnr=0.15)
        a = search_once(world, fast, 0, np.random.default_rng(seed))
        b = search_once(world, exact, 0, np.random.default_rng(seed))
        assert (a.ttd, a.found, a.correct, a.decision) == (b.ttd, b.found, b.correct, b.decision)
        np.testing.assert_array_equal(a.cells, b.cells)
        np.testing.assert_allclose(a.p_present, b.p_present, rtol=1e-9)


def test_forcing_the_grid_filter_on_a_moving_model_is_refused():
    grid = Grid.lattice(3, 3)
    from rocsafe_dbn.models import RandomWalk

    with pytest.raises(ValueError, match="grid fast path"):
        Agent.build(grid, "saccadic", 0.2, 0.15, motion=RandomWalk(0.8), filter=FilterKind.GRID)


# ---- a moving target ----------------------------------------------------------------------------


def moving_config(**search):
    return config_from_dict({
        "grid": {"rows": 3, "cols": 3},
        "world": {"motion": "random_walk", "stay": 0.7},
        "model": {"motion": "random_walk", "stay": 0.7},
        "search": {"strategy": "saccadic", **search},
        "run": {"runs": 1500, "block_size": 500, "seed": 21},
    })


def test_a_moving_target_is_filtered_exactly_and_sampled_from_the_world():
    config = moving_config()
    models = build_scenario(config).models_of(teams(config)[0])
    assert models.filter is FilterKind.EXACT and not models.static_world


def test_moving_target_engine_agrees_with_the_reference_loop():
    config = moving_config()
    engine = run_experiment(config, progress=False).records[0].arrays
    assert not engine["truncated"].any()
    world, agent = World.from_scenario(build_scenario(config)), Agent.from_scenario(build_scenario(config), "saccadic")
    rng = np.random.default_rng(999)
    runs = 400
    ttd, absent, wrong = np.zeros(runs), np.zeros(runs), np.zeros(runs)
    for i in range(runs):
        result = search_once(world, agent, int(rng.integers(9)), rng)
        ttd[i], absent[i] = result.ttd, not result.found
        wrong[i] = len(result.found) > sum(result.correct)
    assert_same_mean(engine["ttd"], ttd, "mean TTD")
    assert_same_mean(engine["n_found"] == 0, absent, "false-negative rate")
    assert_same_mean(engine["n_found"] > engine["correct"].sum(axis=1), wrong, "wrong-location rate")


def test_several_agents_search_a_moving_target():
    config = moving_config(agents=2)
    summary = run_experiment(config, progress=False).summaries[0]
    alone = run_experiment(moving_config(), progress=False).summaries[0]
    assert summary.undecided_rate == 0.0
    # Two drones read twice as often: the team decides in fewer steps (many standard errors).
    assert summary.mean_ttd < alone.mean_ttd


def test_ignoring_the_motion_misses_the_target():
    """An agent that believes the target static reads the zeros at a cell the target has left
    as evidence that there is no target at all; one that models the walk moves that mass to the
    neighbours instead. So the static belief concludes "absent" (a false negative: the target
    is always there) more often."""
    knows = moving_config()
    ignores = config_from_dict({**knows.to_dict(), "model": {"motion": "static"}})
    a = run_experiment(knows, progress=False).records[0].arrays
    b = run_experiment(ignores, progress=False).records[0].arrays
    (ma, sa), (mb, sb) = mean_se(a["n_found"] == 0), mean_se(b["n_found"] == 0)
    assert mb - ma > Z * math.hypot(sa, sb)


# ---- saved models as files ----------------------------------------------------------------------


def test_saved_static_models_give_the_built_in_results(tmp_path):
    search = {"strategy": ["random", "saccadic"], "targets": 1}
    built = config_from_dict({"grid": {"rows": 3, "cols": 3}, "search": search,
                              "run": {"runs": 300, "block_size": 150, "seed": 8}})
    grid = Grid.lattice(3, 3)
    grid_search_model(grid, [BinarySensor(0.2, 0.15)], 0.5).save(tmp_path / "agent.json")
    world_model(grid, [BinarySensor(0.2, 0.15)], 1).save(tmp_path / "world.json")
    from_files = config_from_dict({"model": {"file": "agent.json"}, "world": {"file": "world.json"},
                                   "search": search, "run": {"runs": 300, "block_size": 150, "seed": 8}},
                                  base=tmp_path)
    a, b = run_experiment(built, progress=False), run_experiment(from_files, progress=False)
    for ra, rb in zip(a.records, b.records):
        for key in ra.arrays:
            np.testing.assert_array_equal(ra.arrays[key], rb.arrays[key], err_msg=key)
    assert [s.to_json() for s in a.summaries] == [s.to_json() for s in b.summaries]


@pytest.mark.parametrize("data, words", [
    ({"world": {"motion": "teleport"}}, ["world.motion", "'teleport'", "random_walk"]),
    ({"world": {"speed": 2}}, ["unknown key 'speed' in [world]"]),
    ({"model": {"stay": 1.5}}, ["model.stay", "[0, 1]"]),
    ({"world": {"connectivity": 6}}, ["world.connectivity", "4 or 8"]),
    ({"model": {"file": "agent.json", "fpr": 0.1}}, ["[model] file", "'fpr'"]),
    ({"world": {"file": "world.json", "motion": "static"}}, ["[world] file", "'motion'"]),
    ({"model": {"file": "missing.json"}}, ["model.file", "missing.json"]),
])
def test_bad_world_and_model_sections_are_refused(tmp_path, data, words):
    search_model(2, 2, 0.2, 0.15).save(tmp_path / "agent.json")
    world_model(Grid.lattice(2, 2), [BinarySensor(0.2, 0.15)]).save(tmp_path / "world.json")
    with pytest.raises(ValueError) as error:
        config_from_dict(data, base=tmp_path)
    for word in words:
        assert word in str(error.value)


def test_models_that_cannot_be_searched_are_refused(tmp_path):
    from rocsafe_dbn.models import occupancy_model

    occupancy_model(Grid.lattice(2, 2), BinarySensor(0.2, 0.15), 0.1).save(tmp_path / "occ.json")
    search_model(2, 3, 0.2, 0.15).save(tmp_path / "agent.json")
    world_model(Grid.lattice(2, 2), [BinarySensor(0.2, 0.15)]).save(tmp_path / "world.json")
    (tmp_path / "junk.json").write_text('{"format": "something else"}')
    for data, words in [
        ({"model": {"file": "occ.json"}}, "not a search model"),
        ({"model": {"file": "junk.json"}}, "not a model file"),
        ({"model": {"file": "agent.json"}, "world": {"file": "world.json"}}, "different grids"),
    ]:
        config = config_from_dict(data, base=tmp_path)
        with pytest.raises(ValueError, match=words):
            build_scenario(config).models_of(teams(config)[0])


# ---- the other variants, searched from model files ------------------------------------------------


@pytest.mark.parametrize("variant", ["noisy position", "battery"])
def test_variant_engine_agrees_with_the_reference_loop(tmp_path, variant):
    from rocsafe_dbn.models import battery_search_model, noisy_position_model
    from rocsafe_dbn.simulation.agent import World

    grid = Grid.lattice(3, 3)
    if variant == "noisy position":
        model = noisy_position_model(grid, BinarySensor(0.2, 0.15), slip=0.3, gps_accuracy=0.7)
    else:
        model = battery_search_model(grid, [BinarySensor(0.2, 0.5), BinarySensor(0.2, 0.15)], drain=0.1)
    model.save(tmp_path / "variant.json")
    config = config_from_dict({"model": {"file": "variant.json"}, "world": {"file": "variant.json"},
                               "search": {"strategy": "saccadic"},
                               "run": {"runs": 1200, "block_size": 400, "seed": 5}}, base=tmp_path)
    assert build_scenario(config).models_of(teams(config)[0]).filter is FilterKind.EXACT
    engine = run_experiment(config, progress=False).records[0].arrays
    assert not engine["truncated"].any()
    agent = Agent.from_scenario(build_scenario(config), "saccadic")
    world = World.from_model(model)
    rng = np.random.default_rng(77)
    runs = 300
    ttd, absent = np.zeros(runs), np.zeros(runs)
    for i in range(runs):
        result = search_once(world, agent, int(rng.integers(9)), rng)
        ttd[i], absent[i] = result.ttd, not result.found
    assert_same_mean(engine["ttd"], ttd, f"{variant}: mean TTD")
    assert_same_mean(engine["n_found"] == 0, absent, f"{variant}: false-negative rate")


def test_lossy_messages_about_a_moving_target_are_refused_but_not_about_a_static_one():
    lossy = {"model": "inverse_distance", "range": 3.0}
    moving = config_from_dict({**moving_config(agents=2).to_dict(), "comms": lossy})
    with pytest.raises(ValueError, match="perfect"):  # the exact filter's loop refuses
        run_block(build_scenario(moving), teams(moving)[0], 0, 10, compiled=False)
    static = config_from_dict({"grid": {"rows": 3, "cols": 3}, "model": {"filter": "exact"},
                               "search": {"strategy": "saccadic", "agents": 2}, "comms": lossy})
    assert run_block(build_scenario(static), teams(static)[0], 0, 20).ttd.min() >= 1


def test_the_simulate_command_searches_a_moving_target(tmp_path):
    """What a user runs: a TOML file with [world] motion, two agents, --json."""
    import json
    import subprocess
    import sys

    config = tmp_path / "moving.toml"
    config.write_text('[grid]\nrows = 3\ncols = 3\n[world]\nmotion = "random_walk"\nstay = 0.8\n'
                      '[model]\nmotion = "random_walk"\nstay = 0.8\n'
                      '[search]\nstrategy = ["random", "sweep", "saccadic"]\nagents = 2\n'
                      '[run]\nruns = 40\nblock_size = 20\n')
    done = subprocess.run([sys.executable, "-m", "rocsafe_dbn.cli.main", "simulate", str(config),
                           "--json", "--no-store"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)["results"]
    assert [r["strategy"] for r in rows] == ["random", "sweep", "saccadic"]
    assert all(r["runs"] == 40 and r["mean_ttd"] >= 1 for r in rows)


def test_only_the_plain_world_runs_on_the_compiled_kernels(tmp_path):
    """A drone that lands next door reads the cell it is over: such a world is not the one the
    compiled kernels restate, so it runs on the vectorised loop, whose results it must equal."""
    from rocsafe_dbn.models import noisy_position_model

    grid = Grid.lattice(3, 3)
    noisy_position_model(grid, BinarySensor(0.2, 0.15), slip=0.5).save(tmp_path / "noisy.json")
    world_model(grid, [BinarySensor(0.2, 0.15)]).save(tmp_path / "plain.json")
    world_model(grid, [BinarySensor(0.2, 0.15)] * 2).save(tmp_path / "plain2.json")
    for name, agents, plain in (("noisy.json", 1, False), ("plain.json", 1, True),
                                ("plain2.json", 2, True)):
        config = config_from_dict({"world": {"file": name},
                                   "search": {"strategy": "saccadic", "agents": agents},
                                   "grid": {"rows": 3, "cols": 3}}, base=tmp_path)
        team = teams(config)[0]
        assert build_scenario(config).models_of(team).plain_world is plain
        assert_same_block(run_block(build_scenario(config), team, 0, 120),
                          run_block(build_scenario(config), team, 0, 120, compiled=False))


def test_a_model_file_changed_between_runs_is_read_again(tmp_path):
    """In a notebook a user saves a model, runs, changes the file and runs again: the second run
    must search with the new file (the scenario is built anew for each run: nothing is cached)."""
    import os

    grid = Grid.lattice(3, 3)
    path = tmp_path / "agent.json"
    grid_search_model(grid, [BinarySensor(0.2, 0.15)], 0.5).save(path)
    config = config_from_dict({"model": {"file": "agent.json"}, "search": {"strategy": "saccadic"},
                               "grid": {"rows": 3, "cols": 3}}, base=tmp_path)
    first = build_scenario(config).models_of(teams(config)[0])
    grid_search_model(grid, [BinarySensor(0.05, 0.02)], 0.5).save(path)
    os.utime(path, ns=(1, os.stat(path).st_mtime_ns + 10**9))  # a later time, whatever the clock
    second = build_scenario(config).models_of(teams(config)[0])
    assert first.agent_sensors()[0].fpr == 0.2 and second.agent_sensors()[0].fpr == 0.05
