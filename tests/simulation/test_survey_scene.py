"""Tests of the survey flown before a search in seconds ([survey] with [grid] spacing_m and
[[drone]] tables: rocsafe_dbn.simulation.timed from the survey's posterior).

What is checked, against what:
- the decision rates, the survey-decided rate, the search's readings and seconds agree with a
  reference written here (every cell read once, each by the drone whose planned route visits
  it with that drone's rates, the SPRT tested once, then a plain per-run event loop of the
  drones from their depots, on the ground, at clock 0): two drones of different speeds and
  sensors searching at random, and one drone searching saccadically;
- ``survey_time_s`` is the planned survey's longest route recomputed here from its sorties
  (flight legs, hover, take-off and landing, recharges), and is absent without a scene;
- a CSV of the same readings gives the same prior as the survey flown: run 0's belief after
  its first search reading is, for both, the closed-form posterior of the survey's readings and
  that reading.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_experiment
from rocsafe_dbn.simulation.engine import SNAPSHOT_STEPS
from rocsafe_dbn.simulation.report import text_table
from rocsafe_dbn.simulation.survey_prior import planned_survey
from rocsafe_dbn.simulation.timed import TimedEvent, run_timed_block
from rocsafe_dbn.spec.drones import DroneSpec

ALPHA, BETA = 0.1, 0.15
ROWS = COLS = 6
SPACING = 20.0
# 3 m altitude at 3 m/s: a 1 s climb at take-off.
CLIMB_S = 1.0


def survey_config(drones: list[dict], rates: list[tuple[float, float]], strategy: str, runs: int,
                  **extra: dict) -> dict:
    """A 6 x 6 lattice 20 m apart, the survey flown first, the agents' rates true."""
    return {"grid": {"rows": ROWS, "cols": COLS, "spacing_m": SPACING},
            "drone": [{"altitude_m": 3.0, "climb_rate_m_s": 3.0, "descent_rate_m_s": 1.0, **d}
                      for d in drones],
            "agent": [{"fpr": f, "fnr": m, "true_fpr": f, "true_fnr": m} for f, m in rates],
            "search": {"strategy": strategy}, "sprt": {"alpha": ALPHA, "beta": BETA},
            "survey": {"first": True}, "run": {"runs": runs, "seed": 5, "block_size": 100},
            **extra}


def reference_run(strategy: str, drones: list[dict], rates: list[tuple[float, float]],
                  reader: np.ndarray, rng: np.random.Generator) -> tuple[int, float, int, bool]:
    """One run: returns (search readings, seconds from the search's start, cells returned,
    whether the returned cell holds the target).

    The posterior in closed form: with ``R[i]`` the sum over readings at cell ``i`` of
    log(P(z | target at i) / P(z | no target at i)) (the reader's rates), the posterior log odds
    of presence are log(p / n) - log(1 - p) + logsumexp(R), with p = 0.5 (the prior odds 1) and
    the most probable cell argmax R.
    """
    n = ROWS * COLS
    rc = np.array([(r, c) for r in range(ROWS) for c in range(COLS)], dtype=float)
    target = int(rng.integers(n))  # one target, uniform over the cells
    upper, lower = math.log((1 - BETA) / ALPHA), math.log(BETA / (1 - ALPHA))
    R = np.zeros(n)

    def read(cell: int, drone: int) -> None:
        fpr, fnr = rates[drone]
        one = rng.random() < ((1 - fnr) if cell == target else fpr)
        R[cell] += math.log((1 - fnr) / fpr) if one else math.log(fnr / (1 - fpr))

    def decision() -> int:  # 1 present, -1 absent, 0 go on
        top = R.max()
        log_odds = math.log(0.5 / n) - math.log(0.5) + top + math.log(np.exp(R - top).sum())
        return 1 if log_odds >= upper else -1 if log_odds <= lower else 0

    def outcome(readings: int, clock: float, decided: int) -> tuple[int, float, int, bool]:
        cell = int(np.argmax(R))
        return readings, clock, int(decided == 1), decided == 1 and cell == target

    for cell in range(n):  # the survey: every cell once, by the drone whose route visits it
        read(cell, int(reader[cell]))
    if decision():
        return outcome(0, 0.0, decision())
    A = len(drones)
    position = [int(d["depot"]) for d in drones]  # on the ground at the depots, at clock 0
    airborne = [False] * A
    clock = [0.0] * A
    pending = [-1] * A
    readings = 0
    while True:
        a = min(range(A), key=lambda k: (clock[k], k))  # time order, ties to the lower drone
        if pending[a] >= 0:
            read(pending[a], a)
            readings += 1
            if decision():
                return outcome(readings, clock[a], decision())
        if strategy == "saccadic":  # the most probable cell; ties: nearest, then at random
            best = R >= R.max() - 1e-9
            far = np.hypot(*(rc - rc[position[a]]).T)
            near = best & (far <= far[best].min() + 1e-9)
            cell = int(rng.choice(np.flatnonzero(near)))
        else:
            cell = int(rng.integers(n))
        metres = math.dist(rc[position[a]] * SPACING, rc[cell] * SPACING)
        clock[a] += ((0.0 if airborne[a] else CLIMB_S) + metres / drones[a]["speed_m_s"]
                     + drones[a]["sample_time_s"])
        position[a], airborne[a], pending[a] = cell, True, cell


