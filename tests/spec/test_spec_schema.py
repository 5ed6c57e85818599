"""The JSON Schema of each kind of input file: the shipped files validate against it (with the
``jsonschema`` package, as an editor would), it refuses what the loaders refuse, the command
prints it, and the app's OpenAPI document describes the search body with it."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.spec import DroneFile, ExperimentSpec, Study, json_schema

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
TOML_FILES = sorted(EXPERIMENTS.rglob("*.toml"))


def kind_of(data: dict) -> str:
    """A drone file holds [[drone]] tables only (a search configuration may hold them beside
    its sections), a study a [sweep]; the rest are configurations."""
    if set(data) == {"drone"}:
        return "drones"
    return "study" if "sweep" in data else "simulate"


def validator(kind: str) -> jsonschema.protocols.Validator:
    schema = json_schema(kind)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)  # a well-formed schema of its declared dialect
    return cls(schema)


def test_the_shipped_files_cover_every_kind():
    kinds = {kind_of(tomllib.loads(path.read_text())) for path in TOML_FILES}
    assert kinds == {"simulate", "study", "drones"}, kinds


@pytest.mark.parametrize("path", TOML_FILES, ids=lambda p: str(p.relative_to(EXPERIMENTS)))
def test_every_shipped_file_validates_against_its_schema_and_loads(path):
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    kind = kind_of(data)
    errors = [e.message for e in validator(kind).iter_errors(data)]
    assert errors == [], errors
    # The loader agrees (and checks what a schema cannot: files, contradictions).
    {"simulate": ExperimentSpec.load, "study": Study.load, "drones": DroneFile.load}[kind](path)


@pytest.mark.parametrize("kind, document, words", [
    ("simulate", {"search": {"agentz": 2}}, "agentz"),
    ("simulate", {"serach": {}}, "serach"),
    ("simulate", {"search": {"agents": 0}}, "minimum"),
    ("simulate", {"sensor": {"fpr": 1.5}}, "maximum"),
    ("simulate", {"model": {"fpr": 0.0}}, "exclusiveMinimum"),
    ("simulate", {"model": {"prior": "cauchy"}}, "cauchy"),
    ("simulate", {"search": {"strategy": ["random", "zigzag"]}}, "zigzag"),
    ("simulate", {"grid": {"rows": "10"}}, "'10'"),
    ("simulate", {"world": {"connectivity": 6}}, "6"),
    ("simulate", {"agent": [{"start": [1]}]}, "[1]"),
    ("study", {"grid": {"rows": 4}}, "sweep"),
    ("study", {"sweep": {"model.p_present": []}}, "[]"),
    ("study", {"sweep": {}, "grid": {"rowz": 4}}, "rowz"),
    ("drones", {"drone": [{"speed_m_s": -1.0}]}, "exclusiveMinimum"),
    ("drones", {"drone": [{"initial_charge": 1.5}]}, "maximum"),
    ("drones", {"drone": [{"colour": "red"}]}, "colour"),
    ("drones", {"drone": []}, "[]"),
    ("drones", {"speed_m_s": 1.0, "drone": [{}]}, "speed_m_s"),
])
def test_the_schema_refuses_what_the_loader_refuses(kind, document, words):
    errors = list(validator(kind).iter_errors(document))
    assert errors, document
    assert any(words in e.message or words in str(e.schema) for e in errors), [e.message for e in errors]
    load = {"simulate": ExperimentSpec.from_dict, "study": Study.from_dict,
            "drones": DroneFile.from_dict}[kind]
    with pytest.raises(ValueError):
        load(document)


def test_a_valid_document_of_every_kind_passes():
    validator("simulate").validate({"search": {"strategy": "saccadic", "agents": 3},
                                    "comms": {"range": float("inf")}, "agent": [{"start": [0, 1]}]})
    validator("study").validate({"grid": {"rows": 4}, "sweep": {"model.p_present": [0.25, 0.5],
                                                                "search": {"agents": [1, 2]}}})
    validator("drones").validate({"drone": [{"flight_time_s": float("inf"), "depot": [53.2, -9.1]},
                                            {"flight_time_s": None}]})


@pytest.mark.parametrize("kind", ["simulate", "study", "drones"])
def test_the_command_prints_the_schema(kind, capsys):
    assert main(["schema", kind]) == 0
    printed = json.loads(capsys.readouterr().out)  # strict JSON: no Infinity
    assert printed == json_schema(kind)
    assert printed["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_the_command_refuses_an_unknown_kind(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["schema", "plan"])
    assert exit_info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_the_schema_states_each_key_once_with_its_default_and_range():
    search = json_schema("simulate")["$defs"]["SearchConfig"]["properties"]
    # From the defaults of the default experiment (docs/concepts/simulation.md): 1 agent,
    # epsilon 0.2 in [0, 1].
    assert search["agents"] == {"default": 1, "minimum": 1, "title": "Agents", "type": "integer",
                                "description": "Agents in the team."}
    assert (search["epsilon"]["minimum"], search["epsilon"]["maximum"]) == (0, 1)
    comms = json_schema("simulate")["$defs"]["CommsConfig"]["properties"]
    assert comms["range"]["default"] == "inf"  # JSON has no infinity; TOML writes inf


def test_the_openapi_document_describes_the_search_body_with_the_experiment_schema():
    from rocsafe_dbn.app import create_app

    document = create_app().openapi()
    schemas = document["components"]["schemas"]
    body = schemas["SearchBody"]["properties"]["config"]
    assert body["$ref"] == "#/components/schemas/ExperimentSpec"
    experiment = schemas["ExperimentSpec"]
    # The same sections and, section by section, the same keys as `rocsafe-dbn schema simulate`.
    reference = json_schema("simulate")
    assert experiment["properties"].keys() == reference["properties"].keys()
    for name in ("SearchConfig", "ModelConfig", "AgentConfig", "RunConfig"):
        assert schemas[name]["properties"].keys() == reference["$defs"][name]["properties"].keys()
        assert schemas[name]["additionalProperties"] is False
    # A plan's drone objects are the drone file's tables.
    drones = json.dumps(schemas["PlanBody"]["properties"]["drones"])
    assert "#/components/schemas/DroneTable" in drones
    assert (schemas["DroneTable"]["properties"].keys()
            == json_schema("drones")["$defs"]["DroneTable"]["properties"].keys())
