"""Tests of rocsafe_dbn.simulation.config: validation messages, the default experiment (docs/concepts/simulation.md) defaults, TOML files,
[[agent]] tables."""

from __future__ import annotations

import math

import pytest

from rocsafe_dbn.models import PriorShape
from rocsafe_dbn.simulation import (
    CommsModel,
    TargetMethod,
    config_from_dict,
    default_config,
    load_config,
)
from rocsafe_dbn.simulation.scenario import teams
from rocsafe_dbn.sprt import Statistic
from rocsafe_dbn.strategies import StrategyName


def test_defaults_are_the_table_of_spec_section_9():
    c = default_config()
    assert (c.grid.rows, c.grid.cols) == (10, 10)
    assert (c.sensor.fpr, c.sensor.fnr) == (0.2, 0.15)
    assert (c.model.fpr, c.model.fnr) == (0.2, 0.15)
    assert c.model.prior is PriorShape.UNIFORM
    assert c.model.prior_variance == 3.0  # Gaussian covariance 3 * I in cell units
    assert c.model.p_present == 0.5
    assert c.search.targets == 1 and c.search.target_limit == 1  # max_targets defaults to targets
    assert c.search.agents == 1 and c.n_agents == 1
    assert (c.sprt.alpha, c.sprt.beta, c.sprt.statistic) == (0.1, 0.15, Statistic.POSTERIOR)
    assert (c.search.epsilon, c.search.radius) == (0.2, 4.0)
    assert c.run.runs == 5000
    assert c.search.method is TargetMethod.SEQUENTIAL
    assert c.comms.model is CommsModel.PERFECT and math.isinf(c.comms.range)
    assert config_from_dict({}) == c


def test_max_targets_defaults_to_targets_and_can_be_set():
    assert config_from_dict({"search": {"targets": 3}}).search.target_limit == 3
    assert config_from_dict({"search": {"targets": 3, "max_targets": 2}}).search.target_limit == 2


@pytest.mark.parametrize("data, names", [
    ({"grdi": {}}, ["[grdi]", "allowed sections", "grid", "sensor", "agent", "comms"]),
    ({"grid": {"row": 3}}, ["'row'", "[grid]", "allowed keys", "rows", "cols"]),
    ({"sprt": {"alpah": 0.1}}, ["'alpah'", "[sprt]", "alpha", "beta", "statistic"]),
    ({"agent": [{"fpr": 0.1, "speed": 2}]}, ["'speed'", "[agent 1]", "strategy", "start"]),
])
def test_unknown_sections_and_keys_are_named_with_what_is_allowed(data, names):
    with pytest.raises(ValueError) as error:
        config_from_dict(data)
    for name in names:
        assert name in str(error.value)


@pytest.mark.parametrize("data, names", [
    ({"model": {"prior": "cauchy"}}, ["model.prior", "'cauchy'", "'uniform'", "'gaussian'"]),
    ({"sprt": {"statistic": "bayes"}}, ["sprt.statistic", "'posterior'", "'likelihood'"]),
    ({"search": {"strategy": "spiral"}}, ["search.strategy", "'spiral'", "'random'", "'saccadic'"]),
    ({"search": {"strategy": ["random", "zigzag"]}}, ["search.strategy", "'zigzag'", "'sweep'"]),
    ({"search": {"strategy": []}}, ["search.strategy", "non-empty list"]),
    ({"comms": {"model": "radio"}}, ["comms.model", "'perfect'", "'inverse_distance'"]),
    ({"search": {"method": "joint"}}, ["search.method", "'sequential'"]),
])
def test_bad_enum_values_name_the_key_and_the_allowed_values(data, names):
    with pytest.raises(ValueError) as error:
        config_from_dict(data)
    for name in names:
        assert name in str(error.value)


