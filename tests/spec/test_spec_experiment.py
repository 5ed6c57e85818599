"""The experiment specification: the store's key unchanged, round trips, immutability, and
refusals that name the key before anything is written."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.spec import ExperimentSpec
from rocsafe_dbn.strategies import StrategyName

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"

# The default experiment (docs/concepts/simulation.md) as plain values, written out by hand.
DEFAULT_PLAIN = {
    "grid": {"rows": 10, "cols": 10},
    "world": {"motion": "static", "stay": 0.9, "connectivity": 4},
    "sensor": {"kind": "binary", "fpr": 0.2, "fnr": 0.15},
    "radiation": {"strength": 0.05, "background": 3e-5, "altitude_m": 10.0, "cell_size_m": 10.0,
                  "integration_s": 1.0, "counts_per_usv": 9000.0, "threshold": 3e-4},
    "model": {"fpr": 0.2, "fnr": 0.15, "calibrated": False, "prior": "uniform",
              "prior_variance": 3.0, "p_present": 0.5, "motion": "static", "stay": 0.9,
              "connectivity": 4, "filter": "auto", "particles": 1000},
    "sprt": {"alpha": 0.1, "beta": 0.15, "statistic": "posterior"},
    "search": {"strategy": ["random"], "epsilon": 0.2, "radius": 4.0, "look_cost": 1.0,
               "travel_cost": 0.1, "agents": 1, "targets": 1, "method": "sequential"},
    "agent": [],
    "comms": {"model": "perfect", "range": math.inf},
    "run": {"runs": 5000, "seed": 0, "block_size": 1000, "max_steps": 20000},
}


def fingerprint_of_the_dataclass_configuration(plain: dict) -> str:
    """The result store's key as the dataclass configuration computed it (before the spec),
    written out: runs and strategies left out, model files by content, the random streams'
    version (3) put in, SHA-256 of the sorted JSON, 12 hex digits."""
    data = copy.deepcopy(plain)
    del data["run"]["runs"]
    del data["search"]["strategy"]
    for section in ("world", "model"):
        if data[section].get("file"):
            data[section]["file"] = hashlib.sha256(Path(data[section]["file"]).read_bytes()).hexdigest()
    data["random_streams"] = 3
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:12]


def test_the_default_experiment_reads_as_written_out_and_keeps_its_store_key():
    spec = ExperimentSpec()
    assert spec.to_dict() == DEFAULT_PLAIN
    assert spec.fingerprint() == fingerprint_of_the_dataclass_configuration(DEFAULT_PLAIN)


# Store keys printed by the dataclass configuration (commit 119b801, before the spec) for the
# same configurations: a store written then is found now.
MIXED = {"grid": {"cells": [[0, 0], [0, 1], [2, 3]]},
         "search": {"strategy": ["sweep", "saccadic"], "radius": 4, "agents": 2, "targets": 2,
                    "max_targets": 3},
         "agent": [{"fpr": 0.1, "start": [0, 1]}, {}],
         "comms": {"model": "inverse_distance", "range": 3},
         "model": {"stay": 1, "p_present": 0.25}, "sensor": {"kind": "radiation"},
         "run": {"seed": 7}}


@pytest.mark.parametrize("load, key", [
    (lambda: ExperimentSpec(), "9c4d472b8ae3"),
    (lambda: ExperimentSpec.from_dict(MIXED), "6cbcfcb2f358"),
    (lambda: ExperimentSpec.load(EXPERIMENTS / "variants" / "battery_known.toml"), "82e3c0f2fce8"),
    (lambda: ExperimentSpec.load(EXPERIMENTS / "search" / "multi_agent" / "mixed_team.toml"),
     "b1e1f81201c9"),
])
def test_store_keys_are_those_of_the_dataclass_configuration(load, key):
    spec = load()
    assert spec.fingerprint() == key
    assert fingerprint_of_the_dataclass_configuration(spec.to_dict()) == key


def test_integers_given_for_numbers_are_numbers():
    # radius = 4 and stay = 1 in a file are 4.0 and 1.0: the key does not depend on how a number
    # was written.
    spec = ExperimentSpec.from_dict(MIXED)
    assert spec.search.radius == 4.0 and isinstance(spec.search.radius, float)
    assert spec.to_dict()["model"]["stay"] == 1.0 and isinstance(spec.to_dict()["model"]["stay"], float)


def test_the_spec_is_immutable_and_hashable():
    spec = ExperimentSpec.from_dict(MIXED)
    with pytest.raises(Exception):  # pydantic's frozen-instance error
        spec.run = spec.run  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.search.agents = 3  # type: ignore[misc]
    again = ExperimentSpec.from_dict(MIXED)
    assert spec == again and hash(spec) == hash(again) and len({spec, again}) == 1


def test_replace_run_and_with_strategies():
    spec = ExperimentSpec.from_dict(MIXED)
    fewer = spec.replace_run(runs=10, seed=8)
    assert (fewer.run.runs, fewer.run.seed, fewer.run.block_size) == (10, 8, 1000)
    assert fewer.search == spec.search and spec.run.runs == 5000
    with pytest.raises(ValueError, match=r"^run\.runs must be >= 1, got 0$"):
        spec.replace_run(runs=0)
    swept = spec.with_strategies(["random"])
    assert swept.search.strategy == (StrategyName.RANDOM,) and swept.agent == spec.agent
    with pytest.raises(ValueError, match="search.strategy = 'zigzag' is not allowed"):
        spec.with_strategies(["zigzag"])


@pytest.mark.parametrize("data, message", [
    ({"search": {"agents": 0}}, "search.agents must be >= 1, got 0"),
    ({"search": {"agentz": 2}}, "unknown key 'agentz' in [search]; allowed keys: strategy, "
     "epsilon, radius, look_cost, travel_cost, agents, targets, max_targets, method"),
    ({"run": {"seed": 1.5}}, "run.seed must be an integer, got 1.5"),
    ({"model": {"calibrated": 1}}, "model.calibrated must be true or false, got 1"),
    ({"grid": {"cells": [[0, 0], [0, 0]]}}, "grid.cells lists a cell twice"),
    ({"grid": {"cells": [[0, -1]]}}, "grid.cells must hold non-negative [row, col] pairs"),
    ({"grid": {"cells": []}}, "grid.cells must be a non-empty list of [row, col] integer pairs"),
    ({"search": {"strategy": ["sweep", "sweep"]}},
     "search.strategy lists 'sweep' twice; give each strategy once"),
    ({"search": {"look_cost": math.inf}}, "search.look_cost must be a positive finite number, got inf"),
    ({"radiation": {"altitude_m": 0}}, "radiation.altitude_m must be a positive finite number, got 0"),
    ({"model": {"prior": "gaussian"}, "search": {"targets": 0}},
     "model.prior = 'gaussian' is centred on the true target, but search.targets = 0"),
    ({"agent": [{"strategy": "spiral"}]}, "agent 1.strategy = 'spiral' is not allowed; allowed: "
     "'random', 'sweep'"),
    ({"model": {"file": 3}}, "model.file must be a path (a string), got 3"),
])
def test_refusals_name_the_key_and_what_is_allowed(data, message):
    with pytest.raises(ValueError) as error:
        ExperimentSpec.from_dict(data)
    assert message in str(error.value)
    assert "\n" not in str(error.value)  # one line, not pydantic's report


def test_the_first_refusal_is_an_unknown_section_then_a_type_then_a_range():
    with pytest.raises(ValueError, match=r"^unknown section \[serach\]"):
        ExperimentSpec.from_dict({"grid": {"rows": 0}, "sensor": {"fpr": "x"}, "serach": {}})
    with pytest.raises(ValueError, match=r"^sensor\.fpr must be a number, got 'x'$"):
        ExperimentSpec.from_dict({"grid": {"rows": 0}, "sensor": {"fpr": "x"}})


def test_relative_model_files_are_taken_from_the_configuration_folder(tmp_path, monkeypatch):
    spec = ExperimentSpec.load(EXPERIMENTS / "variants" / "battery_known.toml")
    assert spec.model.file == str((EXPERIMENTS / "variants" / "battery.json").resolve())
    monkeypatch.chdir(tmp_path)  # from_dict without a base: the working directory
    with pytest.raises(ValueError, match="model.file: no model file 'battery.json'"):
        ExperimentSpec.from_dict({"model": {"file": "battery.json"}})
    assert ExperimentSpec.from_dict(spec.to_dict()) == spec  # absolute once read


def test_a_contradictory_configuration_writes_nothing(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text("[model]\nfpr = 0.6\nfnr = 0.5\n")
    out = tmp_path / "store"
    assert main(["simulate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "model.fpr + model.fnr must be < 1" in err and str(path) in err
    assert not out.exists()


# -- round trips -------------------------------------------------------------------------------

unit = st.floats(0.0, 1.0)
inside = st.floats(0.01, 0.99)
small = st.floats(0.01, 0.45)  # two of them sum below 1
strategies = st.lists(st.sampled_from([s.value for s in StrategyName]), min_size=1, max_size=3,
                      unique=True)


@st.composite
def experiments(draw) -> dict:
    rows, cols = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    data: dict = {"grid": {"rows": rows, "cols": cols}}
    if draw(st.booleans()):
        cells = draw(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 5)), min_size=1,
                              max_size=8, unique=True))
        data["grid"] = {"cells": [list(c) for c in cells]}
    n = len(data["grid"]["cells"]) if "cells" in data["grid"] else rows * cols
    targets = draw(st.integers(0, min(n, 3)))
    data["sensor"] = {"kind": draw(st.sampled_from(["binary", "radiation"])), "fpr": draw(unit),
                      "fnr": draw(unit)}
    data["model"] = {"fpr": draw(small), "fnr": draw(small), "p_present": draw(inside),
                     "prior": draw(st.sampled_from(["uniform", "gaussian"] if targets else ["uniform"])),
                     "prior_variance": draw(st.floats(0.1, 10)), "calibrated": draw(st.booleans()),
                     "motion": draw(st.sampled_from(["static", "random_walk"])),
                     "stay": draw(unit), "connectivity": draw(st.sampled_from([4, 8])),
                     "filter": draw(st.sampled_from(["auto", "exact", "particle"])),
                     "particles": draw(st.integers(1, 5000))}
    data["world"] = {"motion": draw(st.sampled_from(["static", "random_walk"])), "stay": draw(unit)}
    data["sprt"] = {"alpha": draw(small), "beta": draw(small),
                    "statistic": draw(st.sampled_from(["posterior", "likelihood"]))}
    teams = draw(st.integers(0, 2))
    data["search"] = {"strategy": draw(strategies), "epsilon": draw(unit),
                      "radius": draw(st.floats(0.5, 10)), "agents": teams or draw(st.integers(1, 3)),
                      "targets": targets, "method": draw(st.sampled_from(["sequential", "occupancy"]))}
    if draw(st.booleans()):
        data["search"]["max_targets"] = draw(st.integers(1, 4))
    cell_list = data["grid"].get("cells") or [[r, c] for r in range(rows) for c in range(cols)]
    data["agent"] = [{"fpr": draw(small), "true_fnr": draw(unit),
                      "start": draw(st.sampled_from(cell_list))} for _ in range(teams)]
    data["comms"] = {"model": draw(st.sampled_from(["perfect", "inverse_distance"])),
                     "range": draw(st.one_of(st.just(math.inf), st.floats(0.5, 20)))}
    data["run"] = {"runs": draw(st.integers(1, 10_000)), "seed": draw(st.integers(0, 2**31)),
                   "block_size": draw(st.integers(1, 2000))}
    return data


def contains(outer, inner) -> bool:
    """Every key of ``inner`` is in ``outer`` with an equal value (lists item by item)."""
    if isinstance(inner, dict):
        return all(k in outer and contains(outer[k], v) for k, v in inner.items())
    if isinstance(inner, list):
        return len(outer) == len(inner) and all(contains(a, b) for a, b in zip(outer, inner))
    return outer == inner


@settings(max_examples=150, deadline=None)
@given(experiments())
def test_to_dict_and_from_dict_round_trip(data):
    spec = ExperimentSpec.from_dict(data)
    plain = spec.to_dict()
    assert contains(plain, data)  # every key given reads back as given
    again = ExperimentSpec.from_dict(plain)
    assert again == spec and hash(again) == hash(spec)
    assert again.fingerprint() == spec.fingerprint()
    assert json.loads(json.dumps(plain)) == plain  # JSON-ready (inf as Python's json writes it)


def test_a_moving_target_gets_the_kernels_stream_version_and_a_new_store_key():
    # The compiled kernel draws a moving target's steps in its own order, so a store written
    # by the batched exact path (streams version 3) must not be reused: the key is the written
    # -out algorithm with version 4 for a target moving by the [world] or [model] keys.
    for section in ("world", "model"):
        spec = ExperimentSpec.from_dict({section: {"motion": "random_walk"}})
        plain = spec.to_dict()
        assert spec.fingerprint() != fingerprint_of_the_dataclass_configuration(plain)
        data = copy.deepcopy(plain)
        del data["run"]["runs"]
        del data["search"]["strategy"]
        data["random_streams"] = 4
        text = json.dumps(data, sort_keys=True, default=str)
        assert spec.fingerprint() == hashlib.sha256(text.encode()).hexdigest()[:12]
