"""Study files: the Cartesian product of the sweep, its order, and the errors for bad files."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.simulation import config_from_dict
from rocsafe_dbn.simulation.config import SECTIONS, ModelConfig
from rocsafe_dbn.strategies import StrategyName
from rocsafe_dbn.study import load_study, study_from_dict

# The message lists what exists; read it from the configuration (it grows as sections are added).
ALL_SECTIONS = ", ".join(sorted(SECTIONS))
MODEL_KEYS = ", ".join(f.name for f in dataclasses.fields(ModelConfig))
BASE = {"grid": {"rows": 4, "cols": 4}, "run": {"runs": 200, "block_size": 50, "seed": 3}}


def study(sweep: dict, **base: dict):
    return study_from_dict({**BASE, **base, "sweep": sweep})


def test_points_are_the_cartesian_product_with_the_last_key_fastest():
    s = study({"model.p_present": [0.25, 0.5, 0.75], "search.agents": [1, 2]})
    assert s.keys == ("model.p_present", "search.agents")
    assert [tuple(p.values.values()) for p in s.points] == [
        (0.25, 1), (0.25, 2), (0.5, 1), (0.5, 2), (0.75, 1), (0.75, 2)]
    assert [p.index for p in s.points] == list(range(6))
    point = s.points[3]
    assert point.config.model.p_present == 0.5 and point.config.search.agents == 2
    # Everything not swept comes from the base.
    assert point.config.grid.rows == 4 and point.config.run.runs == 200
    assert point.config == config_from_dict({**BASE, "model": {"p_present": 0.5},
                                             "search": {"agents": 2}})


def test_sweep_overrides_the_base_and_keeps_its_other_keys():
    s = study({"model.fpr": [0.1, 0.3]}, model={"fpr": 0.2, "fnr": 0.05})
    assert [p.config.model.fpr for p in s.points] == [0.1, 0.3]
    assert all(p.config.model.fnr == 0.05 for p in s.points)
    assert s.base["model"] == {"fpr": 0.2, "fnr": 0.05}  # the base itself is not changed


def test_strategy_lists_and_enum_values_can_be_swept():
    s = study({"search.strategy": [["random"], ["sweep", "saccadic"]], "model.prior": ["uniform", "gaussian"]})
    assert len(s.points) == 4
    assert s.points[2].config.search.strategy == (StrategyName.SWEEP, StrategyName.SACCADIC)
    assert s.points[2].values == {"search.strategy": ["sweep", "saccadic"], "model.prior": "uniform"}


def test_toml_dotted_keys_and_quoted_keys_mean_the_same(tmp_path: Path):
    quoted = tmp_path / "quoted.toml"
    quoted.write_text('[grid]\nrows = 4\ncols = 4\n[sweep]\n"model.p_present" = [0.25, 0.5]\n'
                      '"search.agents" = [1, 3]\n')
    dotted = tmp_path / "dotted.toml"
    dotted.write_text('[grid]\nrows = 4\ncols = 4\n[sweep]\nmodel.p_present = [0.25, 0.5]\n'
                      'search.agents = [1, 3]\n')
    a, b = load_study(quoted), load_study(dotted)
    assert a.sweep == b.sweep == (("model.p_present", (0.25, 0.5)), ("search.agents", (1, 3)))
    assert [p.config for p in a.points] == [p.config for p in b.points]


def test_the_example_study_loads():
    s = load_study(Path(__file__).resolve().parents[2] / "experiments" / "studies" / "example.toml")
    assert s.keys == ("model.p_present", "search.agents")
    assert len(s.points) == 9


@pytest.mark.parametrize("sweep, message", [
    ({"model.p_presnt": [0.5]},
     f"[sweep] 'model.p_presnt': unknown key 'p_presnt' in [model]; keys of [model]: {MODEL_KEYS}"),
    ({"modle.p_present": [0.5]},
     f"[sweep] 'modle.p_present': unknown section [modle]; sections: {ALL_SECTIONS}"),
    ({"agents": [1, 2]}, "[sweep] 'agents' is not a configuration path 'section.key'"),
    ({"model.prior.shape": [1]}, "[sweep] 'model.prior.shape' is not a configuration path"),
    ({"agent.fpr": [0.1]}, "[sweep] 'agent.fpr': [[agent]] tables cannot be swept"),
    ({"model.p_present": []}, "[sweep] 'model.p_present' is an empty list; give at least one value"),
    ({"model.p_present": 0.5}, "[sweep] 'model.p_present' must be a list of values, got 0.5"),
    ({"search.agents": [1, 2, 1]}, "[sweep] 'search.agents' lists 1 twice"),
    ({}, "[sweep] is empty"),
    ({"search.agents": [1, "two"], "model.p_present": [0.5]},
     ("[sweep] point 2 of 2 (search.agents = 'two', model.p_present = 0.5): "
      "search.agents must be an integer, got 'two'")),
    ({"model.p_present": [0.5, 1.5]},
     ("[sweep] point 2 of 2 (model.p_present = 1.5): model.p_present must be strictly between "
      "0 and 1, got 1.5")),
    ({"search.strategy": ["random", "greedy"]},
     ("[sweep] point 2 of 2 (search.strategy = 'greedy'): search.strategy = 'greedy' is not "
      "allowed; allowed: 'random', 'sweep'")),
    # Valid keys, valid values, but an invalid combination: the point that breaks is named.
    ({"model.fpr": [0.3, 0.6], "model.fnr": [0.3, 0.5]},
     "[sweep] point 4 of 4 (model.fpr = 0.6, model.fnr = 0.5): model.fpr + model.fnr must be < 1"),
])
def test_bad_sweeps_are_refused_with_a_message_naming_the_problem(sweep, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        study(sweep)


def test_a_bad_base_is_refused_by_point():
    with pytest.raises(ValueError, match=re.escape(
            "[sweep] point 1 of 1 (model.p_present = 0.5): unknown section [grdi]")):
        study({"model.p_present": [0.5]}, grdi={"rows": 3})


def test_a_file_without_a_sweep_is_refused():
    with pytest.raises(ValueError, match=re.escape("a study needs a [sweep] table")):
        study_from_dict(BASE)
    with pytest.raises(ValueError, match=re.escape("[sweep] must be a table, got [1]")):
        study_from_dict({**BASE, "sweep": [1]})


def test_file_errors_name_the_file(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_study(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sweep\n")
    with pytest.raises(ValueError, match=re.escape(f"{bad}: not valid TOML")):
        load_study(bad)
    empty = tmp_path / "empty.toml"
    empty.write_text('[sweep]\n"search.agents" = []\n')
    with pytest.raises(ValueError, match=re.escape(f"{empty}: [sweep] 'search.agents' is an empty list")):
        load_study(empty)


def test_the_cli_prints_one_line_for_a_bad_study(tmp_path: Path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\n"search.agent" = [1, 2]\n')
    assert main(["study", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert err.startswith("rocsafe-dbn study: error: ")
    assert "unknown key 'agent' in [search]; keys of [search]: strategy, epsilon" in err
    assert not (tmp_path / "out").exists()


def test_the_cli_refuses_workers_with_a_scheduler(tmp_path: Path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["study", "x.toml", "--workers", "2", "--scheduler", "tcp://localhost:8786"])
    assert exit_info.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