@pytest.mark.parametrize("data, names", [
    ({"grid": {"rows": 2.0}}, ["grid.rows", "integer"]),
    ({"grid": {"cols": "10"}}, ["grid.cols", "integer"]),
    ({"run": {"runs": True}}, ["run.runs", "integer"]),  # bool is an int in Python, not here
    ({"sensor": {"fpr": "0.2"}}, ["sensor.fpr", "number"]),
    ({"model": {"p_present": False}}, ["model.p_present", "number"]),
    ({"agent": [{"start": [1]}]}, ["agent 1.start", "[row, col]"]),
    ({"agent": [{"start": [1.0, 2.0]}]}, ["agent 1.start", "integers"]),
    ({"grid": 10}, ["[grid]", "table"]),
    ({"agent": {"fpr": 0.1}}, ["[[agent]]"]),
])
def test_wrong_types_name_the_key_and_the_type_expected(data, names):
    with pytest.raises(ValueError) as error:
        config_from_dict(data)
    for name in names:
        assert name in str(error.value)


@pytest.mark.parametrize("data, names", [
    ({"grid": {"rows": 0}}, ["grid.rows", ">= 1", "0"]),
    ({"sensor": {"fnr": 1.5}}, ["sensor.fnr", "[0, 1]", "1.5"]),
    ({"sensor": {"fpr": float("nan")}}, ["sensor.fpr", "[0, 1]"]),
    ({"model": {"fpr": 0.0}}, ["model.fpr", "strictly between 0 and 1"]),
    ({"model": {"fpr": 0.6, "fnr": 0.5}}, ["model.fpr + model.fnr", "< 1"]),
    ({"model": {"p_present": 1.0}}, ["model.p_present", "strictly between 0 and 1"]),
    ({"model": {"prior_variance": -3.0}}, ["model.prior_variance", "positive"]),
    ({"sprt": {"alpha": 0.0}}, ["sprt.alpha", "strictly between 0 and 1"]),
    ({"sprt": {"alpha": 0.6, "beta": 0.5}}, ["sprt.alpha + sprt.beta", "< 1"]),
    ({"search": {"epsilon": 1.2}}, ["search.epsilon", "[0, 1]"]),
    ({"search": {"radius": 0.0}}, ["search.radius", "positive"]),
    ({"search": {"agents": 0}}, ["search.agents", ">= 1"]),
    ({"search": {"targets": -1}}, ["search.targets", ">= 0"]),
    ({"grid": {"rows": 2, "cols": 2}, "search": {"targets": 5}}, ["search.targets", "4 cells"]),
    ({"search": {"targets": 2, "max_targets": 0}}, ["search.max_targets", ">= 1"]),
    ({"comms": {"range": -1.0}}, ["comms.range", "positive"]),
    ({"run": {"seed": -2}}, ["run.seed", "non-negative"]),
    ({"run": {"block_size": 0}}, ["run.block_size", ">= 1"]),
    ({"agent": [{"fnr": 1.0}]}, ["agent 1.fnr", "strictly between 0 and 1"]),
    ({"agent": [{}, {"true_fpr": -0.1}]}, ["agent 2.true_fpr", "[0, 1]"]),
    ({"grid": {"rows": 3, "cols": 3}, "agent": [{"start": [3, 0]}]}, ["agent 1.start", "outside"]),
    ({"search": {"agents": 3}, "agent": [{}, {}]}, ["search.agents = 3", "2 [[agent]] tables"]),
])
def test_bad_values_name_the_key_and_what_is_allowed(data, names):
    with pytest.raises(ValueError) as error:
        config_from_dict(data)
    for name in names:
        assert name in str(error.value)


def test_agent_tables_must_be_tables():
    """A TOML ``agent = [1, 2]`` is an array of numbers, not of tables: a ValueError naming it,
    not an AttributeError from deep inside the parser."""
    with pytest.raises(ValueError, match=r"agent 1.*table"):
        config_from_dict({"agent": [1, 2]})


