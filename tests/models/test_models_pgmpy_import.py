"""``TwoTBN.from_pgmpy``: the inverse of ``to_pgmpy``, round-trip tested.

An exported model comes back with the same distribution: its dense tables equal the original's
(parents matched by name), the exact filter gives the same beliefs and evidence on random
sequences, and a second round trip changes nothing.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import brute_force_filter, random_model, random_sequence

from rocsafe_dbn.inference import ExactFilter
from rocsafe_dbn.models import RandomWalk, Role, TwoTBN, search_model
from rocsafe_dbn.models.variables import split_reference


def roles_of(model: TwoTBN) -> dict[str, Role]:
    return {v.name: v.role for v in model.variables if v.role is not Role.HIDDEN}


def aligned_table(model: TwoTBN, cpd, order):
    """``cpd``'s dense table with its parent axes in the order ``order`` (missing: broadcast)."""
    cards = model.cardinalities
    table = cpd.table({cpd.variable: cards[cpd.variable],
                       **{p: cards[split_reference(p)[0]] for p in cpd.parents}})
    for parent in order:
        if parent not in cpd.parents:
            table = table[..., None]
    present = [*cpd.parents, *(p for p in order if p not in cpd.parents)]
    table = np.transpose(table, [0, *(1 + present.index(p) for p in order)])
    return np.broadcast_to(table, (cards[cpd.variable], *(cards[split_reference(p)[0]] for p in order)))


def assert_same_tables(a: TwoTBN, b: TwoTBN) -> None:
    for network in ("initial", "transition"):
        for cpd in getattr(a, network):
            other = (b.initial_cpd if network == "initial" else b.transition_cpd)(cpd.variable)
            order = sorted(set(cpd.parents) | set(other.parents))
            np.testing.assert_allclose(aligned_table(a, cpd, order), aligned_table(b, other, order),
                                       atol=1e-12, err_msg=f"{network} {cpd.variable}")


@pytest.mark.parametrize("seed", range(6))
def test_random_models_round_trip(seed):
    rng = np.random.default_rng(seed)
    model = random_model(rng, deterministic=seed % 2 == 1, structured=seed % 3 == 2)
    back = TwoTBN.from_pgmpy(model.to_pgmpy(), roles=roles_of(model))
    assert [v.name for v in back.variables] == [v.name for v in model.variables]
    assert [v.states for v in back.variables] == [v.states for v in model.variables]
    assert_same_tables(model, back)
    controls, evidence = random_sequence(rng, model, 5, p_unobserved=0.2)
    original, imported = ExactFilter(model), ExactFilter(back)
    for u, e in zip(controls, evidence, strict=True):
        assert imported.step(u, e) == pytest.approx(original.step(u, e), abs=1e-10)
    if seed == 0:  # and the brute-force reference on a short prefix
        reference = brute_force_filter(back, controls[:2], evidence[:2])
        check = ExactFilter(model)
        for u, e in zip(controls[:2], evidence[:2], strict=True):
            check.step(u, e)
        assert check.log_evidence == pytest.approx(reference.log_evidence[-1], abs=1e-10)
    again = TwoTBN.from_pgmpy(back.to_pgmpy(), roles=roles_of(model))
    assert_same_tables(back, again)


def test_search_model_round_trip_filters_the_same():
    model = search_model(2, 3, fpr=0.2, fnr=0.15, motion=RandomWalk(0.7))
    back = TwoTBN.from_pgmpy(model.to_pgmpy(), roles=roles_of(model), hypothesis=model.hypothesis,
                             layout=model.layout)
    # The import keeps every CPD's own parents (union intra-slice edges are constant, dropped).
    assert back.transition_cpd("SensorReading").parents == ("AgentLoc", "TargetLoc")
    assert back.transition_cpd("TargetLoc").parents == ("TargetLoc[t-1]",)
    a, b = ExactFilter(model), ExactFilter(back)
    rng = np.random.default_rng(0)
    for _ in range(12):
        # Imported, AgentLoc is a 0/1 table (tracked, not known): step with the raw controls.
        cell, reading = int(rng.integers(6)), int(rng.integers(2))
        expected = a.update(cell, reading)
        assert b.step({"Action": cell}, {"SensorReading": reading}) == pytest.approx(expected,
                                                                                      abs=1e-12)
    np.testing.assert_allclose(b.belief, a.belief, atol=1e-12)
    assert b.p_present == pytest.approx(a.p_present, abs=1e-12)


def test_bad_roles_are_named():
    model = search_model(1, 2, fpr=0.2, fnr=0.15)
    with pytest.raises(ValueError, match="roles name 'Nope'"):
        TwoTBN.from_pgmpy(model.to_pgmpy(), roles={"Nope": Role.CONTROL})
    with pytest.raises(ValueError, match="'banana' is not a valid Role"):
        TwoTBN.from_pgmpy(model.to_pgmpy(), roles={"Action": "banana"})


# ---- imported models are first-class: structured CPDs restored, searchable ---------------------


def round_trip(model: TwoTBN) -> TwoTBN:
    return TwoTBN.from_pgmpy(model.to_pgmpy(), roles=roles_of(model), hypothesis=model.hypothesis,
                             layout=model.layout, name=model.name)


