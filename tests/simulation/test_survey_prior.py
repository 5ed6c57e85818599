"""The survey's readings as the search's prior: ``[survey] first = true`` against a reference
written here, a CSV file of survey readings against the survey flown in the engine, and the
refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from records import assert_same_block

from rocsafe_dbn.simulation.engine import StepView, run_block
from rocsafe_dbn.simulation.runner import run_experiment
from rocsafe_dbn.simulation.scenario import build_scenario
from rocsafe_dbn.simulation.survey_prior import (
    draw_survey_readings,
    read_survey_readings,
    survey_posterior,
    survey_rng,
    survey_route,
)
from rocsafe_dbn.spec import ExperimentSpec

# A small scene where the survey alone decides about a third of the runs (measured: 32 %).
ROWS, COLS, FPR, FNR, P_PRESENT = 3, 3, 0.05, 0.1, 0.75
ALPHA, BETA = 0.1, 0.15
RUNS = 400


def small(**sections) -> dict:
    data = {"grid": {"rows": ROWS, "cols": COLS}, "sensor": {"fpr": FPR, "fnr": FNR},
            "model": {"fpr": FPR, "fnr": FNR, "p_present": P_PRESENT},
            "run": {"runs": RUNS, "seed": 11}}
    for name, keys in sections.items():
        data[name] = {**data.get(name, {}), **keys}
    return data


def reference_run(rng: np.random.Generator, strategy: str, statistic: str) -> tuple[int, int, bool]:
    """One search as the rules say, written out: the target in a uniformly random cell, the
    drone at a uniformly random cell; every cell read once (reading 1 with probability 1 - fnr
    at the target, fpr elsewhere); the static target's posterior in closed form, log-odds of
    each cell against ``absent``: ``log(prior_c / prior_absent) + sum over the cell's readings
    of log(P(v | target there) / P(v | not there))``; Wald's test on it (posterior odds, or
    divided by the prior odds for the likelihood ratio); then the search, one reading at a
    time, until the test stops. Returns (search readings, cells returned, correct)."""
    n = ROWS * COLS
    xy = np.array([(r, c) for r in range(ROWS) for c in range(COLS)], dtype=float)
    target, position = int(rng.integers(n)), int(rng.integers(n))
    log_odds = np.full(n, math.log(P_PRESENT / n) - math.log(1 - P_PRESENT))
    prior_log_odds = math.log(P_PRESENT / (1 - P_PRESENT))

    def read(cell: int) -> None:
        one = rng.random() < (1 - FNR if cell == target else FPR)
        log_odds[cell] += math.log((1 - FNR) / FPR) if one else math.log(FNR / (1 - FPR))

    def decision() -> int | None:  # 1 present, 0 absent, None go on
        statistic_value = np.logaddexp.reduce(log_odds)  # log P(present | e) / P(absent | e)
        if statistic == "likelihood":
            statistic_value -= prior_log_odds
        if statistic_value >= math.log((1 - BETA) / ALPHA) - 1e-12:
            return 1
        if statistic_value <= math.log(BETA / (1 - ALPHA)) + 1e-12:
            return 0
        return None

    for cell in range(n):  # the survey (its order does not change a static target's posterior)
        read(cell)
    readings = 0
    while (decided := decision()) is None:
        if strategy == "random":
            cell = int(rng.integers(n))
        else:  # saccadic: the most probable cell; ties to the nearest, then uniformly
            tied = np.flatnonzero(np.isclose(log_odds, log_odds.max(), rtol=0, atol=1e-9))
            d = np.hypot(*(xy[tied] - xy[position]).T)
            nearest = tied[np.isclose(d, d.min())]
            cell = int(nearest[rng.integers(len(nearest))])
        position = cell
        read(cell)
        readings += 1
    if decided == 0:
        return readings, 0, False
    return readings, 1, int(np.argmax(log_odds)) == target


def _agree(a: np.ndarray, b: np.ndarray, what: str) -> None:
    # Two independent samples: the difference of their means within 3 standard errors + 0.015.
    se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    assert abs(a.mean() - b.mean()) <= 3 * se + 0.015, (what, a.mean(), b.mean(), se)


@pytest.mark.parametrize("statistic", ["posterior", "likelihood"])
@pytest.mark.parametrize("strategy", ["random", "saccadic"])
def test_survey_first_agrees_with_a_reference_that_reads_every_cell_before_the_test(strategy, statistic):
    config = ExperimentSpec.from_dict(small(survey={"first": True}, search={"strategy": strategy},
                                            sprt={"statistic": statistic}))
    result = run_experiment(config, progress=False, background_compile=False)
    records = result.records[0].arrays
    rng = np.random.default_rng(2024)
    reference = np.array([reference_run(rng, strategy, statistic) for _ in range(RUNS)])
    ref_readings, ref_found, ref_correct = reference.T
    found, correct = records["n_found"], records["correct"][:, 0]
    _agree(records["ttd"].astype(float), ref_readings.astype(float), "search readings")
    _agree(records["readings"].astype(float), ref_readings.astype(float), "search readings")
    _agree((records["ttd"] == 0).astype(float), (ref_readings == 0).astype(float),
           "decided by the survey")
    _agree((found == 0).astype(float), (ref_found == 0).astype(float), "absent (false negative)")
    _agree(((found == 1) & ~correct).astype(float), ((ref_found == 1) & (ref_correct == 0)).astype(float),
           "wrong cell")
    _agree(correct.astype(float), ref_correct.astype(float), "right cell")
    # The survey decides some runs and not others here, so both parts were checked.
    assert 0.03 < (records["ttd"] == 0).mean() < 0.9
    assert result.summaries[0].survey_readings == ROWS * COLS
    assert result.summaries[0].to_json()["survey_readings"] == ROWS * COLS


def test_the_kernel_starts_from_the_survey_as_the_vectorised_loop_does():
    # Record for record (the vectorised loop is the kernel's reference), with two agents too.
    for data in (small(survey={"first": True}, search={"strategy": ["random", "saccadic", "sweep"]}),
                 small(survey={"first": True}, search={"strategy": ["saccadic", "sweep"], "agents": 2},
                       grid={"rows": 4, "cols": 5}),
                 # The radiation source's world: the survey's readings drawn from its counts.
                 {"grid": {"rows": 3, "cols": 3}, "sensor": {"kind": "radiation"},
                  "model": {"calibrated": True}, "survey": {"first": True},
                  "search": {"strategy": ["saccadic", "random"]}}):
        scenario = build_scenario(ExperimentSpec.from_dict(data))
        for team in scenario.teams:
            loop = run_block(scenario, team, 0, 300, compiled=False)
            kernel = run_block(scenario, team, 0, 300)
            assert_same_block(kernel, loop)
            assert (loop.survey_readings == scenario.grid.n_cells).all()


def _step0_belief(scenario, team) -> np.ndarray:
    seen: list[np.ndarray] = []

    def observe(view: StepView) -> None:
        if view.step == 0:
            seen.append(view.beliefs.belief(np.arange(team.size)))

    run_block(scenario, team, 0, 1, observer=observe)
    return seen[0]


def test_a_csv_of_the_survey_readings_gives_the_prior_the_survey_flown_first_gives(tmp_path):
    flown = build_scenario(ExperimentSpec.from_dict(small(survey={"first": True},
                                                          search={"strategy": "saccadic"},
                                                          run={"runs": 1})))
    team = flown.teams[0]
    # The readings the engine draws for run 0 of block 0: the survey's own stream, the world's
    # target of that run.
    from rocsafe_dbn.simulation.engine import block_rngs, draw_starts
    from rocsafe_dbn.simulation.world import WorldRuns

    models = flown.models_of(team)
    world_rng, _ = block_rngs(flown.run.seed, (), 0, team.label)
    starts = draw_starts(team, 1, models.grid.n_cells, world_rng)
    targets = WorldRuns(models.world, starts, world_rng).targets()
    values = draw_survey_readings(flown.survey, models.world_sensors(), targets, survey_rng(11, (), 0))[0]
    lines = ["cell,reading"] + [f"{c},{int(v)}" for c, v in zip(flown.survey.cells, values)]
    (tmp_path / "survey.csv").write_text("\n".join(lines) + "\n")
    given = build_scenario(ExperimentSpec.from_dict(
        small(survey={"readings": "survey.csv"}, search={"strategy": "saccadic"}, run={"runs": 1}),
        base=tmp_path))

    # The closed-form posterior of those readings (one reading per cell): cell c holds
    # P_PRESENT/9 * L_c, absent (1 - P_PRESENT); L_c = (1-fnr)/fpr for a 1, fnr/(1-fpr) for a 0.
    ratio = np.where(values[np.argsort(flown.survey.cells)], (1 - FNR) / FPR, FNR / (1 - FPR))
    expected = np.append(P_PRESENT / 9 * ratio, 1 - P_PRESENT)
    expected /= expected.sum()
    from_file = _step0_belief(given, given.teams[0])[0]
    in_engine = _step0_belief(flown, team)[0]
    np.testing.assert_allclose(from_file, in_engine, rtol=0, atol=1e-12)
    np.testing.assert_allclose(from_file, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(survey_posterior(np.append(np.full(9, P_PRESENT / 9), 1 - P_PRESENT),
                                                given.survey, given.survey.values, FPR, FNR),
                               expected, rtol=0, atol=1e-12)


def test_the_runs_of_a_readings_file_draw_their_target_from_the_worlds_posterior(tmp_path):
    # Readings on the 3 x 3 grid: cells 4 and 7 read 1, the others 0 (cell 8 read twice).
    readings = {0: 0, 1: 0, 2: 0, 3: 0, 4: 1, 5: 0, 6: 0, 7: 1, 8: 0}
    lines = ["cell,reading"] + [f"{c},{v}" for c, v in readings.items()] + ["8,0"]
    (tmp_path / "flight.csv").write_text("\n".join(lines) + "\n")
    runs = 3000
    config = ExperimentSpec.from_dict(small(survey={"readings": "flight.csv"},
                                            search={"strategy": "saccadic"}, run={"runs": runs}),
                                      base=tmp_path)
    scenario = build_scenario(config)
    targets = run_block(scenario, scenario.teams[0], 0, runs).targets[:, 0]
    # The world holds one target, uniformly in a cell (present for sure); its sensor is the
    # true one (fpr 0.05, fnr 0.1). P(target at c | readings) is proportional to the product
    # over the readings of P(reading | target at c), and the readings of the other cells are
    # the same whichever c it is, so relative to a cell read 0 once: a cell read 1 weighs
    # (1 - fnr)/fpr * (1 - fpr)/fnr ... written out per cell:
    hit = {1: 1 - FNR, 0: FNR}
    miss = {1: FPR, 0: 1 - FPR}
    values = [(c, v) for c, v in readings.items()] + [(8, 0)]
    weights = np.array([np.prod([hit[v] if c == cell else miss[v] for c, v in values])
                        for cell in range(9)])
    expected = weights / weights.sum()
    for cell in range(9):
        drawn = (targets == cell).astype(float)
        se = math.sqrt(expected[cell] * (1 - expected[cell]) / runs)
        assert abs(drawn.mean() - expected[cell]) <= 3 * se + 0.015, (cell, drawn.mean(), expected[cell])
    assert expected[4] > 0.4 and expected[7] > 0.4  # the test says something


def test_the_survey_route_reads_every_cell_once_split_among_the_agents():
    plan = survey_route(build_scenario(ExperimentSpec.from_dict(small())).grid, agents=2)
    # Boustrophedon rows on the 3 x 3 lattice (row-major numbering): 0 1 2, 5 4 3, 6 7 8; the
    # first agent flies the first 5 cells, the second the last 4 (numpy's array_split).
    assert plan.cells.tolist() == [0, 1, 2, 5, 4, 3, 6, 7, 8]
    assert plan.readers.tolist() == [0] * 5 + [1] * 4
    assert plan.flown and plan.n_readings == 9


def test_without_survey_keys_the_store_key_and_plain_form_are_unchanged(tmp_path):
    plain = ExperimentSpec.from_dict(small())
    assert "survey" not in plain.to_dict()
    first = ExperimentSpec.from_dict(small(survey={"first": True}))
    assert first.to_dict()["survey"] == {"first": True} and first.fingerprint() != plain.fingerprint()
    (tmp_path / "a.csv").write_text("cell,reading\n0,1\n")
    one = ExperimentSpec.from_dict(small(survey={"readings": "a.csv"}), base=tmp_path).fingerprint()
    (tmp_path / "a.csv").write_text("cell,reading\n0,0\n")
    other = ExperimentSpec.from_dict(small(survey={"readings": "a.csv"}), base=tmp_path).fingerprint()
    assert one != other  # the file counts by its content


@pytest.mark.parametrize("text, words", [
    ("", ["no survey readings"]),
    ("cell,value\n0,1\n", ["header names", "cell,reading", "lat,lon,reading"]),
    ("cell,reading\n0,1\n3,2\n", ["row 3", "reading must be 0 or 1", "'2'"]),
    ("cell,reading\n0,1\n9,0\n", ["row 3", "cell 9", "0..8"]),
    ("cell,reading\nA1,0\n", ["row 2", "cell must be a cell index", "'A1'"]),
    ("cell,reading\n0,1,1\n", ["row 2", "fields"]),
    ("lat,lon,reading\n53.27,-9.06,1\n", ["lat,lon readings need", "points file", "cell,reading"]),
])
def test_a_bad_readings_file_is_refused_naming_file_row_and_field(tmp_path, text, words):
    path = tmp_path / "survey.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as error:
        build_scenario(ExperimentSpec.from_dict(small(survey={"readings": "survey.csv"}), base=tmp_path))
    message = str(error.value)
    assert str(path) in message
    for word in words:
        assert word in message, message


def test_lat_lon_readings_go_to_the_cell_whose_footprint_holds_them(tmp_path):
    from rocsafe_dbn.survey import SurveyPolygon, waypoint_grid

    # The source's rectangle, 23 m x 25 m spacing.
    polygon = SurveyPolygon.from_latlon([(53.2781933786, -9.0671226391), (53.2803800539, -9.067182416),
                                   (53.2804392784, -9.0611222377), (53.2782526061, -9.0610624609)])
    waypoints = waypoint_grid(polygon, 23.0, 25.0)
    grid = waypoints.to_grid()
    # Each waypoint moved 8 m east and 7 m south (inside its 12.5 m x 11.5 m half-footprint).
    picked = [0, 5, len(waypoints) - 1]
    x, y = waypoints.xy[picked].T
    lon, lat = waypoints.projection.to_lonlat(x + 8.0, y - 7.0)
    lines = ["lat,lon,reading"] + [f"{float(a)!r},{float(o)!r},{i % 2}" for i, (a, o) in enumerate(zip(lat, lon))]
    path = tmp_path / "flight.csv"
    path.write_text("\n".join(lines) + "\n")
    plan = read_survey_readings(path, grid, waypoints)
    assert plan.cells.tolist() == picked and plan.values.tolist() == [False, True, False]
    assert (plan.readers == -1).all()
    # 20 m west of the first waypoint (the lattice's south-west corner) is outside every
    # footprint (12.5 m east-west): refused by its row.
    lon, lat = waypoints.projection.to_lonlat(x[:1] - 20.0, y[:1])
    path.write_text(f"lat,lon,reading\n{float(lat[0])!r},{float(lon[0])!r},1\n")
    with pytest.raises(ValueError, match=r"flight.csv: row 2: lat,lon .* 20.0 m from the nearest"):
        read_survey_readings(path, grid, waypoints)


@pytest.mark.parametrize("data, words", [
    (small(survey={"first": True, "readings": "x.csv"}), ["survey.first", "survey.readings", "one of the two"]),
    (small(survey={"first": True}, world={"motion": "random_walk"}), ["[survey] first", "static target",
                                                                      "[world] motion"]),
    (small(survey={"first": True}, model={"motion": "random_walk"}), ["[survey] first", "[model]", "static"]),
    (small(survey={"first": True}, search={"method": "occupancy"}), ["[survey] first", "occupancy"]),
    (small(survey={"furst": True}), ["unknown key 'furst' in [survey]", "first, readings"]),
    (small(survey={"readings": "missing.csv"}), ["survey.readings: no file"]),
    (small(survey={"readings": "x.csv"}, search={"targets": 2}), ["[survey] readings", "at most one target"]),
])
def test_refusals_name_the_keys(tmp_path, data, words):
    (tmp_path / "x.csv").write_text("cell,reading\n0,1\n")
    with pytest.raises(ValueError) as error:
        build_scenario(ExperimentSpec.from_dict(data, base=tmp_path))
    for word in words:
        assert word in str(error.value), str(error.value)


def test_several_targets_after_the_survey_are_searched_sequentially():
    # Two targets: a cell the survey accepts is recorded and the search goes on from there.
    config = ExperimentSpec.from_dict(small(survey={"first": True}, search={"targets": 2,
                                                                           "strategy": "saccadic"},
                                            run={"runs": 200}))
    scenario = build_scenario(config)
    team = scenario.teams[0]
    loop = run_block(scenario, team, 0, 200, compiled=False)
    kernel = run_block(scenario, team, 0, 200)
    assert_same_block(kernel, loop)
    assert (loop.n_found <= 2).all() and loop.correct.any()


@pytest.mark.parametrize("path", ["/etc/hostname", "../../no/such.csv"])
def test_the_app_opens_no_survey_file_a_request_names(path):
    from rocsafe_dbn.app.work import InputError, check_request

    with pytest.raises(InputError, match="opens no file") as error:
        check_request({"config": {"survey": {"readings": path}}})
    assert error.value.field == "config.survey.readings"


def test_simulate_reports_the_survey_apart(tmp_path, capsys):
    import json

    from rocsafe_dbn.cli.main import main

    path = tmp_path / "survey.toml"
    path.write_text('[grid]\nrows = 3\ncols = 3\n[sensor]\nfpr = 0.05\nfnr = 0.1\n'
                    '[model]\nfpr = 0.05\nfnr = 0.1\np_present = 0.75\n[survey]\nfirst = true\n'
                    '[run]\nruns = 100\nseed = 11\n')
    assert main(["simulate", str(path)]) == 0
    text = capsys.readouterr().out
    assert "survey: 9 readings before the search (flown first in every run), not counted in TTD" in text
    assert main(["simulate", str(path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)["results"][0]
    assert summary["survey_readings"] == 9
    # The runs decided by the survey alone are those with no search reading.
    result = run_experiment(ExperimentSpec.load(path), progress=False)
    assert summary["survey_decided_rate"] == (result.records[0].arrays["ttd"] == 0).mean() > 0


def test_a_fleets_survey_plan_reads_every_cell_once_by_the_drone_whose_route_visits_it():
    from rocsafe_dbn.models.grid import Grid
    from rocsafe_dbn.simulation.survey_prior import planned_survey
    from rocsafe_dbn.spec.drones import DroneSpec

    grid = Grid.lattice(4, 5)
    drones = (DroneSpec(speed_m_s=5.0, sample_time_s=2.0), DroneSpec(speed_m_s=2.5, sample_time_s=2.0))
    plan, routes = planned_survey(grid, (20.0, 20.0), drones, depots=[0, 19])
    assert sorted(plan.cells.tolist()) == list(range(20))  # every cell once
    for k, route in enumerate(routes.routes):
        assert set(plan.cells[plan.readers == k].tolist()) == set(route.waypoints.tolist())
    assert plan.time_s == routes.longest_time_s == max(r.time_s for r in routes.routes)
    # At least the slower drone's hover on its cells plus a 20 m hop between each two of them.
    slow = int(np.sum(plan.readers == 1))
    assert plan.time_s >= slow * 2.0 + (slow - 1) * 20.0 / 2.5
