"""Run 0's trace (rocsafe_dbn.simulation.run_trace): recorded by the compiled kernel exactly as
by the vectorised loop (cells, readings and kept steps equal, beliefs to rounding), its
readings the ones the belief was filtered with, its thinning rule, and the records unchanged
by recording it."""

from __future__ import annotations

import numpy as np
import pytest
from records import assert_same_block

from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, run_experiment
from rocsafe_dbn.simulation.engine import SearchLoop, search_loop
from rocsafe_dbn.simulation.run_trace import RunTraceRecorder

TEAMS = {
    "saccadic": {"search": {"strategy": "saccadic"}},
    "sweep, two targets": {"search": {"strategy": "sweep", "targets": 2}},
    "three mixed agents, lossy links": {
        "agent": [{"strategy": "saccadic"}, {"strategy": "random"}, {"strategy": "epsilon_greedy"}],
        "comms": {"model": "inverse_distance", "range": 3.0}},
    # An over-cautious model and tiny error bounds: run 0 takes > 300 steps (thinned).
    "a long random run": {"search": {"strategy": "random"}, "model": {"fpr": 0.4, "fnr": 0.4},
                          "sprt": {"alpha": 1e-4, "beta": 1e-4}},
    "truncated by max_steps": {"search": {"strategy": "random"}, "run": {"max_steps": 25}},
}


def _scenario(team: str, **run):
    raw = {"grid": {"rows": 5, "cols": 6}, "run": {"runs": 40, "block_size": 40, "seed": 9}}
    for section, values in TEAMS[team].items():
        if isinstance(values, dict):
            raw.setdefault(section, {}).update(values)
        else:
            raw[section] = values
    raw["run"].update(run)
    return build_scenario(config_from_dict(raw))