@pytest.mark.parametrize("motion", [None, RandomWalk(0.7)], ids=["static", "moving"])
def test_a_round_tripped_search_model_gets_its_structured_cpds_back(motion):
    from rocsafe_dbn.models import BinarySensorCPD, StaticCPD, SwitchCPD, TransitionCPD

    model = search_model(2, 3, fpr=0.2, fnr=0.15, motion=motion)
    back = round_trip(model)
    kinds = {c.variable: type(c) for c in back.transition}
    assert kinds == {"TargetLoc": StaticCPD if motion is None else TransitionCPD,
                     "AgentLoc": SwitchCPD, "SearchStatus": SwitchCPD,
                     "SensorReading": BinarySensorCPD}
    sensor = back.transition_cpd("SensorReading")
    # The rates come back as written (0.15, not 1 - 0.85 = 0.15000000000000002).
    assert (sensor.fpr, sensor.fnr, sensor.match) == (0.2, 0.15, tuple(range(6)))
    # AgentLoc's rule is the original's (the one the compiled kernels recognise).
    assert back.transition_cpd("AgentLoc").parameters() == model.transition_cpd("AgentLoc").parameters()
    assert_same_tables(model, back)


def test_a_round_tripped_search_model_is_searchable():
    from rocsafe_dbn.inference import BatchExactFilter, FilterKind, StaticTargetFilter, filter_kind

    static = search_model(2, 3, fpr=0.2, fnr=0.15)
    back = round_trip(static)
    assert filter_kind(back) is FilterKind.STATIC_TARGET
    for original, imported in ((ExactFilter(static), ExactFilter(back)),
                               (StaticTargetFilter(static), StaticTargetFilter(back))):
        for cell, reading in [(1, 1), (4, 0), (1, 1)]:
            assert imported.update(cell, reading) == pytest.approx(original.update(cell, reading),
                                                                   abs=1e-12)
        assert imported.known["AgentLoc"] == 1
        np.testing.assert_allclose(imported.belief, original.belief, atol=1e-12)
    moving = search_model(2, 3, fpr=0.2, fnr=0.15, motion=RandomWalk(0.7))
    a, b = BatchExactFilter(moving, 2), BatchExactFilter(round_trip(moving), 2)
    for cells, readings in [([1, 2], [1, 0]), ([4, 4], [0, 1])]:
        np.testing.assert_allclose(b.step([0, 1], {"Action": cells}, {"SensorReading": readings}),
                                   a.step([0, 1], {"Action": cells}, {"SensorReading": readings}),
                                   atol=1e-12)
    np.testing.assert_allclose(b.belief(), a.belief(), atol=1e-12)


def test_deterministic_tables_that_are_no_switch_become_deterministic_cpds():
    from rocsafe_dbn.models import DeterministicCPD, TabularCPD, Variable

    # Y = F[X] for a permutation F of 3 states, X uniform: every column of Y's table one-hot.
    # A rule switched by X would need a constant per state of X: that is a switch too, so give Y
    # two parents whose combination no single parent explains: Y = (X + Z) mod 3.
    function = (np.arange(3)[:, None] + np.arange(3)[None, :]) % 3
    variables = (Variable("X", ("a", "b", "c")), Variable("Z", ("a", "b", "c")),
                 Variable("Y", ("a", "b", "c")))
    uniform = TabularCPD("X", (), np.full(3, 1 / 3))
    model = TwoTBN(variables,
                   (uniform, TabularCPD("Z", (), np.full(3, 1 / 3)), TabularCPD("Y", (), np.full(3, 1 / 3))),
                   (TabularCPD("X", ("X[t-1]",), np.full((3, 3), 1 / 3)),
                    TabularCPD("Z", (), np.full(3, 1 / 3)),
                    DeterministicCPD("Y", ("X", "Z"), function=function)))
    back = TwoTBN.from_pgmpy(model.to_pgmpy())
    restored = back.transition_cpd("Y")
    assert isinstance(restored, DeterministicCPD)
    np.testing.assert_array_equal(restored.function, function)
    # A table one entry away from a detector's stays a table.
    near = search_model(1, 2, fpr=0.2, fnr=0.15)
    table = near.transition_cpd("SensorReading").table(near.cardinalities | {"AgentLoc": 2})
    table = table.copy()
    table[:, 0, 2] = [0.7, 0.3]  # the absent state read from cell 0: 0.3, not fpr = 0.2
    tweaked = near.with_cpd(TabularCPD("SensorReading", ("AgentLoc", "TargetLoc"), table))
    assert isinstance(round_trip(tweaked).transition_cpd("SensorReading"), TabularCPD)


@pytest.mark.parametrize("motion", ["static", "random_walk"])
def test_simulating_round_tripped_files_gives_the_original_records(tmp_path, motion):
    from rocsafe_dbn.models import BinarySensor, Grid, grid_search_model, world_model
    from rocsafe_dbn.simulation import config_from_dict, run_experiment

    grid = Grid.lattice(3, 3)
    walk = RandomWalk(0.8) if motion == "random_walk" else None
    agent = grid_search_model(grid, [BinarySensor(0.2, 0.15)], 0.5, motion=walk)
    world = world_model(grid, [BinarySensor(0.2, 0.15)], 1, motion=walk)
    for name, model in (("agent", agent), ("world", world)):
        model.save(tmp_path / f"{name}.json")
        round_trip(model).save(tmp_path / f"{name}_back.json")
    results = []
    for suffix in ("", "_back"):
        config = config_from_dict({"model": {"file": f"agent{suffix}.json"},
                                   "world": {"file": f"world{suffix}.json"},
                                   "search": {"strategy": ["random", "saccadic"]},
                                   "run": {"runs": 200, "block_size": 100, "seed": 3}},
                                  base=tmp_path)
        results.append(run_experiment(config, progress=False))
    original, back = results
    for a, b in zip(original.records, back.records, strict=True):
        for key in a.arrays:
            np.testing.assert_array_equal(a.arrays[key], b.arrays[key], err_msg=key)
