"""The occupancy method on the compiled kernel against the vectorised occupancy loop, its
reference (rocsafe_dbn.simulation.occupancy_engine).

Both draw the same variates in the same order (strategies group by group, then the world's
readings), so every per-run record must agree: integers (TTD, returned cells, readings,
truncation) exactly, floats (distance, traces, snapshots) to rounding, since the kernel
compares log-weights where the loop compares normalised beliefs and sums in another order.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from records import assert_same_block
from test_simulation_compiled_engine import strategy_variant_cases
from test_simulation_kernel_guards import interrupted_simulate

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, teams
from rocsafe_dbn.simulation.engine import SearchLoop, search_loop
from rocsafe_dbn.simulation.kernels import occupancy as compiled_occupancy
from rocsafe_dbn.simulation.runner import run_experiment

STRATEGIES = ["random", "sweep", "epsilon_greedy", "saccadic", "cost_weighted"]
VARIANTS = {
    "defaults": {},
    "three targets": {"search": {"targets": 3}},
    "likelihood SPRT, Gaussian prior": {"sprt": {"statistic": "likelihood"},
                                        "model": {"prior": "gaussian", "p_present": 0.25}},
    "model differs from the truth": {"model": {"fpr": 0.05, "fnr": 0.02},
                                     "sensor": {"fpr": 0.3, "fnr": 0.25}},
    "truncated by max_steps": {"run": {"max_steps": 20}},
    # fpr = fnr = alpha = beta: the thresholds are points of the statistic's lattice.
    "thresholds on the lattice": {"sensor": {"fpr": 0.3, "fnr": 0.3},
                                  "model": {"fpr": 0.3, "fnr": 0.3},
                                  "sprt": {"alpha": 0.3, "beta": 0.3}},
    # An accurate sensor decides a cell in two readings: max_targets is reached, often by
    # two cells crossing together (the kernel must take them in the reference's order).
    "accurate sensor, two agents, max_targets reached": {
        "sensor": {"fpr": 0.02, "fnr": 0.02}, "model": {"fpr": 0.02, "fnr": 0.02},
        "sprt": {"alpha": 0.01, "beta": 0.01, "statistic": "likelihood"},
        "search": {"targets": 3, "max_targets": 2, "agents": 2}},
    # Three agents on four cells: one cell is often read twice in a step.
    "three agents on a 2 x 2 grid": {"grid": {"rows": 2, "cols": 2},
                                     "search": {"agents": 3, "targets": 2}},
    "no target present": {"search": {"targets": 0, "max_targets": 1}},
    # p_present 0.1, posterior statistic: every cell is cleared before any reading (ttd 0).
    "decided at step 0": {"model": {"p_present": 0.1}},
    "wide neighbourhood, no exploration, free travel": {
        "search": {"epsilon": 0.0, "radius": 1.5, "travel_cost": 0.0}},
}


def _config(strategy: str, variant: str):
    raw = {"grid": {"rows": 5, "cols": 6},
           "search": {"method": "occupancy", "strategy": strategy},
           "run": {"runs": 150, "block_size": 150, "seed": 13}}
    for section, values in VARIANTS[variant].items():
        raw.setdefault(section, {}).update(values)
    return config_from_dict(raw)


@pytest.fixture
def occupancy_kernel_calls(monkeypatch):
    """Counts runs of the compiled occupancy search, so a test can tell it actually ran."""
    calls = []
    original = compiled_occupancy.run_occupancy_search

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(compiled_occupancy, "run_occupancy_search", spy)
    return calls


# As in test_simulation_compiled_engine.py (the occupancy kernel moves its agents with the
# same code): epsilon and radius are read by epsilon_greedy only, travel_cost by
# cost_weighted only, so on that variant any other strategy would rerun "defaults" exactly.
READ_BY = {"wide neighbourhood, no exploration, free travel": {"epsilon_greedy", "cost_weighted"}}
# Variants that change only the model or the SPRT: random and sweep never read the belief,
# so there they exercise only the occupancy update and test, the same for every strategy and
# run here for the three belief-reading ones. Random and sweep take these in turn; both keep
# every variant that changes the grid, the agents, the targets, the stop rule or truncation.
BELIEF_ONLY = ["likelihood SPRT, Gaussian prior", "model differs from the truth",
               "thresholds on the lattice"]


@pytest.mark.parametrize(("variant", "strategy"),
                         strategy_variant_cases(VARIANTS, STRATEGIES, READ_BY, BELIEF_ONLY))
def test_the_occupancy_kernel_gives_the_vectorised_results(strategy, variant,
                                                           occupancy_kernel_calls):
    config = _config(strategy, variant)
    scenario = build_scenario(config)
    team = teams(config)[0]
    assert search_loop(scenario, team) is SearchLoop.OCCUPANCY_KERNEL
    assert search_loop(scenario, team, compiled=False) is SearchLoop.OCCUPANCY
    # Block 0 records traces and snapshots; block 2 does not.
    for block in (0, 2):
        kernel = run_block(scenario, team, block, 150, compiled=True)
        vectorised = run_block(scenario, team, block, 150, compiled=False)
        assert_same_block(kernel, vectorised)
    assert len(occupancy_kernel_calls) == 2  # the compiled side ran the kernel, the other not
    if variant == "truncated by max_steps":
        assert kernel.truncated.any()
    if variant == "decided at step 0":
        assert (kernel.ttd == 0).all()
    if variant == "accurate sensor, two agents, max_targets reached":
        assert (kernel.n_found == 2).mean() > 0.5


def test_a_mixed_team_on_the_occupancy_kernel(occupancy_kernel_calls):
    config = config_from_dict({
        "grid": {"rows": 4, "cols": 5}, "search": {"method": "occupancy", "targets": 2},
        "agent": [{"strategy": "saccadic", "fpr": 0.1, "fnr": 0.1},
                  {"strategy": "sweep", "start": [0, 0], "true_fpr": 0.25},
                  {"strategy": "epsilon_greedy", "fpr": 0.3, "fnr": 0.2}],
        "run": {"runs": 120, "block_size": 120, "seed": 4}})
    scenario = build_scenario(config)
    team = teams(config)[0]
    assert_same_block(run_block(scenario, team, 0, 120, compiled=True),
                      run_block(scenario, team, 0, 120, compiled=False))
    assert len(occupancy_kernel_calls) == 1


def test_radiation_with_two_sources_falls_back_to_the_vectorised_loop(occupancy_kernel_calls):
    # The kernel draws radiation readings for one source only: two stay on the numpy loop.
    config = config_from_dict({
        "grid": {"rows": 3, "cols": 3}, "sensor": {"kind": "radiation"},
        "model": {"calibrated": True}, "search": {"method": "occupancy", "targets": 2},
        "run": {"runs": 30, "block_size": 30, "seed": 2, "max_steps": 300}})
    scenario = build_scenario(config)
    team = teams(config)[0]
    assert search_loop(scenario, team) is SearchLoop.OCCUPANCY
    result = run_block(scenario, team, 0, 30)
    assert len(occupancy_kernel_calls) == 0
    assert_same_block(result, run_block(scenario, team, 0, 30, compiled=False))


def test_the_experiment_names_the_occupancy_kernel():
    config = config_from_dict({"grid": {"rows": 3, "cols": 3},
                               "search": {"method": "occupancy", "strategy": ["saccadic", "sweep"]},
                               "run": {"runs": 40, "block_size": 20, "seed": 1}})
    result = run_experiment(config, progress=False)
    assert result.loop_names() == {"saccadic": "compiled occupancy kernel",
                                   "sweep": "compiled occupancy kernel"}


def test_occupancy_inputs_out_of_bounds_are_refused(monkeypatch):
    config = _config("saccadic", "defaults")
    scenario = build_scenario(config)
    captured = {}
    original = compiled_occupancy.run_occupancy_search

    def capture(plan, state, occ, rng):
        captured.update(plan=plan, state=state, occ=occ)
        return original(plan, state, occ, rng)

    monkeypatch.setattr(compiled_occupancy, "run_occupancy_search", capture)
    run_block(scenario, teams(config)[0], 1, 150)
    plan, state, occ = captured["plan"], captured["state"], captured["occ"]
    bad = occ._replace(logodds=np.zeros((3, 4)))  # 3 runs of 4 cells for 150 runs of 30
    with pytest.raises(compiled_occupancy.KernelInputError, match="logodds"):
        original(plan, state, bad, np.random.default_rng(0))


def test_simulate_names_the_occupancy_kernel(tmp_path, capsys):
    from rocsafe_dbn.cli.main import main

    path = tmp_path / "occupancy.toml"
    path.write_text('[grid]\nrows = 3\ncols = 3\n[run]\nruns = 10\nblock_size = 10\n'
                    '[search]\nmethod = "occupancy"\nstrategy = ["random", "saccadic"]\n')
    assert main(["simulate", str(path), "--no-store", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["loops"] == {"random": "compiled occupancy kernel",
                                 "saccadic": "compiled occupancy kernel"}
    assert main(["simulate", str(path), "--no-store", "--no-plots"]) == 0
    assert "loop: random: compiled occupancy kernel; saccadic: compiled occupancy kernel" in (
        capsys.readouterr().out.splitlines())


# One occupancy block long enough to be inside the kernel when the signal arrives.
LONG = """
[grid]
rows = 30
cols = 30
[search]
method = "occupancy"
strategy = "random"
[sprt]
alpha = 0.001
beta = 0.001
[run]
runs = 1000
block_size = 1000
seed = 3
"""


def test_ctrl_c_during_a_compiled_occupancy_simulate_prints_one_line_and_exits_130(tmp_path):
    warm, returncode, err = interrupted_simulate(tmp_path, LONG, warm_runs=2)
    assert json.loads(warm)["loops"] == {"random": "compiled occupancy kernel"}
    assert returncode == 130, err[-2000:]
    assert "Traceback" not in err and "SystemError" not in err
    lines = [line for line in err.replace("\r", "\n").splitlines()
             if line.strip() and "blocks" not in line and "compiling" not in line]
    assert len(lines) == 1 and "interrupted" in lines[0], lines