def test_a_start_cell_is_a_pair_of_integers_not_booleans():
    with pytest.raises(ValueError, match=r"agent 1\.start"):
        config_from_dict({"agent": [{"start": [True, 0]}]})


def test_toml_file_round_trip(tmp_path):
    path = tmp_path / "experiment.toml"
    path.write_text(
        """
[grid]
rows = 4
cols = 5

[sensor]
fpr = 0.1
fnr = 0.05

[model]
fpr = 0.4
fnr = 0.4
prior = "gaussian"
p_present = 0.75

[sprt]
statistic = "likelihood"

[search]
strategy = ["random", "epsilon_greedy"]
epsilon = 0.3
targets = 2

[comms]
model = "inverse_distance"
range = 2.5

[run]
runs = 50
seed = 9
"""
    )
    c = load_config(path)
    assert (c.grid.rows, c.grid.cols) == (4, 5)
    assert (c.sensor.fpr, c.sensor.fnr) == (0.1, 0.05)
    assert (c.model.fpr, c.model.fnr, c.model.p_present) == (0.4, 0.4, 0.75)
    assert c.model.prior is PriorShape.GAUSSIAN
    assert c.sprt.statistic is Statistic.LIKELIHOOD and c.sprt.alpha == 0.1  # untouched default
    assert c.search.strategy == (StrategyName.RANDOM, StrategyName.EPSILON_GREEDY)
    assert c.search.epsilon == 0.3 and c.search.target_limit == 2
    assert c.comms.model is CommsModel.INVERSE_DISTANCE and c.comms.range == 2.5
    assert (c.run.runs, c.run.seed) == (50, 9)
    assert config_from_dict(c.to_dict()) == c  # the plain form reads back to the same config
    assert [t.label for t in teams(c)] == ["random", "epsilon_greedy"]


def test_toml_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid]\nrows = \n")
    with pytest.raises(ValueError, match=r"bad\.toml.*not valid TOML"):
        load_config(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("[grid]\nrows = 0\n")
    with pytest.raises(ValueError, match=r"wrong\.toml: grid\.rows must be >= 1"):
        load_config(wrong)
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        load_config(tmp_path / "missing.toml")


def test_agent_tables_make_one_heterogeneous_team(tmp_path):
    path = tmp_path / "team.toml"
    path.write_text(
        """
[grid]
rows = 5
cols = 5

[sensor]
fpr = 0.2
fnr = 0.15

[search]
strategy = "saccadic"

[[agent]]
strategy = "sweep"
fpr = 0.1
fnr = 0.1
start = [0, 0]

[[agent]]
true_fpr = 0.3
start = [4, 2]

[[agent]]
"""
    )
    c = load_config(path)
    assert c.n_agents == 3
    (team,) = teams(c)
    assert team.strategies == (StrategyName.SWEEP, StrategyName.SACCADIC, StrategyName.SACCADIC)
    assert team.label == "mixed(sweep+saccadic+saccadic)"
    # Unset values fall back to [model] (modelled) and [sensor] (true).
    assert [s.fpr for s in team.sensors] == [0.1, 0.2, 0.2]
    assert [s.fnr for s in team.sensors] == [0.1, 0.15, 0.15]
    assert [s.fpr for s in team.true_sensors] == [0.2, 0.3, 0.2]
    assert [s.fnr for s in team.true_sensors] == [0.15, 0.15, 0.15]
    # Start cells are flat row-major indices: (0, 0) -> 0, (4, 2) -> 4 * 5 + 2 = 22; -1 random.
    assert team.starts.tolist() == [0, 22, -1]


def test_the_fingerprint_ignores_runs_and_strategies_only():
    base = default_config()
    assert base.replace_run(runs=10).fingerprint() == base.fingerprint()
    assert base.with_strategies(["sweep"]).fingerprint() == base.fingerprint()
    assert base.replace_run(seed=1).fingerprint() != base.fingerprint()
    assert config_from_dict({"sensor": {"fpr": 0.3}}).fingerprint() != base.fingerprint()
