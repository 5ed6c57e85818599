"""The page's belief replay: run 0 of the experiment itself (equal to the experiment's trace of
run 0), recorded by the experiment as it ran (nothing simulated again), and read from disk a
page at a time."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest
from live import serve_in_thread, wait_job

from rocsafe_dbn.app import AppSettings, work
from rocsafe_dbn.app.schemas import SearchBody
from rocsafe_dbn.simulation import config_from_dict, run_experiment

CONFIG = {
    "search": {"strategy": ["saccadic", "random"]},
    "sensor": {"fpr": 0.1, "fnr": 0.1},
    "model": {"fpr": 0.1, "fnr": 0.1},
    "run": {"runs": 60, "block_size": 20, "seed": 3},
}


def test_the_replay_is_run_0_of_the_experiment(tmp_path, monkeypatch):
    import rocsafe_dbn.simulation as simulation
    import rocsafe_dbn.simulation.runner as runner

    # Every block goes through run_block: the experiment's (through the runner) and any
    # replay's (run 0 of block 0 again, cut short at its last step); count them apart.
    experiment: list[tuple[str, int]] = []
    replayed: list[tuple[str, int, int]] = []
    original = simulation.run_block

    def in_experiment(config, team, block, runs, *args, **kwargs):
        experiment.append((team.label, block))
        return original(config, team, block, runs, *args, **kwargs)

    def in_replay(config, team, block, runs, *args, observer=None, **kwargs):
        steps: list[int] = []

        def watch(view):
            steps.append(view.step)
            observer(view)

        try:
            return original(config, team, block, runs, *args, observer=watch, **kwargs)
        finally:
            replayed.append((team.label, block, steps[-1]))

    monkeypatch.setattr(runner, "run_block", in_experiment)
    monkeypatch.setattr(simulation, "run_block", in_replay)
    body = SearchBody(config=CONFIG).model_dump()
    work.execute("search", body, str(tmp_path))
    # 2 strategies x 3 blocks of 20 runs: each simulated once for the experiment.
    assert sorted(experiment) == sorted((s, b) for s in ("saccadic", "random") for b in range(3))
    monkeypatch.undo()
    # The experiment as `rocsafe-dbn simulate` runs it (no observer, the compiled kernel).
    expected = run_experiment(config_from_dict(json.loads(json.dumps(CONFIG))), progress=False)
    view = work.read_view(tmp_path)
    assert view is not None
    for replay, records in zip(view["replays"], expected.records, strict=True):
        assert replay["strategy"] == records.label
        # Run 0's own outcome: its time to decision and its target.
        assert replay["ttd"] == records.arrays["agent_ttd"][0, 0] == replay["steps"][-1]
        assert replay["targets"] == records.arrays["targets"][0].tolist()
        assert replay["found"] == [int(c) for c in records.arrays["agent_found"][0, 0] if c >= 0]
        # Its belief in presence at each replayed step is the experiment's trace of run 0
        # (row step - 1), which stops (NaN) after run 0's last step.
        trace = records.trace[:, 0]
        assert np.isnan(trace[replay["ttd"]:]).all() and not np.isnan(trace[: replay["ttd"]]).any()
        steps = np.array(replay["steps"]) - 1
        np.testing.assert_allclose(replay["presence"], trace[steps], atol=2e-6)
        # Every step of the run while it is short enough (the replay thins longer runs).
        if replay["ttd"] <= work.REPLAY_FRAMES:
            assert replay["steps"] == list(range(1, replay["ttd"] + 1))
    # The replay is the experiment's own trace of run 0: no block was simulated again
    # (it used to simulate block 0 once more per strategy, up to run 0's last step).
    assert replayed == []


def test_a_long_run_is_thinned_evenly_and_keeps_its_last_step():
    class View:  # what the observer reads of a step (one run, one agent)
        def __init__(self, step: int, active: bool) -> None:
            self.step = step
            self.active = np.array([[active]])
            self.positions = np.array([[0]])  # every agent's cell (run 0's row)
            self.beliefs = self

        def belief(self, rows):
            return np.full((1, 3), float(self.step))

    observer = work._FirstRun()
    last = 5457  # the length of the run that took 7 minutes to replay
    for step in range(1, last):
        observer(View(step, True))
    with pytest.raises(work._RunZeroStopped):  # the rest of the block is not needed
        observer(View(last, False))
    observer(View(last + 1, False))  # after it stopped: ignored
    steps, frames = observer.result()
    assert len(steps) <= work.REPLAY_FRAMES + 1 and steps[-1] == last
    # Every 32nd step from step 1 (5457 steps halved to fewer than 300 five times), then the last.
    assert steps[:-1] == list(range(1, last + 1, 32))
    assert (frames[:, 0] == steps).all()


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with serve_in_thread(AppSettings(data_dir=tmp_path_factory.mktemp("data"))) as base:
        yield base


def test_replays_are_paged_from_disk(served, monkeypatch):
    with httpx.Client(base_url=served, timeout=60) as http:
        response = http.post("/api/search", json={"config": CONFIG})
        assert response.status_code == 202, response.text
        job = wait_job(http, served, response.json()["job"])
        assert job["state"] == "done", job["error"]
        replay = job["view"]["replays"][0]
        whole = replay["belief"]  # 100 cells: the whole replay fits in the first page
        assert len(whole) == replay["frames"] == len(replay["steps"])
        # Pages of 2 frames (250 values of 100 cells), read back in turn, make up the whole.
        monkeypatch.setattr(work, "REPLAY_PAGE_VALUES", 250)
        pages, start = [], 0
        while start < replay["frames"]:
            page = http.get(f"/api/jobs/{job['id']}/replays/0", params={"start": start}).json()
            assert page["page_frames"] == 2 and len(page["belief"]) <= 2 and page["start"] == start
            pages.extend(page["belief"])
            start += len(page["belief"])
        assert pages == whole
        first = http.get(f"/api/jobs/{job['id']}", params={}).json()["view"]["replays"][0]
        assert first["belief"] == whole[:2] and first["frames"] == replay["frames"]
        assert http.get(f"/api/jobs/{job['id']}/replays/9").status_code == 404
        assert http.get(f"/api/jobs/{job['id']}/replays/0", params={"start": -1}).status_code == 422
