"""Every JSON document the command line and the result store write is strict JSON: an undefined
number (the SD of one run, a rate over no runs) is ``null``, never ``NaN`` or ``Infinity``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rocsafe_dbn._json import dumps
from rocsafe_dbn.cli.main import main


def _refuse(constant: str) -> None:
    raise ValueError(f"not strict JSON: {constant}")


def strict_loads(text: str):
    """``json.loads`` that raises on ``NaN``, ``Infinity`` and ``-Infinity`` (Python reads them
    by default; a strict parser such as JavaScript's ``JSON.parse`` does not)."""
    return json.loads(text, parse_constant=_refuse)


def test_the_strict_parser_refuses_what_python_writes_by_default():
    with pytest.raises(ValueError, match="NaN"):
        strict_loads(json.dumps({"sd_ttd": math.nan}))
    with pytest.raises(ValueError, match="Infinity"):
        strict_loads(json.dumps([math.inf]))


def test_undefined_numbers_are_written_as_null():
    value = {"nan": math.nan, "inf": -math.inf, "numpy": [np.float64(math.inf), np.int64(3)],
             "array": np.array([1.5, np.nan]), "nested": ({"x": np.float32(0.25)},)}
    assert strict_loads(dumps(value)) == {"nan": None, "inf": None, "numpy": [None, 3],
                                          "array": [1.5, None], "nested": [{"x": 0.25}]}


def test_simulate_json_with_one_run_is_strict(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text('[grid]\nrows = 3\ncols = 3\n[search]\nstrategy = "saccadic"\n'
                      "[run]\nruns = 1\nblock_size = 1\n")
    out = tmp_path / "results"
    assert main(["simulate", str(config), "--json", "--out", str(out), "--no-plots"]) == 0
    report = strict_loads(capsys.readouterr().out)
    (summary,) = report["results"]
    # The sample SD of a single value is undefined (n - 1 = 0): null, not NaN.
    assert summary["runs"] == 1 and summary["sd_ttd"] is None
    assert isinstance(summary["mean_ttd"], float)
    written = list(out.rglob("*.json"))
    assert written  # the store's config.json
    for path in written:
        strict_loads(path.read_text())


def test_fit_json_is_strict(tmp_path, capsys):
    from rocsafe_dbn.learning import write_search_log
    from rocsafe_dbn.models import search_model

    search_model(2, 2, fpr=0.3, fnr=0.3).save(tmp_path / "m.json")
    write_search_log(tmp_path / "l.csv", [(0, 1, 0, 1), (0, 2, 1, 0), (1, 1, 3, 0)])
    assert main(["fit", str(tmp_path / "m.json"), str(tmp_path / "l.csv"), "--learn",
                 "SensorReading", "-o", str(tmp_path / "f.json"), "--json"]) == 0
    report = strict_loads(capsys.readouterr().out)
    assert report["sequences"] == 2
    strict_loads((tmp_path / "f.json").read_text())
