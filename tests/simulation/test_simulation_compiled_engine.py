"""The compiled single-agent kernel against the vectorised engine loop, its reference.

Both draw the same variates in the same order, so every per-run record must agree: integers
(TTD, returned cells, readings, truncation) exactly, floats (distance, traces, snapshots) to
rounding, since the kernel compares linear weights where the loop compares normalised beliefs
computed from log-weights.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from records import assert_same_block

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.inference.static_target import reading_log_terms
from rocsafe_dbn.simulation import build_scenario, config_from_dict, kernels, run_block, teams
from rocsafe_dbn.simulation.engine import (
    COMPILED_STRATEGIES,
    KERNEL_SPRT_SPAN,
    SearchLoop,
    search_loop,
)
from rocsafe_dbn.simulation.kernels import loop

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
    # Where the ties tolerance matters: an over-cautious model leaves many near-equal beliefs.
    "over-estimated sensor model (docs/concepts/simulation.md)": {"model": {"fpr": 0.4, "fnr": 0.4}},
    # Tiny error bounds: long runs whose weights drift far enough to be rebased.
    "tiny error bounds, two targets": {"sprt": {"alpha": 1e-30, "beta": 1e-30},
                                       "search": {"targets": 2}},
    # fpr = fnr = alpha = beta: the thresholds are points of the statistic's lattice, hit
    # exactly in exact arithmetic (the SPRT's tolerance, not rounding, must decide).
    "thresholds on the lattice": {"sensor": {"fpr": 0.3, "fnr": 0.3},
                                  "model": {"fpr": 0.3, "fnr": 0.3},
                                  "sprt": {"alpha": 0.3, "beta": 0.3}},
    "one cell, on the lattice": {"grid": {"rows": 1, "cols": 1},
                                 "sensor": {"fpr": 0.3, "fnr": 0.3},
                                 "model": {"fpr": 0.3, "fnr": 0.3},
                                 "sprt": {"alpha": 0.3, "beta": 0.3}},
    # epsilon_greedy has no candidate and stays on its start cell: once that cell is cleared
    # the run can only be truncated. Every run is decided or stuck by step 32, so max_steps
    # 1000 truncates the same runs as the default 20000 (checked for all five strategies,
    # blocks 0 and 3) and keeps every other record, at a twentieth of the steps.
    "one row of two cells, no neighbours within the radius": {
        "grid": {"rows": 1, "cols": 2}, "search": {"radius": 0.5}, "run": {"max_steps": 1000}},
    "always exploring": {"search": {"epsilon": 1.0}},
    "no target present": {"search": {"targets": 0, "max_targets": 1}},
    "more targets allowed than cells": {"grid": {"rows": 2, "cols": 3},
                                        "search": {"targets": 2, "max_targets": 8}},
}


# The variants a strategy's move rule cannot tell from the defaults: epsilon and radius are
# read by epsilon_greedy only, travel_cost by cost_weighted only (kernels.lower puts them in
# the plan for those strategies alone), so any other strategy would rerun "defaults" exactly.
READ_BY = {"always exploring": {"epsilon_greedy"},
           "wide neighbourhood, no exploration, free travel": {"epsilon_greedy", "cost_weighted"}}
# Variants that change only the model, the SPRT or the number of targets: random and sweep
# never read the belief, so on these variants they exercise only the filter and SPRT code,
# which is the same for every strategy and runs here for the three belief-reading ones.
# Random and sweep take these variants in turn (each meets half of them); both keep every
# variant that changes the grid, the stop rule or the truncation.
BELIEF_ONLY = ["three targets", "likelihood SPRT, Gaussian prior", "model differs from the truth",
               "over-estimated sensor model (docs/concepts/simulation.md)",
               "tiny error bounds, two targets", "thresholds on the lattice"]


def strategy_variant_cases(variants, strategies, read_by, belief_only) -> list[tuple[str, str]]:
    """The (variant, strategy) pairs kept: a variant only with the strategies that read its
    parameters (``read_by``), and the ``belief_only`` variants taken by random and sweep in
    turn (also used by the occupancy kernel's matrix)."""
    cases = []
    for variant in variants:
        kept = [s for s in strategies if s in read_by.get(variant, strategies)]
        if variant in belief_only:
            blind = "random" if belief_only.index(variant) % 2 == 0 else "sweep"
            kept = [s for s in kept if s not in ("random", "sweep") or s == blind]
        cases += [(variant, strategy) for strategy in kept]
    return cases


@pytest.mark.parametrize(("variant", "strategy"),
                         strategy_variant_cases(VARIANTS, STRATEGIES, READ_BY, BELIEF_ONLY))
def test_the_kernel_gives_the_vectorised_results(strategy: str, variant: str, kernel_calls):
    raw = {"grid": {"rows": 5, "cols": 6}, "search": {"strategy": strategy},
           "run": {"runs": 200, "block_size": 200, "seed": 21}}
    for section, values in VARIANTS[variant].items():
        raw.setdefault(section, {}).update(values)
    config = config_from_dict(raw)
    team = teams(config)[0]
    # Block 0 records traces and snapshots; block 3 does not.
    for block in (0, 3):
        compiled = run_block(build_scenario(config), team, block, 200, compiled=True)
        vectorised = run_block(build_scenario(config), team, block, 200, compiled=False)
        assert_same_block(compiled, vectorised)
    assert len(kernel_calls) == 2  # the compiled side ran the kernel, the other side did not
    assert compiled.ttd.min() >= 1
    if variant == "tiny error bounds, two targets":
        assert compiled.readings.max() > 300  # long enough for weights to be rebased
    if variant == "truncated by max_steps":
        assert compiled.truncated.any()


def test_the_kernel_agrees_on_the_default_experiment(kernel_calls):
    # The source's default (10 x 10, the default experiment (docs/concepts/simulation.md)), with the long random-strategy runs.
    config = config_from_dict({"search": {"strategy": ["random", "saccadic"]},
                               "run": {"runs": 300, "block_size": 300, "seed": 5}})
    for team in teams(config):
        assert_same_block(run_block(build_scenario(config), team, 0, 300, compiled=True),
                          run_block(build_scenario(config), team, 0, 300, compiled=False))
    assert len(kernel_calls) == 2


@pytest.mark.parametrize(("alpha", "beta", "loop"), [
    (1e-300, 1e-100, SearchLoop.STATIC_TARGET), (1e-30, 1e-30, SearchLoop.KERNEL)])
def test_sprt_thresholds_beyond_the_kernels_range_run_on_the_vectorised_loop(alpha, beta, loop):
    # The thresholds are log((1 - beta) / alpha) and log(beta / (1 - alpha)): 921 nats apart
    # for 1e-300 and 1e-100, more than the kernel's linear rows hold between a cell and the
    # best (about 745 nats before a cell underflows to 0; the engine allows 600), and 138 nats
    # for 1e-30 and 1e-30. With the first pair the kernel had stopped runs early: after the
    # first found cell was excluded, the underflowed cells summed to 0.
    config = config_from_dict({
        "grid": {"rows": 2, "cols": 2}, "model": {"fpr": 0.2, "fnr": 0.5},
        "search": {"strategy": "random", "max_targets": 2},
        "sprt": {"alpha": alpha, "beta": beta}, "run": {"runs": 20, "block_size": 20}})
    upper = math.log((1 - beta) / alpha)
    lower = math.log(beta / (1 - alpha))
    assert (upper - lower > KERNEL_SPRT_SPAN) == (loop is SearchLoop.STATIC_TARGET)
    scenario = build_scenario(config)
    assert search_loop(scenario, teams(config)[0]) is loop


def test_the_kernel_agrees_near_the_limit_of_its_range(kernel_calls):
    # alpha = beta = 1e-130: thresholds 2 log(1e130) = 599 nats apart, just inside
    # KERNEL_SPRT_SPAN, on the case that broke beyond it (a 2 x 2 grid, a weak detector, two
    # targets sought, so that a found cell is excluded and the search goes on over cells
    # read thousands of times).
    config = config_from_dict({
        "grid": {"rows": 2, "cols": 2}, "model": {"fpr": 0.2, "fnr": 0.5},
        "search": {"strategy": "random", "max_targets": 2},
        "sprt": {"alpha": 1e-130, "beta": 1e-130}, "run": {"runs": 20, "block_size": 20}})
    scenario, team = build_scenario(config), teams(config)[0]
    assert search_loop(scenario, team) is SearchLoop.KERNEL
    compiled = run_block(scenario, team, 0, 20, compiled=True)
    assert_same_block(compiled, run_block(scenario, team, 0, 20, compiled=False))
    assert len(kernel_calls) == 1
    assert compiled.readings.mean() > 1000  # long searches: the weights spread far


def test_the_kernel_covers_exactly_the_strategies_the_engine_sends_it():
    assert set(kernels.STRATEGY_CODES) == COMPILED_STRATEGIES


@pytest.mark.parametrize("rebase", [False, True])
def test_the_kernels_filter_update_replays_the_batched_filter(rebase: bool):
    # loop._read / loop._recompute restate BatchStaticTargetFilter.update / exclude for one
    # row, on the kernel's linear rows (a second implementation, proven equal). A random
    # reading sequence on 3 rows of 7 cells, with exclusions; with ``rebase`` the positive
    # readings pile up on one cell so that its weight passes BIG_WEIGHT and the row is
    # rescaled. The filter is the reference; the kernel's rows are compared after converting
    # a copy back to log-weights, as the driver does at the end of a block.
    rng = np.random.default_rng(8)
    prior = rng.dirichlet(np.ones(8), size=3)
    reference, replay = BatchStaticTargetFilter(prior), BatchStaticTargetFilter(prior)
    w, offset, total, error = replay.state_arrays()
    kernels._to_linear(w, offset, total, error)
    fpr, fnr = 0.2, 0.15
    log_miss, delta = reading_log_terms(fpr, fnr)
    ratio = np.exp(delta)
    top_valid, top_w, top_count = np.zeros(3, bool), np.zeros(3), np.zeros(3, np.int64)
    stale = np.zeros(3, bool)
    rescaled = False
    for step in range(400):
        row = step % 3
        cell = 2 if rebase else int(rng.integers(7))
        value = int(rng.random() < (0.95 if rebase else 0.4))
        reference.update(np.array([row]), np.array([cell]), np.array([bool(value)]), fpr, fnr)
        renew = loop._read(w, offset, total, error, stale, top_valid, top_w, top_count, row,
                           cell, log_miss[value], ratio[value])
        if renew:
            loop._recompute(w, offset, total, error, row, 7)
        # A rescale divides the row by its best weight, which becomes exactly 1.
        rescaled |= renew and bool(w[row, :7].max() == 1.0)
        if not rebase and step % 97 == 96:
            reference.exclude(np.array([row]), np.array([cell]))
            w[row, cell] = 0.0
            loop._recompute(w, offset, total, error, row, 7)
        with np.errstate(divide="ignore"):
            present, absent = offset + np.log(total), offset + np.log(w[:, 7])
        np.testing.assert_allclose(present, reference.log_joints()[0], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(absent, reference.log_joints()[1], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(w / (total + w[:, 7])[:, None], reference.belief(),
                                   rtol=1e-9, atol=1e-15)
    assert rescaled == rebase