@pytest.mark.parametrize("team", list(TEAMS))
def test_the_kernel_records_run_0_as_the_vectorised_loop_does(team, kernel_calls):
    scenario = _scenario(team)
    this = scenario.teams[0]
    assert search_loop(scenario, this) is SearchLoop.KERNEL
    kernel = run_block(scenario, this, 0, 40, compiled=True, first_run_trace=True)
    vectorised = run_block(scenario, this, 0, 40, compiled=False, first_run_trace=True)
    assert len(kernel_calls) == 1
    assert_same_block(kernel, vectorised)
    a, b = kernel.first_run, vectorised.first_run
    assert a is not None and b is not None
    for name in ("steps", "cells", "readings"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_allclose(a.beliefs, b.beliefs, rtol=1e-9, atol=1e-12)
    assert a.belief_max == pytest.approx(b.belief_max, rel=1e-9)
    # Run 0 until agent 0 stopped: its own time to decision, every step's cells.
    assert a.steps[-1] == kernel.agent_ttd[0, 0] == len(a.cells)
    assert len(a.steps) <= 300 + 1
    if team == "a long random run":
        assert a.steps[-1] > 300 and len(a.steps) < a.steps[-1]  # thinned
    if team == "truncated by max_steps":
        assert kernel.truncated[0] and a.steps[-1] == 25


def test_the_trace_does_not_change_the_records_and_is_kept_for_block_0_only():
    scenario = _scenario("three mixed agents, lossy links")
    team = scenario.teams[0]
    plain = run_block(scenario, team, 0, 40)
    traced = run_block(scenario, team, 0, 40, first_run_trace=True)
    assert plain.first_run is None and traced.first_run is not None
    assert_same_block(traced, plain)
    assert run_block(scenario, team, 1, 40, first_run_trace=True).first_run is None


def test_the_readings_are_those_the_belief_was_filtered_with():
    # One agent, one target: agent 0's belief after step t is the prior updated, in order,
    # with the trace's readings at its cells (the grid fast path, fed by hand).
    scenario = _scenario("saccadic")
    result = run_block(scenario, scenario.teams[0], 0, 40, first_run_trace=True)
    trace = result.first_run
    assert set(np.unique(trace.readings)) <= {0, 1}  # one agent: a reading every step
    assert trace.readings.sum() >= 1
    n = scenario.models_of(scenario.teams[0]).grid.n_cells
    filt = BatchStaticTargetFilter(np.append(np.full(n, 0.5 / n), 0.5)[None, :])
    kept = {int(s): k for k, s in enumerate(trace.steps)}
    for step, (cell, value) in enumerate(zip(trace.cells[:, 0], trace.readings[:, 0]), start=1):
        filt.update(np.array([0]), np.array([cell]), np.array([bool(value)]), 0.2, 0.15)
        if step in kept:
            np.testing.assert_allclose(trace.beliefs[kept[step]], filt.belief()[0], rtol=1e-9)
    assert result.readings[0] == len(trace.readings)


def test_a_stopped_agent_takes_no_reading():
    scenario = _scenario("three mixed agents, lossy links")
    result = run_block(scenario, scenario.teams[0], 0, 40, first_run_trace=True)
    trace = result.first_run
    for a in range(3):  # -1 exactly from the step after the agent stopped
        ttd = result.agent_ttd[0, a]
        assert (trace.readings[: min(ttd, len(trace.readings)), a] >= 0).all()
        assert (trace.readings[ttd:, a] == -1).all()


def test_the_experiment_hands_back_run_0_of_each_team(tmp_path):
    config = config_from_dict({"grid": {"rows": 4, "cols": 4},
                               "search": {"strategy": ["saccadic", "random"]},
                               "run": {"runs": 30, "block_size": 10, "seed": 2}})
    result = run_experiment(config, out=tmp_path, progress=False, first_run_trace=True)
    assert len(result.first_runs) == 2
    for trace, records in zip(result.first_runs, result.records, strict=True):
        assert trace is not None and trace.steps[-1] == records.arrays["agent_ttd"][0, 0]
    # A second run loads every block from the store: no trace to hand back.
    again = run_experiment(config, out=tmp_path, progress=False, first_run_trace=True)
    assert again.simulated_blocks == 0 and again.first_runs == (None, None)
    assert run_experiment(config, progress=False).first_runs == ()


def test_a_moving_target_is_traced_on_the_kernel():
    # The kernel draws a moving target's steps its own way, so the vectorised loop's run 0 is
    # another run: the trace must be the kernel's own run 0 (its outcome in the records).
    scenario = build_scenario(config_from_dict({
        "grid": {"rows": 5, "cols": 5}, "world": {"motion": "random_walk", "stay": 0.9},
        "model": {"motion": "random_walk", "stay": 0.9},
        "run": {"runs": 20, "block_size": 20, "seed": 4}}))
    team = scenario.teams[0]
    assert search_loop(scenario, team) is SearchLoop.KERNEL
    result = run_block(scenario, team, 0, 20, first_run_trace=True)
    trace = result.first_run
    assert trace.steps[-1] == result.agent_ttd[0, 0] == len(trace.cells)
    np.testing.assert_allclose(trace.beliefs.sum(axis=1), 1.0, rtol=1e-12)


def test_the_thinning_keeps_every_stride_th_step_and_the_last():
    # 1000 steps, 10 frames: the stride doubles whenever 10 are held (1 -> 2 -> ... -> 128),
    # keeping steps 1, 1 + 128, ... (1000 - 1) // 128 + 1 = 8 frames, then the last step.
    recorder = RunTraceRecorder(frames=10)
    for step in range(1, 1001):
        recorder.record(step, np.array([step, 0.0]), np.array([step % 7]), np.array([1]),
                        searching=step < 1000)
    assert recorder.stopped
    recorder.record(1001, np.array([0.0, 1.0]), np.array([0]), np.array([0]), True)  # ignored
    trace = recorder.result()
    assert trace.steps.tolist() == list(range(1, 1001, 128)) + [1000]
    assert (trace.beliefs[:, 0] == trace.steps).all() and trace.belief_max == 1000
    assert trace.kept_cells()[:, 0].tolist() == [s % 7 for s in trace.steps]
    with pytest.raises(ValueError, match="at least 2"):
        RunTraceRecorder(frames=1)
