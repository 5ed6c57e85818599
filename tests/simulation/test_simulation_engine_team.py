"""The team's time to decision and answer (docs/concepts/several.md), and runs without a target."""

import numpy as np

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_experiment, teams
from rocsafe_dbn.simulation.engine import run_block


def test_team_ttd_and_answer_are_the_last_agent_to_stop():
    # Three agents with different sensors stop at different steps; several agents (docs/concepts/several.md): the run's
    # TTD is the step when the last one stopped, and the team's answer is that agent's.
    config = config_from_dict({
        "grid": {"rows": 4, "cols": 4},
        "agent": [{"strategy": "saccadic", "fpr": 0.1, "fnr": 0.1},
                  {"strategy": "random", "fpr": 0.3, "fnr": 0.3},
                  {"strategy": "sweep"}],
        "comms": {"model": "inverse_distance", "range": 2.0},
        "run": {"runs": 300, "block_size": 300},
    })
    result = run_block(build_scenario(config), teams(config)[0], 0, 300)
    assert (result.ttd == result.agent_ttd.max(axis=1)).all()
    last = result.agent_ttd == result.ttd[:, None]
    for r in range(300):
        candidates = np.flatnonzero(last[r])
        # The team's cells are those of one of the agents that stopped last.
        assert any((result.found[r] == result.agent_found[r, a]).all() for a in candidates)
        assert any(result.n_found[r] == result.agent_n_found[r, a] for a in candidates)
    assert (result.agent_ttd.min(axis=1) < result.ttd).any()  # agents do stop at different steps


def test_runs_without_a_target_measure_false_alarms():
    # No target: a returned cell is a false alarm; there is no false negative to count.
    config = config_from_dict({"grid": {"rows": 3, "cols": 3}, "search": {"targets": 0,
                               "strategy": "saccadic"}, "run": {"runs": 400, "block_size": 200}})
    assert config.search.target_limit == 1
    summary = run_experiment(config, progress=False).summaries[0]
    assert np.isnan(summary.false_negative_rate)
    returned_any = summary.decision_matrix[1:].sum()
    assert summary.wrong_location_rate == returned_any
    # With a true absence, Wald's bound for the posterior statistic at p_present 0.5 (prior odds
    # 1, so the statistic is the likelihood ratio): P(accept present | H0) <= alpha / (1 - beta)
    # = 0.1 / 0.85 = 0.118; allow 4 standard errors of 400 runs.
    assert returned_any <= 0.118 + 4 * np.sqrt(0.118 * 0.882 / 400)
