"""Model files are checked against the model's own structure before use: every refusal is a
ValueError naming the JSON path of the bad value, never a traceback from deep inside.

The files are those a careless hand or a broken script writes: a layout for another grid, a
variable given as a string, a table of the wrong shape, a sensor no agent can search with.
"""

from __future__ import annotations

import copy
import json
import re

import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.models import TwoTBN, search_model, world_model
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.sensors import SensorRates

# search_model(6, 6): variables TargetLoc, AgentLoc, SearchStatus, Action, SensorReading;
# initial CPDs of TargetLoc, AgentLoc, SearchStatus (tabular); transition CPDs static
# TargetLoc, switch AgentLoc, switch SearchStatus, binary_sensor SensorReading (index 3).
SENSOR = 3


@pytest.fixture(scope="module")
def good() -> dict:
    return search_model(6, 6, fpr=0.2, fnr=0.15).to_dict()


def _refused(data, *words: str) -> str:
    with pytest.raises(ValueError) as caught:
        TwoTBN.from_dict(data)
    message = str(caught.value)
    for word in words:
        assert word in message, message
    assert "\n" not in message
    return message


def test_the_good_file_loads(good):
    assert TwoTBN.from_dict(good).layout.grid.n_cells == 36


@pytest.mark.parametrize("rows", [8, 5])  # 48 and 30 cells for a 36-cell model
def test_a_layout_for_another_grid_is_refused_naming_both_sizes(good, rows):
    data = copy.deepcopy(good)
    data["layout"]["cells"] = Grid.lattice(rows, 6).coordinates.astype(int).tolist()
    _refused(data, "layout.cells", f"{rows * 6} cells", "'AgentLoc' has 36 states")


def test_layout_cells_of_the_wrong_shape_are_named(good):
    data = copy.deepcopy(good)
    data["layout"]["cells"][4] = [1, 2, 3]
    _refused(data, "layout.cells[4]")
    data["layout"]["cells"][4] = [0, 0]  # cell (0, 0) twice
    _refused(data, "layout.cells", "listed twice")


def test_a_layout_naming_a_variable_of_the_wrong_role(good):
    data = copy.deepcopy(good)
    data["layout"]["readings"] = ["AgentLoc"]
    _refused(data, "layout.readings[0]", "'AgentLoc'", "evidence")


@pytest.mark.parametrize("top", [None, [], [1, 2], 3, "model"])
def test_a_top_level_that_is_not_an_object(top):
    _refused(top, "one JSON object")


def test_a_variable_given_as_a_string(good):
    data = copy.deepcopy(good)
    data["variables"][2] = "SearchStatus"
    _refused(data, "variables[2]", "dictionary")


def test_no_variables(good):
    data = copy.deepcopy(good)
    del data["variables"]
    _refused(data, "variables", "field required")


def test_states_given_as_a_number(good):
    data = copy.deepcopy(good)
    data["variables"][2]["states"] = 37
    _refused(data, "variables[2].states", "37")


def test_a_table_of_the_wrong_shape(good):
    data = copy.deepcopy(good)
    values = data["initial"][0]["values"]  # 37 target states: 36 cells and absent
    data["initial"][0]["values"] = values[:-2] + [values[-2] + values[-1]]  # 36, summing to 1
    _refused(data, "initial[0]", "shape (36,)", "(37,)")


def test_a_column_not_summing_to_one_within_1e_9(good):
    data = copy.deepcopy(good)
    data["initial"][0]["values"][0] += 2e-9
    _refused(data, "initial[0]", "sums to")
    data["initial"][0]["values"][0] -= 1.5e-9  # 5e-10 off: inside the tolerance
    TwoTBN.from_dict(data)


def test_a_probability_given_as_a_string_is_named_by_position(good):
    data = copy.deepcopy(good)
    data["initial"][0]["values"][5] = "0.01"
    _refused(data, "initial[0].values[5]", "number", "'0.01'")


@pytest.mark.parametrize("fpr, fnr, where", [
    (0.5, 0.5, "fpr + transition[3].fnr"),  # uninformative: a reading says nothing
    (0.6, 0.7, "fpr + transition[3].fnr"),  # inverted
    (0.0, 0.15, "transition[3].fpr"),  # outside (0, 1): the fast path works in log space
    (0.2, 1.0, "transition[3].fnr"),
    (-0.1, 0.15, "transition[3].fpr"),
    (0.2, 1.5, "transition[3].fnr"),
])
def test_an_agents_sensor_is_checked_as_the_model_keys_check_it(good, fpr, fnr, where):
    data = copy.deepcopy(good)
    data["transition"][SENSOR].update(fpr=fpr, fnr=fnr)
    _refused(data, where)


def test_a_worlds_detector_may_be_any_pair_of_probabilities(tmp_path):
    # [sensor] fpr/fnr take any value in [0, 1]: a world may read with a broken detector.
    path = tmp_path / "world.json"
    world_model(Grid.lattice(2, 2), [SensorRates(0.5, 0.5)]).save(path)
    assert TwoTBN.load(path, world=True).transition_cpd("SensorReading").fpr == 0.5
    with pytest.raises(ValueError, match=re.escape("world.json: transition[")):
        TwoTBN.load(path)  # as an agent's model it is refused


def test_load_names_the_file_and_the_path(tmp_path, good):
    data = copy.deepcopy(good)
    data["variables"][2]["states"] = 37
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"bad\.json: variables\[2\]\.states"):
        TwoTBN.load(path)
    path.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(ValueError, match=r"bad\.json: its JSON is nested too deeply"):
        TwoTBN.load(path)


@pytest.mark.parametrize("change, words", [
    (lambda d: d["layout"].update(cells=Grid.lattice(8, 6).coordinates.astype(int).tolist()),
     ["layout.cells", "48 cells", "36 states"]),
    (lambda d: d["variables"].__setitem__(2, "SearchStatus"), ["variables[2]"]),
    (lambda d: d["transition"][SENSOR].update(fpr=0.5, fnr=0.5), ["transition[3].fpr"]),
    (lambda d: d.clear(), ["not a rocsafe-dbn model file"]),
])
def test_simulate_refuses_a_bad_model_file_in_one_line(tmp_path, good, capsys, change, words):
    data = copy.deepcopy(good)
    change(data)
    (tmp_path / "agent.json").write_text(json.dumps(data))
    config = tmp_path / "c.toml"
    config.write_text('[model]\nfile = "agent.json"\n[search]\nstrategy = "saccadic"\n'
                      "[run]\nruns = 4\n")
    assert main(["simulate", str(config), "--no-store", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err
    for word in ["model.file", *words]:
        assert word in lines[0], lines[0]
