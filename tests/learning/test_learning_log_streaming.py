"""Logged searches are read in chunks (the file is never held whole), rows that do not fit the
header are refused naming the line, and the estimates are those of the reader before it streamed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.inference import ForwardSampler
from rocsafe_dbn.learning import em, fit_complete, fit_em, read_search_log, write_search_log
from rocsafe_dbn.learning.data import read_log_chunks
from rocsafe_dbn.models import grid_search_model, search_model
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.sensors import BinarySensor


def _rows(runs: int, steps: int, seed: int = 1):
    """The CLI fit test's logs: 3 x 3, fpr 0.2, fnr 0.15, written step by step (the runs
    interleaved, so no run is complete before the last step is read)."""
    truth = search_model(3, 3, fpr=0.2, fnr=0.15, p_present=0.8)
    rng = np.random.default_rng(seed)
    sampler = ForwardSampler(truth)
    state = sampler.initial(runs, rng)
    rows, targets = [], []
    for t in range(1, steps + 1):
        cells = rng.integers(9, size=runs)
        state = sampler.step(state, {"Action": cells}, rng)
        for r in range(runs):
            rows.append((r, t, int(cells[r]), int(state["SensorReading"][r])))
            targets.append(int(state["TargetLoc"][r]))
    return rows, targets


START = search_model(3, 3, fpr=0.3, fnr=0.3, p_present=0.8)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    rows, targets = _rows(40, 20)
    write_search_log(folder / "l.csv", rows)
    write_search_log(folder / "f.csv", [(*r, 0, t) for r, t in zip(rows, targets, strict=True)],
                     extra=("TargetLoc",))
    return folder


def test_the_estimates_are_those_of_the_reader_before_it_streamed(logs):
    # Pinned from the row-by-row reader of commit 06c0df3 on the same files (same values
    # to the last digit). The closed form is a ratio of counts: fpr 175/920, fnr 17/64.
    fitted = fit_em(START, read_search_log(logs / "l.csv", START, chunk_rows=37),
                    ["SensorReading"])
    sensor = fitted.model.transition_cpd("SensorReading")
    assert sensor.fpr == pytest.approx(0.19051390291663767, abs=1e-12)
    assert sensor.fnr == pytest.approx(0.2537976310425868, abs=1e-12)
    assert fitted.log_likelihoods[-1] == pytest.approx(-430.2749708113106, abs=1e-9)
    complete = fit_complete(START, read_search_log(logs / "f.csv", START, chunk_rows=5),
                            ["SensorReading"]).transition_cpd("SensorReading")
    assert complete.fpr == pytest.approx(175 / 920, abs=1e-15)
    assert complete.fnr == pytest.approx(17 / 64, abs=1e-15)


def test_the_chunk_size_does_not_change_the_trajectories(logs):
    whole = read_search_log(logs / "f.csv", START, chunk_rows=10**6)
    for chunk_rows in (1, 7, 800):
        again = read_search_log(logs / "f.csv", START, chunk_rows=chunk_rows)
        assert len(again) == len(whole) == 40
        for a, b in zip(again, whole, strict=True):
            assert a.values.keys() == b.values.keys()
            for name in a.values:
                np.testing.assert_array_equal(a.values[name], b.values[name])


@pytest.mark.parametrize("runs", [10, 100])
def test_the_reader_holds_one_chunk_of_rows_whatever_the_file(tmp_path, runs):
    """Memory of the reader: at most ``chunk_rows`` rows are parsed at once, and a chunk is
    handed on while the rest of the file is still unread (bytes_read grows chunk by chunk)."""
    rows, _ = _rows(runs, 20, seed=2)
    path = tmp_path / "l.csv"
    write_search_log(path, rows)
    size = path.stat().st_size
    chunks = list(read_log_chunks(path, START, chunk_rows=64))
    assert max(len(c) for c in chunks) == 64  # the same bound for a 10x larger file
    assert sum(len(c) for c in chunks) == len(rows)
    assert len(chunks) == math.ceil(len(rows) / 64)
    read = [c.bytes_read for c in chunks]
    assert read == sorted(read) and read[-1] == size
    assert read[0] < size / 3  # the first chunk came before the file was read


def test_a_reading_log_of_several_agents_and_an_extra_variable(tmp_path):
    """Two agents and a logged TargetLoc: each agent's action repeats its last cell (from its
    start) at the steps the other one moves; a reading is in its own agent's column."""
    model = grid_search_model(Grid.lattice(2, 2), [BinarySensor(0.2, 0.1)] * 2, starts=[0, 3])
    path = tmp_path / "two.csv"
    path.write_text("run,step,cell,reading,agent,TargetLoc\n"
                    "0,1,2,1,0,2\n"
                    "1,1,1,0,1,\n"
                    "0,2,1,0,1,2\n"
                    "\n"
                    "0,3,0,0,0,\n")
    for chunk_rows in (1, 2, 100):
        run0, run1 = read_search_log(path, model, chunk_rows=chunk_rows)
        # Derived by hand from the rows above (-1: not observed; slice 0 holds no action).
        assert run0.values["Action_1"].tolist() == [-1, 2, 2, 0]
        assert run0.values["Action_2"].tolist() == [-1, 3, 1, 1]
        assert run0.values["SensorReading_1"].tolist() == [-1, 1, -1, 0]
        assert run0.values["SensorReading_2"].tolist() == [-1, -1, 0, -1]
        assert run0.values["TargetLoc"].tolist() == [-1, 2, 2, -1]
        assert run1.values["Action_1"].tolist() == [-1, 0]
        assert run1.values["Action_2"].tolist() == [-1, 1]
        assert "TargetLoc" not in run1.values  # never observed in that run


