"""A logged search is held as narrow columns (a few bytes a reading), read in one pass when its
runs come in order and sorted otherwise, with the same trajectories and fits either way."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from rocsafe_dbn.learning import (
    Trajectory,
    TrajectoryTable,
    data,
    fit_em,
    read_search_log,
    write_search_log,
)
from rocsafe_dbn.models import search_model

MODEL = search_model(3, 3, fpr=0.3, fnr=0.3, p_present=0.8)


def _runs(runs: int, steps: int, seed: int = 3) -> list[tuple[int, int, int, int]]:
    """Rows ``(run, step, cell, reading)``: random cells and readings, runs of varying length."""
    rng = np.random.default_rng(seed)
    rows = []
    for r in range(runs):
        for t in range(1, steps + r % 3 + 1):
            rows.append((r, t, int(rng.integers(9)), int(rng.integers(2))))
    return rows


def _direct(rows) -> list[Trajectory]:
    """The trajectories written out from the rows by hand: slice 0 holds no action or reading,
    and the one agent's action at step t is the cell of row t."""
    by_run: dict[int, list] = {}
    for run, step, cell, reading in rows:
        by_run.setdefault(run, []).append((step, cell, reading))
    out = []
    for run in sorted(by_run):
        steps = sorted(by_run[run])
        out.append(Trajectory({"Action": [-1] + [c for _, c, _ in steps],
                               "SensorReading": [-1] + [v for _, _, v in steps]}))
    return out


@pytest.mark.parametrize("order", ["by run", "steps shuffled within runs", "interleaved"])
@pytest.mark.parametrize("chunk_rows", [1, 7, 10_000])
def test_the_table_holds_the_trajectories_of_the_rows(tmp_path, order, chunk_rows):
    rows = _runs(12, 5)
    rng = np.random.default_rng(0)
    if order == "steps shuffled within runs":  # the run column never falls: one pass
        rows = sorted(rows, key=lambda row: (row[0], rng.random()))
    elif order == "interleaved":  # the run column falls: the reader sorts
        rows = sorted(rows, key=lambda row: (row[1], row[0]))
    write_search_log(tmp_path / "l.csv", rows)
    table = read_search_log(tmp_path / "l.csv", MODEL, chunk_rows=chunk_rows)
    assert isinstance(table, TrajectoryTable)
    expected = _direct(rows)
    assert len(table) == len(expected) == 12
    assert table.steps.tolist() == [t.steps for t in expected]
    for got, want in zip(table, expected, strict=True):
        assert set(got.values) == set(want.values)
        for name in want.values:
            np.testing.assert_array_equal(got.values[name], want.values[name])
    assert table[-1].steps == expected[-1].steps and len(table[2:5]) == 3
    again = TrajectoryTable.from_trajectories(expected, MODEL.cardinalities)
    assert again.nbytes == table.nbytes and again.steps.tolist() == table.steps.tolist()
    np.testing.assert_array_equal(again[5].values["Action"], expected[5].values["Action"])
    with pytest.raises(IndexError):
        table[12]


def test_fits_from_the_table_equal_fits_from_a_list(tmp_path):
    rows = _runs(30, 8)
    write_search_log(tmp_path / "l.csv", rows)
    table = read_search_log(tmp_path / "l.csv", MODEL, chunk_rows=16)
    listed = _direct(rows)
    a = fit_em(MODEL, table, ["SensorReading"], max_iterations=4)
    b = fit_em(MODEL, listed, ["SensorReading"], max_iterations=4)
    assert a.log_likelihoods == b.log_likelihoods
    assert a.model.transition_cpd("SensorReading").fpr == b.model.transition_cpd("SensorReading").fpr


def test_a_bad_run_is_refused_in_a_file_in_run_order_but_not_before_the_file_is_known(tmp_path):
    # Step 2 of run 0 comes first: a one-pass reader must not refuse run 0 when run 1
    # begins, since the file's run column falls later (run 0's step 1 is still to come).
    path = tmp_path / "late.csv"
    path.write_text("run,step,cell,reading\n0,2,1,0\n1,1,2,1\n0,1,3,1\n")
    run0, run1 = read_search_log(path, MODEL, chunk_rows=1)
    assert run0.values["Action"].tolist() == [-1, 3, 1]  # by hand from the rows
    assert run1.values["Action"].tolist() == [-1, 2]
    bad = tmp_path / "bad.csv"
    bad.write_text("run,step,cell,reading\n0,1,1,0\n0,3,1,0\n1,1,2,1\n")
    with pytest.raises(ValueError, match=r"run 0: steps must be 1..T"):
        read_search_log(bad, MODEL, chunk_rows=1)


def _peak_bytes(path, chunk_rows):
    tracemalloc.start()
    table = read_search_log(path, MODEL, chunk_rows=chunk_rows)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak, table


def test_memory_grows_by_a_few_bytes_a_reading(tmp_path, monkeypatch):
    """The table: Action (19 states) and SensorReading in one byte each per slice (readings +
    runs slices), plus 8 bytes of offset per run. Reading: the peak traced allocation grows
    from 6,000 to 24,000 readings by at most 8 bytes per extra reading (a list of int64
    trajectories costs 16 bytes a reading in its arrays alone, plus ~200 per run). The
    builder's per-run pieces are merged every 2,000 slices here, so the test sees the growth
    that a large file sees (its default merges every 2**20 slices, a fixed cost)."""
    monkeypatch.setattr(data._TableBuilder, "BLOCK_SLICES", 2000)
    sizes = {}
    for runs in (300, 1200):
        rows = [(r, t, (r + t) % 9, (r * t) % 2) for r in range(runs) for t in range(1, 21)]
        write_search_log(tmp_path / f"{runs}.csv", rows)
        peak, table = _peak_bytes(tmp_path / f"{runs}.csv", chunk_rows=500)
        assert table.nbytes == 2 * (20 + 1) * runs + 8 * (runs + 1)
        sizes[len(rows)] = peak
    (small, p_small), (large, p_large) = sorted(sizes.items())
    growth = (p_large - p_small) / (large - small)
    assert growth <= 8, growth
