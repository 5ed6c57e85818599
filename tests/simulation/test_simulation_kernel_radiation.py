"""The radiation sensor's world on the compiled kernel, record for record against the
vectorised loop (its reference): the kernel draws each reading against the world CPD's own
``P(1 | cell, source)`` table, one uniform per run in the loop's order."""

import pytest

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block
from rocsafe_dbn.simulation.engine import SearchLoop, search_loop
from tests.records import assert_same_block

STRATEGIES = ["random", "sweep", "epsilon_greedy", "saccadic", "cost_weighted"]
# A source strong enough to be heard a cell or two away, so neighbours read 1 often.
RADIATION = {"strength": 2.0, "background": 0.05, "altitude_m": 1.0, "cell_size_m": 1.0,
             "integration_s": 1.0, "counts_per_usv": 2.0, "threshold": 2.5}


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("agents", [1, 2])
def test_radiation_on_the_kernel_gives_the_vectorised_records(strategy, agents, kernel_calls):
    scenario = build_scenario(config_from_dict({
        "grid": {"rows": 4, "cols": 5}, "sensor": {"kind": "radiation"}, "radiation": RADIATION,
        "model": {"calibrated": True}, "search": {"strategy": strategy, "agents": agents},
        "run": {"runs": 150, "block_size": 150, "seed": 8}}))
    team = scenario.teams[0]
    assert search_loop(scenario, team) is SearchLoop.KERNEL
    assert search_loop(scenario, team, compiled=False) is SearchLoop.STATIC_TARGET
    for block in (0, 1):
        assert_same_block(run_block(scenario, team, block, 150, compiled=True),
                          run_block(scenario, team, block, 150, compiled=False))
    assert len(kernel_calls) == 2


def test_radiation_with_two_sources_stays_on_the_vectorised_loop():
    # Two sources add their dose rates: no (cell, source) table, so the kernel is not used.
    scenario = build_scenario(config_from_dict({
        "grid": {"rows": 3, "cols": 3}, "sensor": {"kind": "radiation"},
        "search": {"targets": 2, "max_targets": 2}}))
    assert search_loop(scenario, scenario.teams[0]) is SearchLoop.STATIC_TARGET