@pytest.mark.parametrize("text, words", [
    ("run,step,cell,reading\n0,1,2,1\n0,2,3,0,7\n", ["line 3", "5 field(s)", "header names 4"]),
    ("run,step,cell,reading,agent\n0,1,2,1,0\n0,2,3,0\n", ["line 3", "4 field(s)", "names 5"]),
    ("run,step,cell,reading,agent\n0,1,2,1,0\n0,2,3,0,\n", ["line 3", "'agent' field is empty"]),
    ("run,step,cell,reading\n0,1,2,1\n0,2,x,1\n", ["line 3", "'x'"]),
    (f"run,step,cell,reading\n0,1,2,1\n0,2,1,{10**30}\n", ["line 3", "reading"]),
])
def test_rows_that_do_not_fit_the_header_are_refused_naming_the_line(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as caught:
        read_search_log(path, search_model(2, 2, fpr=0.2, fnr=0.15))
    for word in [str(path), *words]:
        assert word in str(caught.value), str(caught.value)


def test_fit_shows_its_progress_on_stderr_and_refuses_a_bad_row_in_one_line(logs, tmp_path,
                                                                             capsys):
    START.save(tmp_path / "m.json")
    assert main(["fit", str(tmp_path / "m.json"), str(logs / "l.csv"), "--learn",
                 "SensorReading", "-o", str(tmp_path / "out.json")]) == 0
    captured = capsys.readouterr()
    assert "reading l.csv" in captured.err and "reading l.csv" not in captured.out
    bad = tmp_path / "bad.csv"
    bad.write_text("run,step,cell,reading\n0,1,2,1,9\n")
    assert main(["fit", str(tmp_path / "m.json"), str(bad), "--learn", "SensorReading",
                 "-o", str(tmp_path / "x.json"), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip() == (f"rocsafe-dbn fit: error: {bad}, line 2: 5 field(s), but "
                                    "the header names 4 (run, step, cell, reading)")
    assert not (tmp_path / "x.json").exists()


def test_the_e_step_in_small_batches_gives_the_same_fit(logs, monkeypatch):
    trajectories = read_search_log(logs / "l.csv", START)
    whole = fit_em(START, trajectories, ["SensorReading"], max_iterations=5)
    # 40 sequences of 20 steps over 10 joint states: 100 entries per batch is 1 sequence.
    monkeypatch.setattr(em, "E_STEP_BATCH_ENTRIES", 100)
    batched = fit_em(START, trajectories, ["SensorReading"], max_iterations=5)
    assert batched.log_likelihoods == pytest.approx(whole.log_likelihoods, abs=1e-9)
    assert batched.model.transition_cpd("SensorReading").fpr == pytest.approx(
        whole.model.transition_cpd("SensorReading").fpr, abs=1e-12)
