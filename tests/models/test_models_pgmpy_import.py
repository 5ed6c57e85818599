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
