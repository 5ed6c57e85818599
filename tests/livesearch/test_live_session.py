"""The live session in the library: the scripted session against the exact filter, the SPRT's
closed-form thresholds and the strategies' own rules; late, duplicate and timeless readings;
several targets; save, load and replay."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from live_script import (
    ALPHA,
    BETA,
    COLS,
    FNR,
    FPR,
    ONE_DRONE,
    TWO_DRONES,
    config,
    expected,
    saccadic_choices,
)

from rocsafe_dbn.inference import ExactFilter, FilterKind
from rocsafe_dbn.live import CHECKPOINT_EVERY, LiveSearch
from rocsafe_dbn.models import BinarySensor, Grid, RandomWalk, grid_search_model
from rocsafe_dbn.simulation import build_scenario
from rocsafe_dbn.spec import ExperimentSpec
from rocsafe_dbn.sprt import SPRT, Decision


def session(agents: int, strategy: str = "saccadic", starts=None, **extra) -> LiveSearch:
    scenario = build_scenario(ExperimentSpec.from_dict(config(agents, strategy, **extra)))
    return LiveSearch.from_scenario(scenario, starts=starts or [0, 35][:agents])


@pytest.mark.parametrize("filter_choice", ["auto", "exact"])
@pytest.mark.parametrize(("agents", "readings"), [(1, ONE_DRONE), (2, TWO_DRONES)])
def test_scripted_session_matches_the_exact_filter_the_sprt_and_the_strategy(filter_choice, agents, readings):
    live = session(agents, model={"filter": filter_choice})
    assert live.filter_kind is (FilterKind.STATIC_TARGET if filter_choice == "auto" else FilterKind.EXACT)
    strategy = build_scenario(ExperimentSpec.from_dict(config(agents))).strategy("saccadic")
    decisions = []
    for (drone, cell, reading, time_s), want in zip(readings, expected(readings, agents)):
        update = live.observe(drone, cell, reading, time_s)
        state = update.state
        assert state.p_present == pytest.approx(want["p_present"], abs=1e-12)
        assert state.decision.name.lower() == want["decision"]
        assert state.most_probable_cell == want["most_probable_cell"]
        assert drone in update.next and state.positions[drone] == cell
        for d in range(agents):
            # Saccadic's rule written out: a most probable cell, of those the nearest.
            assert state.next_cells[d] in saccadic_choices(want["belief"], state.positions[d])
            # The simulation's strategy object on the same belief, with the tie-break stream
            # the session documents (seed, drone, readings of that drone).
            reads = sum(1 for r in live.log if r.drone == d)
            rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(0, d, reads)))
            cells, _ = strategy.select(want["belief"][None, None], np.array([[state.positions[d]]]),
                                       np.zeros((1, 1, 0), dtype=np.int64), rng)
            assert state.next_cells[d] == cells[0, 0]
        decisions.append(want["decision"])
    # The script reaches H1 at cell 14 (a run of ones there), so the decision is tested both ways.
    assert decisions[0] == "continue" and decisions[-1] == "present"
    assert live.state().found == (14,)


def test_sprt_decision_is_taken_at_the_first_crossing_and_kept():
    # Posterior statistic: p >= (1 - beta) / (1 - beta + alpha) = 0.85 / 0.95 accepts H1.
    live = session(1)
    upper_p = (1 - BETA) / (1 - BETA + ALPHA)
    crossed = None
    for k, (drone, cell, reading, time_s) in enumerate(ONE_DRONE):
        state = live.observe(drone, cell, reading, time_s).state
        if crossed is None and state.p_present >= upper_p:
            crossed = k + 1
    assert crossed is not None and live.state().decided_at == crossed
    # Readings after the decision: logged and filtered, the decision stays.
    after = live.observe(0, 14, 0, 9.0).state
    assert after.decision is Decision.PRESENT and after.readings == len(ONE_DRONE) + 1
    assert after.p_present < live.state().p_present + 1e-15


def test_sweep_next_cells_walk_the_boustrophedon_path_and_two_sweepers_space_out():
    # The 6 x 6 lattice's boustrophedon path: row 0 left to right, row 1 right to left, ...
    path = [r * COLS + (c if r % 2 == 0 else COLS - 1 - c) for r in range(6) for c in range(COLS)]
    live = session(1, "sweep")
    assert live.next_cell(0) == 0  # a single sweeper joins at its start cell and reads it first
    for k in range(8):
        update = live.observe(0, path[k], 0, float(k))
        assert update.next == {0: path[k + 1]}
    # Two sweepers: drone 1 is half the cycle (2 * 35 / 2 = 35 steps) ahead: the path's end.
    two = session(2, "sweep", starts=[0, 0])
    assert two.state().next_cells == (0, path[35])
    two.observe(1, path[35], 0, 1.0)
    assert two.next_cell(1) == path[34] and two.next_cell(0) == 0
    # A saved session keeps the spacing (both drones join the one sweep together again).
    assert two.replayed().state().to_json() == two.state().to_json()
    assert LiveSearch.from_json(two.to_json()).next_cell(1) == path[34]


def test_late_readings_refilter_from_a_checkpoint_and_give_the_sorted_log_state():
    rng = np.random.default_rng(3)
    n = 2 * CHECKPOINT_EVERY + 7
    readings = [(int(rng.integers(2)), int(rng.integers(36)), int(rng.random() < 0.3), float(t))
                for t in range(n)]
    arrival = rng.permutation(n)
    live = session(2, model={"filter": "exact"})
    received = []
    for i in arrival:
        update = live.observe(*readings[i])
        received.append(readings[i])
        assert update.late == (readings[i][3] < max(r[3] for r in received))
        want = expected(received, 2)[-1]
        assert update.state.p_present == pytest.approx(want["p_present"], abs=1e-12)
        assert update.state.decision.name.lower() == want["decision"]
    assert [r.time_s for r in live.log] == sorted(r[3] for r in readings)
    in_order = session(2, model={"filter": "exact"})
    for r in readings:
        in_order.observe(*r)
    assert live.state().to_json() == in_order.state().to_json()


def test_a_moving_target_moves_once_per_reading_in_time_order():
    live = session(1, model={"motion": "random_walk", "stay": 0.8})
    assert live.filter_kind is FilterKind.EXACT
    model = grid_search_model(Grid.lattice(6, 6), [BinarySensor(FPR, FNR)], 0.5, motion=RandomWalk(0.8))
    readings = [(0, c, int(c % 3 == 0), float(t)) for t, c in enumerate([3, 9, 15, 9, 3, 4, 10])]
    for r in [readings[i] for i in (0, 1, 3, 2, 4, 6, 5)]:  # two pairs arrive swapped
        live.observe(*r)
    reference = ExactFilter(model)
    for _, cell, reading, _ in readings:
        reference.update(cell, reading)
    assert live.state().p_present == pytest.approx(reference.p_present, abs=1e-12)
    np.testing.assert_allclose(live.state().belief, reference.belief, atol=1e-12)
    # What the strategy chose from: the belief one step ahead.
    predicted = reference.predicted_belief()
    assert live.next_cell(0) in saccadic_choices(predicted, readings[-1][1])


def test_duplicates_are_ignored_and_timeless_readings_go_last():
    live = session(1)
    live.observe(0, 5, 1, 10.0)
    before = live.state()
    again = live.observe(0, 5, 1, 10.0)
    assert again.duplicate and again.next == {} and live.state().to_json() == before.to_json()
    assert len(live.log) == 1
    # Without a time: never a duplicate, taken at the latest time logged.
    live.observe(0, 5, 1)
    live.observe(0, 5, 1)
    assert len(live.log) == 3 and [r.time_s for r in live.log] == [10.0, 10.0, 10.0]
    # A timed reading older than them goes before them.
    assert live.observe(0, 6, 0, 2.0).late and live.log[0].cell == 6


def test_several_targets_with_the_sequential_method():
    # Two targets: each accepted cell is recorded and excluded, until two are found.
    live = session(1, search={"targets": 2})
    assert live.target_limit == 2
    readings = [(0, 14, 1, float(t)) for t in range(6)] + [(0, 20, 1, float(t)) for t in range(6, 14)]
    model = grid_search_model(Grid.lattice(6, 6), [BinarySensor(FPR, FNR)], 0.5)
    reference, found, decision = ExactFilter(model), [], "continue"
    upper = (1 - BETA) / ALPHA
    for r in readings:
        state = live.observe(*r).state
        reference.update(r[1], r[2])
        tested = reference.p_present  # what the test saw, reported before any exclusion
        if decision == "continue" and tested / (1 - tested) >= upper:
            found.append(int(np.argmax(reference.belief[:-1])))
            if len(found) == 2:
                decision = "present"
            else:
                reference.exclude(found[-1])
        assert state.found == tuple(found) and state.decision.name.lower() == decision
        assert state.p_present == pytest.approx(tested, abs=1e-12)
        # The belief the next cells come from: after the exclusion.
        np.testing.assert_allclose(state.belief, reference.belief, rtol=0, atol=1e-12)
    assert found == [14, 20]


@pytest.mark.parametrize("filter_choice", ["auto", "exact", "particle"])
def test_save_load_and_replay_give_the_same_state(tmp_path, filter_choice):
    live = session(2, model={"filter": filter_choice, "particles": 300})
    for r in TWO_DRONES[:5]:
        live.observe(*r)
    live.observe(0, 3, 0)  # timeless
    live.observe(*TWO_DRONES[5][:3], 0.2)  # late
    path = tmp_path / "session.json"
    live.save(path)
    json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    loaded = LiveSearch.load(path)
    assert loaded.state().to_json() == live.state().to_json()
    assert [r.to_json() for r in loaded.log] == [r.to_json() for r in live.log]
    assert live.replayed().state().to_json() == live.state().to_json()
    # Both go on alike.
    for r in TWO_DRONES[6:]:
        assert loaded.observe(*r).to_json() == live.observe(*r).to_json()
    if filter_choice == "particle":
        exact = expected(sorted([*TWO_DRONES, (0, 3, 0, 4.0), (TWO_DRONES[5][0], TWO_DRONES[5][1],
                                 TWO_DRONES[5][2], 0.2)], key=lambda r: r[3]), 2)[-1]
        assert live.state().p_present == pytest.approx(exact["p_present"], abs=0.05)


def test_a_model_and_strategy_without_a_scenario():
    from rocsafe_dbn.models import search_model
    from rocsafe_dbn.strategies import make_strategy

    model = search_model(2, 3, fpr=0.1, fnr=0.1, p_present=0.5)
    live = LiveSearch(model, make_strategy("saccadic", model.layout.grid), SPRT(0.05, 0.05), [(0, 0), (1, 2)])
    state = live.observe(1, (1, 1), 1, 1.0).state
    # By hand: cell 4 gets 1/12 * 0.9, the five others 1/12 * 0.1 each, absent 0.5 * 0.1.
    present = 0.9 / 12 + 5 * 0.1 / 12
    assert state.p_present == pytest.approx(present / (present + 0.05), abs=1e-12)
    assert state.next_cells == (4, 4) and state.most_probable_cell == 4


@pytest.mark.parametrize(("call", "words"), [
    (lambda s: s.observe(2, 0, 1), "drone must be a drone index 0..1, got 2"),
    (lambda s: s.observe(0, 0, 2), "reading must be 0 or 1, got 2"),
    (lambda s: s.observe(0, 36, 1), "36"),
    (lambda s: s.observe(0, 0, 1, math.nan), "time_s must be a finite number"),
])
def test_bad_readings_are_refused_naming_the_value_and_change_nothing(call, words):
    live = session(2)
    with pytest.raises(ValueError, match=words.replace("(", r"\(")):
        call(live)
    assert live.state().readings == 0 and live.log == ()


@pytest.mark.parametrize(("extra", "words"), [
    ({"search": {"method": "occupancy"}}, "search.method"),
    ({"model": {"prior": "gaussian"}}, "model.prior"),
])
def test_configurations_without_a_live_session_are_refused(extra, words):
    with pytest.raises(ValueError, match=words):
        session(1, **extra)


@pytest.mark.parametrize("targets", [1, 2])
def test_a_sweep_session_follows_the_simulations_reference_loop(targets):
    # The simulation's one-run loop (search_once) reads where its strategy sends it; fed the
    # same readings, the session proposes each of those cells in turn, stops at the same
    # reading and returns the same cells (sweep draws nothing, so no tie-break is involved).
    from rocsafe_dbn.simulation.agent import Agent, World, search_once

    scenario = build_scenario(ExperimentSpec.from_dict(config(1, "sweep", search={"targets": targets})))
    world = World(scenario.grid, targets=(20, 9)[:targets], fpr=FPR, fnr=FNR)
    agent = Agent.from_scenario(scenario, "sweep")
    result = search_once(world, agent, start=0, rng=np.random.default_rng(5))
    assert result.decision is not Decision.CONTINUE
    live = LiveSearch.from_scenario(scenario, starts=[0])
    for step, (cell, value) in enumerate(zip(result.cells.tolist(), result.readings.tolist())):
        assert live.next_cell(0) == cell
        state = live.observe(0, cell, value, float(step)).state
        assert state.p_present == pytest.approx(result.p_present[step], abs=1e-12)
        assert (state.decision is Decision.CONTINUE) == (step < result.ttd - 1)
    assert state.found == result.found and state.decision is result.decision
    assert state.decided_at == result.ttd


def test_a_drone_whose_own_position_is_uncertain_reads_gps_evidence_too(tmp_path):
    # The noisy-position variant: the drone arrives at the cell it was sent to or next door, and
    # a GPS reading of its cell is evidence; the session steps the model as the exact filter does.
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    scenario = build_scenario(ExperimentSpec.load(root / "experiments" / "variants" / "noisy_position_known.toml"))
    live = LiveSearch.from_scenario(scenario, starts=[0])
    assert live.extra_evidence == ("GPSReading",) and live.filter_kind is FilterKind.EXACT
    layout = live.model.layout
    reference = ExactFilter(live.model, initial={layout.locations[0]: 0})
    for t, (cell, value, gps) in enumerate([(1, 0, 1), (2, 1, 2), (12, 1, 13), (12, 0, 12)]):
        state = live.observe(0, cell, value, float(t), evidence={"GPSReading": gps}).state
        reference.step({layout.actions[0]: cell}, {layout.readings[0]: value, "GPSReading": gps})
        assert state.p_present == pytest.approx(reference.p_present, abs=1e-12)
    with pytest.raises(ValueError, match=r"evidence must give the model's other evidence variables \(GPSReading\)"):
        live.observe(0, 3, 1, 9.0)
    path = tmp_path / "noisy.json"
    live.save(path)
    assert LiveSearch.load(path).state().to_json() == live.state().to_json()
    with pytest.raises(ValueError, match="follow one drone with this model"):
        LiveSearch(live.model, live.strategies[0], live.sprt, [0, 1])


@pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning")  # P(absent) = 0: the SPRT's log
def test_a_reading_the_model_rules_out_is_refused_and_changes_nothing():
    # A perfect detector (fpr = 0): a 1 at cell 3 then a 1 at cell 4 has zero probability.
    from rocsafe_dbn.models import search_model
    from rocsafe_dbn.strategies import make_strategy

    model = search_model(2, 3, fpr=0.0, fnr=0.1)
    live = LiveSearch(model, make_strategy("saccadic", model.layout.grid), SPRT(0.05, 0.05), [0],
                      filter=FilterKind.EXACT)
    live.observe(0, 3, 1, 1.0)
    before = live.state().to_json()
    with pytest.raises(ValueError, match="reading refused"):
        live.observe(0, 4, 1, 2.0)
    assert live.state().to_json() == before and len(live.log) == 1
    with pytest.raises(ValueError, match="reading refused"):
        live.observe(0, 4, 1, 0.5)  # late as well: the log before and after it is kept
    assert live.state().to_json() == before and len(live.log) == 1