def allowed(engine: np.ndarray, reference: np.ndarray, slack: float) -> tuple[float, float]:
    """(difference of means, 3 SE of the difference + slack)."""
    se = math.sqrt(engine.var(ddof=1) / len(engine) + reference.var(ddof=1) / len(reference))
    return abs(engine.mean() - reference.mean()), 3 * se + slack


TWO = [{"speed_m_s": 5.0, "sample_time_s": 2.0, "depot": 0},
       {"speed_m_s": 3.0, "sample_time_s": 1.0, "depot": ROWS * COLS - 1}]


@pytest.mark.parametrize(("strategy", "drones", "rates", "runs"), [
    ("random", TWO, [(0.2, 0.15), (0.1, 0.3)], 300),
    ("saccadic", TWO[:1], [(0.2, 0.15)], 300),
])
def test_the_search_after_the_survey_agrees_with_the_reference(strategy, drones, rates, runs):
    config = survey_config(drones, rates, strategy, runs)
    result = run_experiment(config_from_dict(config), progress=False)
    a, summary = result.records[0].arrays, result.summaries[0]
    plan = result.scenario.survey
    assert plan is not None and plan.n_readings == ROWS * COLS
    reader = np.empty(ROWS * COLS, dtype=np.int64)
    reader[plan.cells] = plan.readers  # every cell once (n_readings == n and a permutation)
    assert sorted(plan.cells.tolist()) == list(range(ROWS * COLS))
    rng = np.random.default_rng(99)
    ref = np.array([reference_run(strategy, drones, rates, reader, rng) for _ in range(runs)],
                   dtype=float)
    n_found, correct = a["n_found"].astype(float), a["correct"].sum(axis=1).astype(float)
    engine_rates = {"false negative": n_found == 0, "wrong location": n_found > correct,
                    "survey decided": a["ttd"] == 0}
    ref_rates = {"false negative": ref[:, 2] == 0, "wrong location": (ref[:, 2] == 1) & (ref[:, 3] == 0),
                 "survey decided": ref[:, 0] == 0}
    for name, values in engine_rates.items():
        gap, limit = allowed(values.astype(float), ref_rates[name].astype(float), 0.015)
        assert gap <= limit, (strategy, name, values.mean(), ref_rates[name].mean())
    for engine, reference in ((a["ttd"].astype(float), ref[:, 0]), (a["time_s"], ref[:, 1])):
        gap, limit = allowed(engine, reference, 0.05 * reference.mean())
        assert gap <= limit, (strategy, engine.mean(), reference.mean())
    assert summary.survey_readings == ROWS * COLS
    assert summary.survey_decided_rate == pytest.approx((a["ttd"] == 0).mean())
    assert not a["truncated"].any()
    # A run the survey decides takes no reading and no time.
    assert (a["time_s"][a["ttd"] == 0] == 0.0).all()


