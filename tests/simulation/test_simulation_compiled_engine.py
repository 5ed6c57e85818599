"""The compiled single-agent kernel against the vectorised engine loop, its reference.

Both draw the same variates in the same order, so every per-run record must agree: integers
(TTD, returned cells, readings, truncation) exactly, floats (distance, traces, snapshots) to
rounding, since the kernel compares log-weights where the loop compares normalised beliefs
and the two use different exp/log implementations.
"""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.simulation import config_from_dict, run_block, teams

STRATEGIES = ["random", "sweep", "epsilon_greedy", "saccadic", "cost_weighted"]
VARIANTS = {
    "defaults": {},
    "three targets": {"search": {"targets": 3}},
    "likelihood SPRT, Gaussian prior": {"sprt": {"statistic": "likelihood"},
                                        "model": {"prior": "gaussian", "p_present": 0.25}},
    "model differs from the truth": {"model": {"fpr": 0.05, "fnr": 0.02},
                                     "sensor": {"fpr": 0.3, "fnr": 0.25}},
    "truncated by max_steps": {"run": {"max_steps": 30}},
    "wide neighbourhood, no exploration, free travel": {
        "search": {"epsilon": 0.0, "radius": 1.5, "travel_cost": 0.0}},
}


def assert_same_block(compiled, vectorised) -> None:
    for key, expected in vectorised.arrays().items():
        actual = compiled.arrays()[key]
        assert actual.shape == expected.shape, key
        if expected.dtype.kind == "f":
            np.testing.assert_array_equal(np.isnan(actual), np.isnan(expected), err_msg=key)
            np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-12, err_msg=key)
        else:
            np.testing.assert_array_equal(actual, expected, err_msg=key)


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_the_kernel_gives_the_vectorised_results(strategy: str, variant: str):
    raw = {"grid": {"rows": 5, "cols": 6}, "search": {"strategy": strategy},
           "run": {"runs": 200, "block_size": 200, "seed": 21}}
    for section, values in VARIANTS[variant].items():
        raw.setdefault(section, {}).update(values)
    config = config_from_dict(raw)
    team = teams(config)[0]
    # Block 0 records traces and snapshots; block 3 does not.
    for block in (0, 3):
        compiled = run_block(config, team, block, 200, compiled=True)
        vectorised = run_block(config, team, block, 200, compiled=False)
        assert_same_block(compiled, vectorised)
    assert compiled.ttd.min() >= 1
    if variant == "truncated by max_steps":
        assert compiled.truncated.any()


def test_the_kernel_agrees_on_the_default_experiment():
    # The source's default (10 x 10, SPEC section 9) with its long random-strategy runs, where
    # rebasing and exact re-summation of the running totals happen (weights drift by up to
    # thousands of readings).
    config = config_from_dict({"search": {"strategy": ["random", "saccadic"]},
                               "run": {"runs": 300, "block_size": 300, "seed": 5}})
    for team in teams(config):
        assert_same_block(run_block(config, team, 0, 300, compiled=True),
                          run_block(config, team, 0, 300, compiled=False))
