"""The declared variants' filters against brute force: a moving target, a noisy own position
(hidden AgentLoc, a GPS reading) and a battery-dependent sensor.

The reference (tests/reference.py) enumerates the unrolled network from the CPDs' tables; the
exact filter and its batched form must give its filtered marginals and evidence. Grids of one
row of two or three cells keep the enumeration small.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import brute_force_filter, marginalise

from rocsafe_dbn.inference import BatchExactFilter, ExactFilter
from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    RandomWalk,
    Role,
    SwitchedSensorCPD,
    battery_search_model,
    noisy_position_model,
    search_model,
)

TOL = 1e-10


def noisy(cells: int = 2):
    return noisy_position_model(Grid.lattice(1, cells), BinarySensor(0.2, 0.15), slip=0.3,
                                gps_accuracy=0.75, p_present=0.6, motion=RandomWalk(0.7))


def battery(cells: int = 2):
    return battery_search_model(Grid.lattice(1, cells),
                                [BinarySensor(0.25, 0.6), BinarySensor(0.2, 0.15)], drain=0.3,
                                p_present=0.6)


def moving(cells: int = 2):
    return search_model(1, cells, 0.2, 0.15, p_present=0.7, motion=RandomWalk(0.6))


def sequence(model, moves):
    """Controls and evidence of ``moves``: (cell sent to, target reading[, gps cell])."""
    layout = model.layout
    controls, evidence = [], []
    for move in moves:
        controls.append({layout.actions[0]: move[0]})
        seen = {layout.readings[0]: move[1]}
        if len(move) > 2:
            seen["GPSReading"] = move[2]
        evidence.append(seen)
    return controls, evidence


CASES = [
    (moving, [(1, 1), (0, 0), (1, 1)]),
    (noisy, [(1, 1, 1), (0, 1, 0)]),
    (battery, [(1, 1), (0, 0)]),
]


@pytest.mark.parametrize("build, moves", CASES, ids=["moving target", "noisy position", "battery"])
def test_the_exact_filter_of_each_variant_matches_brute_force(build, moves):
    model = build()
    controls, evidence = sequence(model, moves)
    ref = brute_force_filter(model, controls, evidence)
    f = ExactFilter(model)
    hidden = model.names(Role.HIDDEN)
    for t, (u, e) in enumerate(zip(controls, evidence), start=1):
        f.step(u, e)
        np.testing.assert_allclose(f.joint, marginalise(ref.joints[t], hidden, f.tracked), atol=TOL)
        np.testing.assert_allclose(f.belief, ref.marginal(t, "TargetLoc"), atol=TOL)
        assert f.log_evidence == pytest.approx(ref.log_evidence[t], abs=TOL)


@pytest.mark.parametrize("build, moves", CASES, ids=["moving target", "noisy position", "battery"])
def test_the_batched_filter_is_the_exact_filter_row_by_row(build, moves):
    """Rows with different starts and readings, advanced in uneven groups."""
    model = build(3)
    layout = model.layout
    rng = np.random.default_rng(4)
    runs = 6
    starts = np.array([0, 1, 2, 0, 1, 2])
    batch = BatchExactFilter(model, runs, initial={layout.locations[0]: starts})
    singles = [ExactFilter(model, initial={layout.locations[0]: int(s)}) for s in starts]
    evidence_names = model.names(Role.EVIDENCE)
    for _ in range(6):
        rows = np.flatnonzero(rng.random(runs) < 0.7)
        cells = rng.integers(0, 3, len(rows))
        seen = {e: rng.integers(0, model.cardinalities[e], len(rows)) for e in evidence_names}
        logs = batch.step(rows, {layout.actions[0]: cells}, seen)
        for i, r in enumerate(rows):
            log = singles[r].step({layout.actions[0]: int(cells[i])},
                                  {e: int(v[i]) for e, v in seen.items()})
            assert logs[i] == pytest.approx(log, abs=TOL)
        for r in range(runs):
            np.testing.assert_allclose(batch.joint[r], singles[r].joint, atol=TOL)
            np.testing.assert_allclose(batch.predicted_belief([r])[0], singles[r].predicted_belief(),
                                       atol=TOL)
        present, absent = batch.log_joints(np.arange(runs))
        np.testing.assert_allclose(present, [f.log_joint_present for f in singles], atol=TOL)
        np.testing.assert_allclose(absent, [f.log_joint_absent for f in singles], atol=TOL)
    batch.exclude(np.array([0, 3]), np.array([1, 2]))
    singles[0].exclude(1)
    singles[3].exclude(2)
    for r in (0, 3):
        np.testing.assert_allclose(batch.joint[r], singles[r].joint, atol=TOL)
        assert batch.log_joints([r])[0][0] == pytest.approx(singles[r].log_joint_present, abs=TOL)


def test_the_switched_sensor_table_by_hand():
    # Battery low (0): fpr 0.3, fnr 0.6; full (1): fpr 0.1, fnr 0.2. Location 1 samples cell 1.
    cpd = SwitchedSensorCPD("R", ("B", "L", "T"), fpr=(0.3, 0.1), fnr=(0.6, 0.2), match=(0, 1))
    table = cpd.table({"R": 2, "B": 2, "L": 2, "T": 3})
    assert table[1, 0, 1, 1] == pytest.approx(0.4)  # P(1 | low, target there) = 1 - 0.6
    assert table[1, 1, 1, 1] == pytest.approx(0.8)
    assert table[1, 0, 1, 0] == pytest.approx(0.3)  # target elsewhere: fpr of the level
    assert table[1, 1, 0, 2] == pytest.approx(0.1)  # target absent
    np.testing.assert_allclose(table.sum(axis=0), 1.0)


def test_a_draining_battery_loses_belief_in_a_reading():
    """With the battery likely empty, a positive reading says less: the posterior of presence
    after a 1 at the target's cell is lower than with a full battery (by hand, the likelihood
    ratio of a 1 is (1 - fnr) / fpr: 0.4 / 0.25 = 1.6 when empty, 0.85 / 0.2 = 4.25 when full)."""
    full = ExactFilter(battery_search_model(Grid.lattice(1, 2), [BinarySensor(0.25, 0.6),
                                                                  BinarySensor(0.2, 0.15)], drain=0.0))
    drained = ExactFilter(battery_search_model(Grid.lattice(1, 2), [BinarySensor(0.25, 0.6),
                                                                     BinarySensor(0.2, 0.15)], drain=1.0))
    full.update(1, 1)
    drained.update(1, 1)
    # Prior 0.25 per cell, 0.5 absent. Full: 0.25*0.85 + 0.25*0.2 vs 0.5*0.2 -> present 0.724.
    assert full.p_present == pytest.approx((0.25 * 0.85 + 0.25 * 0.2) / (0.25 * 0.85 + 0.25 * 0.2 + 0.1))
    # Drained in one step (drain = 1): 0.25*0.4 + 0.25*0.25 vs 0.5*0.25.
    assert drained.p_present == pytest.approx((0.1 + 0.0625) / (0.1 + 0.0625 + 0.125))
