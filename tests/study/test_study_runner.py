"""The study runner: bit-identical results serially, on local worker processes and on a Dask
cluster (also when a worker is killed mid-study), whatever the grouping of blocks into tasks;
one stream per point; resuming from the store."""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
from pathlib import Path

import distributed
import numpy as np
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.simulation import run_experiment
from rocsafe_dbn.study import StudyResult, run_study, study_from_dict

# 2 x 2 points, 2 strategies, 200 runs in blocks of 50: 32 blocks, about 2 s of CPU.
STUDY = {
    "grid": {"rows": 4, "cols": 4},
    "search": {"strategy": ["epsilon_greedy", "saccadic"]},
    "run": {"runs": 200, "block_size": 50, "seed": 11},
    "sweep": {"model.p_present": [0.3, 0.7], "search.agents": [1, 2]},
}
N_BLOCKS = 4 * 2 * 4
TIMEOUT = 240  # seconds: the test machines are shared and can be slow


def assert_same(a: StudyResult, b: StudyResult) -> None:
    """Every per-run array, trace and snapshot of every point and team is bit-identical."""
    assert len(a.points) == len(b.points)
    for pa, pb in zip(a.points, b.points):
        assert pa.point.values == pb.point.values
        assert [r.label for r in pa.experiment.records] == [r.label for r in pb.experiment.records]
        for ra, rb in zip(pa.experiment.records, pb.experiment.records):
            assert ra.arrays.keys() == rb.arrays.keys()
            for name in ra.arrays:
                np.testing.assert_array_equal(ra.arrays[name], rb.arrays[name], err_msg=name)
            np.testing.assert_array_equal(ra.trace, rb.trace)
            np.testing.assert_array_equal(ra.snapshots, rb.snapshots)
    assert json.dumps(a.to_json()) == json.dumps(b.to_json())


@pytest.fixture(scope="module")
def study():
    return study_from_dict(STUDY)


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """The store that the serial run wrote (tests copy it before changing it)."""
    return tmp_path_factory.mktemp("serial") / "store"


@pytest.fixture(scope="module")
def serial(study, stored):
    return run_study(study, out=stored, progress=False)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local:
        yield local


def test_serial_results_cover_every_point_and_strategy(study, serial):
    assert serial.simulated_blocks == N_BLOCKS and serial.loaded_blocks == 0
    rows = serial.to_json()["results"]
    assert [(r["point"]["model.p_present"], r["point"]["search.agents"], r["strategy"]) for r in rows] == [
        (p, a, s) for p in (0.3, 0.7) for a in (1, 2) for s in ("epsilon_greedy", "saccadic")]
    assert all(r["runs"] == 200 for r in rows)
    assert {"mean_ttd", "sd_ttd", "false_negative_rate", "wrong_location_rate",
            "decision_matrix"} <= rows[0].keys()


def test_a_point_is_the_experiment_run_with_its_index_as_stream(study, serial):
    # The lead's runner, given stream=(index,), is an independent route to the same numbers.
    for point, result in [(study.points[i], serial.points[i]) for i in (0, 3)]:
        experiment = run_experiment(point.config, progress=False, stream=(point.index,))
        assert [s.to_json() for s in experiment.summaries] == [
            s.to_json() for s in result.experiment.summaries]


def test_points_draw_independent_worlds(serial):
    # Worlds depend on the grid, the targets and the stream only; without the point in the
    # stream every point would search the very same targets.
    targets = [p.experiment.records[0].arrays["targets"] for p in serial.points]
    for i in range(len(targets)):
        for j in range(i):
            assert not np.array_equal(targets[i], targets[j])


def test_grouping_blocks_into_tasks_changes_nothing(study, serial):
    assert_same(run_study(study, progress=False, blocks_per_task=3), serial)


def test_local_worker_processes_give_identical_results(study, serial):
    assert_same(run_study(study, progress=False, workers=2), serial)


def test_a_dask_cluster_gives_identical_results(study, serial, cluster, tmp_path):
    result = run_study(study, out=tmp_path, scheduler=cluster.scheduler_address, progress=False,
                       blocks_per_task=2)
    assert result.simulated_blocks == N_BLOCKS
    assert_same(result, serial)
    # What the client wrote is what a serial rerun loads.
    rerun = run_study(study, out=tmp_path, progress=False)
    assert rerun.simulated_blocks == 0 and rerun.loaded_blocks == N_BLOCKS
    assert_same(rerun, serial)


def test_a_connected_client_can_be_passed(study, serial, cluster):
    with distributed.Client(cluster) as client:
        assert_same(run_study(study, scheduler=client, progress=False), serial)
        assert client.status == "running"  # a client the caller owns is left open


def _set_numpy_version(version: str) -> str:
    previous, np.__version__ = np.__version__, version
    return previous


def test_workers_with_another_numpy_are_refused(study, cluster):
    with distributed.Client(cluster) as client:
        previous = client.run(_set_numpy_version, "0.0.1")
        try:
            with pytest.raises(ValueError, match=r"worker tcp://\S+ has numpy 0.0.1 but this "
                                                 r"process has \S+; install the same versions"):
                run_study(study, scheduler=client, progress=False)
        finally:
            for worker, version in previous.items():
                client.run(_set_numpy_version, version, workers=[worker])


