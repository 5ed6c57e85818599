"""``rocsafe-dbn fit``: the command gives what the library gives, and refuses bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.inference import ForwardSampler
from rocsafe_dbn.learning import fit_complete, fit_em, read_search_log, write_search_log
from rocsafe_dbn.models import TwoTBN, search_model


@pytest.fixture()
def files(tmp_path):
    truth = search_model(3, 3, fpr=0.2, fnr=0.15, p_present=0.8)
    rng = np.random.default_rng(1)
    runs, steps = 40, 20
    sampler = ForwardSampler(truth)
    state = sampler.initial(runs, rng)
    rows, targets = [], []
    for t in range(1, steps + 1):
        cells = rng.integers(9, size=runs)
        state = sampler.step(state, {"Action": cells}, rng)
        for r in range(runs):
            rows.append((r, t, int(cells[r]), int(state["SensorReading"][r])))
            targets.append(int(state["TargetLoc"][r]))
    start = search_model(3, 3, fpr=0.3, fnr=0.3, p_present=0.8)
    model_path, log_path, full_path = tmp_path / "m.json", tmp_path / "l.csv", tmp_path / "f.csv"
    start.save(model_path)
    write_search_log(log_path, rows)
    write_search_log(full_path, [(*row, 0, target) for row, target in zip(rows, targets, strict=True)],
                     extra=("TargetLoc",))
    return start, model_path, log_path, full_path, tmp_path


def test_fit_with_the_target_hidden_is_em(files, capsys):
    start, model_path, log_path, _, tmp_path = files
    out = tmp_path / "fitted.json"
    code = main(["fit", str(model_path), str(log_path), "--learn", "SensorReading", "-o", str(out),
                 "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    expected = fit_em(start, read_search_log(log_path, start), ["SensorReading"])
    assert report["method"] == "em" and report["converged"]
    assert report["log_likelihoods"] == pytest.approx(list(expected.log_likelihoods), abs=1e-9)
    sensor = TwoTBN.load(out).transition_cpd("SensorReading")
    assert sensor.fpr == pytest.approx(expected.model.transition_cpd("SensorReading").fpr, abs=1e-12)
    assert report["learned"]["SensorReading"]["fnr"] == pytest.approx(sensor.fnr, abs=1e-12)


def test_fit_with_the_target_logged_is_the_closed_form(files, capsys):
    start, model_path, _, full_path, tmp_path = files
    out = tmp_path / "fitted.json"
    assert main(["fit", str(model_path), str(full_path), "--learn", "SensorReading",
                 "-o", str(out)]) == 0
    assert "complete data (closed form)" in capsys.readouterr().out
    expected = fit_complete(start, read_search_log(full_path, start), ["SensorReading"])
    assert TwoTBN.load(out).transition_cpd("SensorReading").fnr == pytest.approx(
        expected.transition_cpd("SensorReading").fnr, abs=1e-12)


def test_fit_refuses_bad_input(files, capsys):
    _, model_path, log_path, _, tmp_path = files
    out = str(tmp_path / "x.json")
    assert main(["fit", str(model_path), str(log_path), "--learn", "Nope", "-o", out]) == 2
    assert "no variable 'Nope'" in capsys.readouterr().err
    assert main(["fit", str(model_path), str(log_path), "--learn", "SensorReading", "-o", out,
                 "--max-iterations", "0"]) == 2
    assert "--max-iterations must be a positive integer, got 0" in capsys.readouterr().err


def test_simulate_logs_readings_that_fit_learns_from(tmp_path, capsys):
    """The simulator writes a logged search, and `fit` learns the true sensor from it.

    The log's structure is checked directly (steps 1..T per run, cells on the grid, binary
    readings); its content by what EM recovers: the world reads with fpr 0.2, fnr 0.15, the
    model file starts EM from 0.35 / 0.35, and 400 searches on 3 x 3 pin the rates to a few
    hundredths (the EM tests give the standard errors of such fits)."""
    import csv

    from rocsafe_dbn.cli.main import main
    from rocsafe_dbn.models import search_model

    config = tmp_path / "c.toml"
    config.write_text("[grid]\nrows = 3\ncols = 3\n[model]\np_present = 0.8\n"
                      '[search]\nstrategy = "saccadic"\n[run]\nruns = 20\nblock_size = 20\n')
    log = tmp_path / "log.csv"
    assert main(["simulate", str(config), "--no-store", "--json", "--log-readings", str(log),
                 "--log-runs", "400"]) == 0
    rows = list(csv.DictReader(log.open()))
    runs = {}
    for row in rows:
        runs.setdefault(int(row["run"]), []).append(int(row["step"]))
        assert 0 <= int(row["cell"]) < 9 and row["reading"] in ("0", "1")
    assert sorted(runs) == list(range(400))
    assert all(steps == list(range(1, len(steps) + 1)) for steps in runs.values())
    search_model(3, 3, 0.35, 0.35, p_present=0.8).save(tmp_path / "model.json")
    capsys.readouterr()
    assert main(["fit", str(tmp_path / "model.json"), str(log), "--learn", "SensorReading",
                 "-o", str(tmp_path / "fitted.json")]) == 0
    from rocsafe_dbn.models import TwoTBN

    fitted = TwoTBN.load(tmp_path / "fitted.json").transition_cpd("SensorReading")
    assert abs(fitted.fpr - 0.2) < 0.04 and abs(fitted.fnr - 0.15) < 0.06