def test_survey_time_is_the_plans_longest_route():
    # Drone 1 has a battery: its part of the survey takes several sorties and recharges.
    drones = [{"speed_m_s": 5.0, "sample_time_s": 2.0, "depot": 0},
              {"speed_m_s": 4.0, "sample_time_s": 3.0, "depot": 5, "flight_time_s": 120.0,
               "recharge_time_s": 50.0}]
    config = survey_config(drones, [(0.2, 0.15)] * 2, "saccadic", 20)
    result = run_experiment(config_from_dict(config), progress=False)
    specs = [DroneSpec(**{k: v for k, v in d.items() if k != "depot"}, altitude_m=3.0,
                       climb_rate_m_s=3.0, descent_rate_m_s=1.0) for d in drones]
    _, routes = planned_survey(result.scenario.grid, (SPACING, SPACING), specs, [0, 5])
    rc = result.scenario.grid.coordinates * SPACING
    times = []
    for route, d in zip(routes.routes, drones, strict=True):
        # Each sortie: 1 s climb + 3 s descent, the legs depot -> waypoints -> depot at the
        # drone's speed, the hover at every waypoint; a recharge between sorties (full at the
        # start, so none before the first).
        total = 0.0
        depot = rc[d["depot"]]
        for sortie in route.sorties:
            path = np.vstack([depot, rc[sortie], depot])
            metres = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
            total += 1.0 + 3.0 + metres / d["speed_m_s"] + len(sortie) * d["sample_time_s"]
        total += (len(route.sorties) - 1) * d.get("recharge_time_s", 0.0)
        times.append(total)
    assert len(routes.routes[1].sorties) > 1  # the battery made it recharge
    summary = result.summaries[0]
    assert summary.survey_time_s == pytest.approx(max(times), rel=1e-12)
    assert summary.to_json()["survey_time_s"] == summary.survey_time_s
    assert f"{max(times):.0f} s before the search" in text_table(result)
    # The search's own time starts after the survey: no run takes the survey's time for itself.
    assert result.records[0].arrays["time_s"].min() < summary.survey_time_s
    # Without a scene there is no survey time.
    plain = {k: v for k, v in config.items() if k != "drone"}
    plain["grid"] = {"rows": ROWS, "cols": COLS}
    plain["agent"] = plain["agent"][:1]
    flat = run_experiment(config_from_dict(plain), progress=False).summaries[0]
    assert flat.survey_time_s is None and "survey_time_s" not in flat.to_json()


def closed_form(cells: list[int], values: list[bool], fpr: float, fnr: float) -> np.ndarray:
    """(n+1,) the static target's posterior (absent last) from p_present 0.5, uniform over the
    cells, after binary readings at ``cells`` by a detector of rates ``fpr``/``fnr``."""
    n = ROWS * COLS
    log = np.append(np.full(n, math.log(0.5 / n)), math.log(0.5))
    for cell, one in zip(cells, values, strict=True):
        here = np.arange(n + 1) == cell
        log += np.where(here, math.log(1 - fnr if one else fnr), math.log(fpr if one else 1 - fpr))
    weights = np.exp(log - log.max())
    return weights / weights.sum()


def first_reading_and_belief(config: dict) -> tuple[object, list[tuple[int, bool]], np.ndarray]:
    scenario = build_scenario(config_from_dict(config))
    seen: list[TimedEvent] = []
    result = run_timed_block(scenario, scenario.teams[0], 0, scenario.run.runs,
                             observer=seen.append)
    first = [(int(c), bool(v)) for e in seen for r, c, v in zip(e.runs, e.cells, e.values)
             if r == 0][:1]
    assert first, "run 0 was decided by the survey: pick another seed"
    return result, first, result.snapshots[SNAPSHOT_STEPS.index(1)]


def test_a_csv_of_the_readings_gives_the_flown_surveys_prior(tmp_path):
    fpr, fnr = 0.2, 0.15
    drones = [{"speed_m_s": 5.0, "sample_time_s": 2.0, "depot": 0},
              {"speed_m_s": 4.0, "sample_time_s": 2.0, "depot": 35}]
    config = survey_config(drones, [(fpr, fnr)] * 2, "saccadic", 4)
    flown, first, belief = first_reading_and_belief(config)
    plan = build_scenario(config_from_dict(config)).survey
    assert plan is not None
    # Run 0's survey readings, drawn as the survey's stream draws them: seed 5, block 0,
    # spawn key (block, 3), one uniform per run and reading, 1 - fnr at the target, fpr elsewhere.
    uniforms = np.random.default_rng(np.random.SeedSequence(5, spawn_key=(0, 3))).random(
        (4, plan.n_readings))
    target = int(flown.targets[0, 0])
    values = uniforms[0] < np.where(plan.cells == target, 1 - fnr, fpr)
    cells = plan.cells.tolist()
    np.testing.assert_allclose(
        belief, closed_form(cells + [first[0][0]], values.tolist() + [first[0][1]], fpr, fnr),
        rtol=1e-12, atol=1e-15)
    # The same readings from a file: the same prior (no survey time, no flight).
    path = tmp_path / "survey.csv"
    path.write_text("cell,reading\n" + "".join(f"{c},{int(v)}\n" for c, v in zip(cells, values)))
    from_file = {**config, "survey": {"readings": str(path)}}
    _, first_file, belief_file = first_reading_and_belief(from_file)
    np.testing.assert_allclose(
        belief_file, closed_form(cells + [first_file[0][0]], values.tolist() + [first_file[0][1]],
                                 fpr, fnr), rtol=1e-12, atol=1e-15)
    assert build_scenario(config_from_dict(from_file)).survey_time_s is None
