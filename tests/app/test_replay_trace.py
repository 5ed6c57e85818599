"""The page's replay from the experiment's own trace of run 0 equals the replay computed the
old way (block 0 simulated again on the vectorised loop with an observer, cut short at run
0's last step), record for record: kept steps, the drones' cells, the outcome exactly, the
beliefs to rounding (the kernel works on log-weights)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rocsafe_dbn.app import work
from rocsafe_dbn.simulation import build_scenario, config_from_dict
from rocsafe_dbn.simulation.run_trace import TRACE_FRAMES

CONFIGS = {
    "four strategies, one drone": {"search": {"strategy": ["random", "sweep", "epsilon_greedy",
                                                           "saccadic"]}},
    "three drones, two targets": {"search": {"strategy": ["saccadic", "cost_weighted"],
                                             "agents": 3, "targets": 2}},
    "a mixed team, lossy links": {
        "agent": [{"strategy": "saccadic"}, {"strategy": "sweep"}, {"strategy": "random"}],
        "comms": {"model": "inverse_distance", "range": 3.0}},
    # Run 0 longer than the page's frames: the thinned replay must keep the same steps.
    "a long run, thinned": {"search": {"strategy": ["random"]}, "model": {"fpr": 0.4, "fnr": 0.4},
                            "sprt": {"alpha": 1e-4, "beta": 1e-4}},
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_replay_from_the_trace_equals_the_replay_simulated_again(name, tmp_path):
    raw = {"grid": {"rows": 6, "cols": 6}, "run": {"runs": 30, "block_size": 10, "seed": 7},
           **CONFIGS[name]}
    config = config_from_dict(json.loads(json.dumps(raw)))
    result, replays = work._search(config, tmp_path / "store")
    scenario = build_scenario(config)
    records = {r.label: r.arrays for r in result.records}
    assert len(replays) == len(scenario.teams)
    for team, replay in zip(scenario.teams, replays, strict=True):
        old = work._replay(team.label, work._rerun_first_run(scenario, team, 10),
                           records[team.label])
        new_frames, old_frames = replay.pop("frames"), old.pop("frames")
        assert replay == old, team.label  # steps, cells, colour scale, outcome
        np.testing.assert_allclose(new_frames, old_frames, rtol=1e-9, atol=1e-12)
        if name == "a long run, thinned":
            assert replay["ttd"] > work.REPLAY_FRAMES and len(replay["steps"]) <= work.REPLAY_FRAMES + 1


def test_the_page_keeps_as_many_frames_as_the_trace():
    assert work.REPLAY_FRAMES == TRACE_FRAMES