def test_killing_a_worker_mid_study_loses_nothing(study, serial, cluster):
    with distributed.Client(cluster) as killer:
        killer.wait_for_workers(2, timeout=TIMEOUT)
        pids = killer.run(os.getpid)
        killed: list[int] = []

        def kill_one(point: int, team: str, block: int) -> None:
            # On the first stored block, SIGKILL the worker with the most work (tasks running or
            # results not yet fetched): the scheduler must recompute all of it elsewhere.
            if killed:
                return
            processing, held = killer.processing(), killer.has_what()
            victim = max(pids, key=lambda w: len(processing.get(w, ())) + len(held.get(w, ())))
            killed.append(pids[victim])
            os.kill(pids[victim], signal.SIGKILL)

        outcome: dict[str, object] = {}

        def work() -> None:
            try:
                outcome["result"] = run_study(study, scheduler=cluster.scheduler_address,
                                              progress=False, on_block=kill_one)
            except BaseException as error:
                outcome["error"] = error

        thread = threading.Thread(target=work, daemon=True)
        thread.start()
        thread.join(TIMEOUT)
        assert not thread.is_alive(), f"the study did not finish within {TIMEOUT} s"
        assert "error" not in outcome, outcome.get("error")
        assert len(killed) == 1
        with pytest.raises(ProcessLookupError):
            os.kill(killed[0], 0)  # the worker really is dead
        killer.wait_for_workers(2, timeout=TIMEOUT)  # its nanny starts a new one
        assert killed[0] not in killer.run(os.getpid).values()
    assert_same(outcome["result"], serial)


def test_a_rerun_skips_finished_blocks(study, serial, stored, tmp_path):
    assert serial.simulated_blocks == N_BLOCKS and serial.loaded_blocks == 0
    tmp_path = Path(shutil.copytree(stored, tmp_path / "store"))
    # Layout: study.json, then one result store per point.
    index = json.loads((tmp_path / "study.json").read_text())
    assert [p["values"] for p in index["points"]] == [p.values for p in study.points]
    for entry, point in zip(index["points"], study.points):
        directory = tmp_path / entry["directory"]
        assert directory == tmp_path / f"point_{point.index:04d}" / point.config.fingerprint()
        assert len(list(directory.glob("*/block_*_50.npz"))) == 8
        assert (directory / "config.json").exists()

    # An interrupted study: two blocks lost (and a stray temporary file from a dead writer).
    lost = sorted(tmp_path.glob("point_0002/*/saccadic/block_*.npz"))[1:3]
    for path in lost:
        path.unlink()
    (lost[0].parent / (lost[0].name + ".123.tmp")).write_bytes(b"partial")
    simulated: list[tuple[int, str, int]] = []
    second = run_study(study, out=tmp_path, progress=False,
                       on_block=lambda *done: simulated.append(done))
    assert simulated == [(2, "saccadic", 1), (2, "saccadic", 2)]
    assert second.simulated_blocks == 2 and second.loaded_blocks == N_BLOCKS - 2
    assert_same(second, serial)

    third = run_study(study, out=tmp_path, progress=False, on_block=lambda *done: simulated.append(done))
    assert third.simulated_blocks == 0 and len(simulated) == 2
    assert_same(third, serial)


def test_more_runs_reuse_the_stored_blocks(serial, stored, tmp_path):
    tmp_path = Path(shutil.copytree(stored, tmp_path / "store"))
    more = study_from_dict({**STUDY, "run": {**STUDY["run"], "runs": 250}})
    result = run_study(more, out=tmp_path, progress=False)
    # One new block of 50 runs per point and strategy.
    assert result.simulated_blocks == 4 * 2 and result.loaded_blocks == N_BLOCKS
    assert all(r["runs"] == 250 for r in result.to_json()["results"])


def test_the_cli_prints_json_and_resumes(tmp_path, serial, stored, capsys):
    path = tmp_path / "study.toml"
    path.write_text(
        '[grid]\nrows = 4\ncols = 4\n[search]\nstrategy = ["epsilon_greedy", "saccadic"]\n'
        '[run]\nruns = 200\nblock_size = 50\nseed = 11\n'
        '[sweep]\n"model.p_present" = [0.3, 0.7]\n"search.agents" = [1, 2]\n')
    out = Path(shutil.copytree(stored, tmp_path / "out"))  # simulating it again proves nothing new
    assert main(["study", str(path), "--out", str(out), "--json", "--workers", "1"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(json.dumps(serial.to_json()))
    assert main(["study", str(path), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "model.p_present  search.agents  strategy" in captured.out
    assert f"resumed: {N_BLOCKS} block(s) loaded" in captured.err


def test_bad_arguments_are_refused(study):
    with pytest.raises(ValueError, match="workers must be >= 1"):
        run_study(study, workers=0)
    with pytest.raises(ValueError, match="not both"):
        run_study(study, workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ValueError, match="blocks_per_task must be >= 1"):
        run_study(study, blocks_per_task=0)
