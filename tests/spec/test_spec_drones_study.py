"""The drone and study specifications: the loader convention (load, from_dict, to_dict), round
trips, and one schema for the drone file and the app's drone objects."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rocsafe_dbn.app.schemas import DroneBody
from rocsafe_dbn.spec import DroneFile, DroneSpec, DroneTable, ExperimentSpec, Study

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"

finite = st.floats(-1e6, 1e6)
drone_tables = st.fixed_dictionaries({}, optional={
    "speed_m_s": st.floats(0.01, 100),
    "sample_time_s": st.floats(0, 100),
    "flight_time_s": st.one_of(st.just(math.inf), st.floats(1, 1e5)),
    "initial_charge": st.floats(0, 1),
    "recharge_time_s": st.floats(0, 1e4),
    "depot": st.lists(finite, min_size=2, max_size=2),
})


@settings(max_examples=100, deadline=None)
@given(st.lists(drone_tables, min_size=1, max_size=4))
def test_drone_files_round_trip(tables):
    fleet = DroneFile.from_dict({"drone": tables})
    assert len(fleet.drones) == len(tables)
    for spec, depot, table in zip(fleet.drones, fleet.depots, tables):
        assert depot == (tuple(table["depot"]) if "depot" in table else None)
        for key, value in table.items():
            if key != "depot":
                assert getattr(spec, key) == value
    assert DroneFile.from_dict(fleet.to_dict()) == fleet


def test_the_shipped_drone_file_reads_as_written():
    fleet = DroneFile.load(EXPERIMENTS / "survey" / "drones.toml")
    # The file's three tables, read by eye: keys left out take the defaults (charge 1).
    assert [d.flight_time_s for d in fleet.drones] == [1200.0, 1200.0, 2400.0]
    assert [d.initial_charge for d in fleet.drones] == [1.0, 0.25, 1.0]
    assert [d.speed_m_s for d in fleet.drones] == [5.0, 5.0, 3.0]
    assert fleet.depots == (None, None, None)


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="drone file .*missing.toml does not exist"):
        DroneFile.load(tmp_path / "missing.toml")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe")
    with pytest.raises(ValueError, match=r"binary\.toml is not UTF-8 text \(byte 0xff"):
        DroneFile.load(binary)
    bad = tmp_path / "bad.toml"
    bad.write_text("[[drone]]\nspeed_m_s = 0\n")
    with pytest.raises(ValueError, match=r"bad\.toml: drone 0 \(\[\[drone\]\] table 1\): speed_m_s must be positive "
                                         r"and finite, got 0\.0"):
        DroneFile.load(bad)


def test_the_app_drone_object_is_the_drone_table():
    assert DroneBody is DroneTable and issubclass(DroneTable, DroneSpec)
    # JSON has no infinity: null is no battery limit.
    drone = DroneBody.model_validate({"flight_time_s": None, "depot": [53.2, -9.1]})
    assert drone.flight() == DroneSpec() and not drone.flight().has_battery_limit
    assert drone.depot == (53.2, -9.1)


def test_a_sorties_vertical_seconds():
    # 30 m up at 3 m/s is 10 s, down at 1.5 m/s 20 s: 30 s of the sortie's air time.
    drone = DroneSpec(altitude_m=30.0, climb_rate_m_s=3.0, descent_rate_m_s=1.5)
    assert drone.climb_s == pytest.approx(10.0)
    assert drone.descent_s == pytest.approx(20.0)
    assert drone.takeoff_landing_s == pytest.approx(30.0)
    assert DroneSpec(altitude_m=0.0).takeoff_landing_s == 0.0  # a ground robot: no vertical legs


def test_drone_specs_are_immutable_and_hashable():
    a, b = DroneSpec(speed_m_s=3), DroneSpec(speed_m_s=3.0)
    assert a == b and hash(a) == hash(b) and a.speed_m_s == 3.0
    with pytest.raises(Exception):  # pydantic's frozen-instance error
        a.speed_m_s = 4.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="drone initial_charge must be a fraction in"):
        DroneSpec(initial_charge=2)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.sampled_from([0.25, 0.5, 0.75]), min_size=1, max_size=3, unique=True),
       st.lists(st.integers(1, 3), min_size=1, max_size=3, unique=True),
       st.integers(2, 5))
def test_studies_round_trip(presence, agents, rows):
    data = {"grid": {"rows": rows, "cols": 3}, "run": {"runs": 20},
            "sweep": {"model.p_present": presence, "search.agents": agents}}
    study = Study.from_dict(data)
    assert study.to_dict() == data
    again = Study.from_dict(study.to_dict())
    assert again == study
    # Each point is the base with the point's values (last key fastest).
    expected = [(p, a) for p in presence for a in agents]
    assert [(pt.config.model.p_present, pt.config.search.agents) for pt in study.points] == expected
    assert study.points[0].config == ExperimentSpec.from_dict(
        {"grid": {"rows": rows, "cols": 3}, "run": {"runs": 20},
         "model": {"p_present": presence[0]}, "search": {"agents": agents[0]}})


def test_the_example_study_loads_with_the_spec_loader():
    study = Study.load(EXPERIMENTS / "studies" / "example.toml")
    assert study.keys == ("model.p_present", "search.agents") and len(study.points) == 9
