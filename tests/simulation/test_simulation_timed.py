"""Tests of the search in seconds (rocsafe_dbn.simulation.timed, the [grid] spacing_m and
[[drone]] keys, the scene of the scenario).

What is checked, against what:
- one drone, no battery, 10 x 10 cells 20 m apart, 5 m/s, 2 s a reading, depot 0: the engine's
  mean time (s) and mean readings agree, within 3 SE + 5 %, with a reference written here (a
  plain per-run loop with its own flight times and the SPRT on the static target's closed-form
  posterior), for saccadic and random;
- event times, air time, recharges and sorties of a sweep on a 1 x 3 grid, worked by hand;
- batteries (flight_time_s = 120, recharge_time_s = 60): every sortie within the charge, some
  recharges, and no sooner than without the battery, for every strategy;
- two drones of different speeds finish sooner than the slower alone; readings are taken in
  time order (ties to the lower drone) and shared: the team's belief after five readings is the
  closed-form posterior of those readings, each with its reader's rates;
- the keys: defaults unchanged without them (the store key of the default experiment), the
  refusals naming the keys.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_experiment
from rocsafe_dbn.simulation.engine import SNAPSHOT_STEPS, SearchLoop, search_loop
from rocsafe_dbn.simulation.timed import TimedEvent, run_timed_block
from rocsafe_dbn.spec import ExperimentSpec

FPR, FNR = 0.2, 0.15
ALPHA, BETA = 0.1, 0.15


def scene_config(drones: list[dict], strategies: list[str], runs: int, **sections: dict) -> dict:
    """A 10 x 10 lattice 20 m apart searched by ``drones`` (as [[drone]] tables)."""
    config: dict = {"grid": {"rows": 10, "cols": 10, "spacing_m": 20.0},
                    "drone": drones, "search": {"strategy": strategies},
                    "run": {"runs": runs, "seed": 11, "block_size": 100}}
    for key, value in sections.items():
        config[key] = {**config.get(key, {}), **value}
    return config


# -- the reference: one drone, no battery, its own flight times and closed-form posterior ------


def reference_search(strategy: str, rng: np.random.Generator, rows: int = 10, cols: int = 10,
                     spacing: float = 20.0, speed: float = 5.0, hover: float = 2.0,
                     climb: float = 10.0, p_present: float = 0.5) -> tuple[int, float]:
    """One search by the rules of the search in seconds: on the ground at cell 0 at clock 0, a
    climb (30 m at 3 m/s = 10 s) at take-off, then per reading the straight flight at ``speed``
    and ``hover`` seconds; the SPRT on the posterior odds of presence after every reading.
    Returns (readings, seconds) at the decision.

    The static target's posterior in closed form: with ``ones[i]``/``zeros[i]`` the readings of
    1 and 0 at cell i and ``Z1``/``Z0`` their totals, P(target at i | e) is proportional to
    (p/n) (1-fnr)^ones_i fnr^zeros_i fpr^(Z1-ones_i) (1-fpr)^(Z0-zeros_i), and P(absent | e) to
    (1-p) fpr^Z1 (1-fpr)^Z0.
    """
    n = rows * cols
    cell_rc = np.array([(r, c) for r in range(rows) for c in range(cols)], dtype=float)
    target = int(rng.integers(n))  # the world's one target, uniform over the cells
    ones, zeros = np.zeros(n), np.zeros(n)
    upper, lower = math.log((1 - BETA) / ALPHA), math.log(BETA / (1 - ALPHA))
    position, clock, readings = 0, climb, 0
    log_cells = np.full(n, math.log(p_present / n))  # no reading yet
    while True:
        if strategy == "saccadic":  # the most probable cell; ties: nearest, then at random
            best = log_cells >= log_cells.max() - 1e-9
            far = np.hypot(*(cell_rc - cell_rc[position]).T)
            near = best & (far <= far[best].min() + 1e-9)
            cell = int(rng.choice(np.flatnonzero(near)))
        else:
            cell = int(rng.integers(n))
        clock += math.dist(cell_rc[position] * spacing, cell_rc[cell] * spacing) / speed + hover
        position = cell
        reading = rng.random() < ((1 - FNR) if cell == target else FPR)
        ones[cell] += reading
        zeros[cell] += not reading
        readings += 1
        z1, z0 = ones.sum(), zeros.sum()
        log_cells = (math.log(p_present / n) + ones * math.log(1 - FNR) + zeros * math.log(FNR)
                     + (z1 - ones) * math.log(FPR) + (z0 - zeros) * math.log(1 - FPR))
        log_absent = math.log(1 - p_present) + z1 * math.log(FPR) + z0 * math.log(1 - FPR)
        top = log_cells.max()
        log_odds = top + math.log(np.exp(log_cells - top).sum()) - log_absent
        if log_odds >= upper or log_odds <= lower:
            return readings, clock


def within(engine: np.ndarray, reference: np.ndarray) -> tuple[float, float, float]:
    """(difference of means, allowed: 3 SE of the difference + 5 % of the reference mean)."""
    se = math.sqrt(engine.var(ddof=1) / len(engine) + reference.var(ddof=1) / len(reference))
    return abs(engine.mean() - reference.mean()), 3 * se + 0.05 * reference.mean(), se


@pytest.mark.parametrize(("strategy", "runs"), [("saccadic", 300), ("random", 150)])
def test_one_drone_agrees_with_the_reference(strategy, runs):
    config = scene_config([{"speed_m_s": 5.0, "sample_time_s": 2.0, "depot": 0}], [strategy], runs)
    result = run_experiment(config_from_dict(config), progress=False)
    assert result.loop_names() == {strategy: SearchLoop.TIMED.value}
    a = result.records[0].arrays
    rng = np.random.default_rng(2024)
    reference = np.array([reference_search(strategy, rng) for _ in range(runs)])
    for engine, ref in ((a["ttd"].astype(float), reference[:, 0]), (a["time_s"], reference[:, 1])):
        gap, allowed, _ = within(engine, ref)
        assert gap <= allowed, (strategy, engine.mean(), ref.mean(), allowed)
    summary = result.summaries[0]
    assert summary.mean_time_s == pytest.approx(a["time_s"].mean())
    # One drone and no battery: its air time is the whole time, it never recharges.
    assert summary.mean_air_time_s == pytest.approx(summary.mean_time_s)
    assert summary.mean_recharges == 0.0


# -- event times worked by hand ----------------------------------------------------------------


def line_config(drones: list[dict], runs: int = 4, max_steps: int = 6, **extra: dict) -> dict:
    """A 1 x 3 row of cells 10 m apart, swept; the SPRT's bounds so tight that no search stops
    before ``max_steps`` readings (every run is cut short there)."""
    config: dict = {"grid": {"rows": 1, "cols": 3, "spacing_m": 10.0}, "drone": drones,
                    "search": {"strategy": "sweep"}, "sprt": {"alpha": 1e-9, "beta": 1e-9},
                    "run": {"runs": runs, "seed": 3, "max_steps": max_steps}}
    config.update(extra)
    return config


# 3 m altitude: 1 s climb at 3 m/s, 3 s descent at 1 m/s; 10 m hops at 5 m/s: 2 s; hover 1 s.
FAST = {"speed_m_s": 5.0, "sample_time_s": 1.0, "altitude_m": 3.0, "climb_rate_m_s": 3.0,
        "descent_rate_m_s": 1.0, "depot": 0}


def events_of(config: dict) -> tuple[list[TimedEvent], object]:
    scenario = build_scenario(config_from_dict(config))
    seen: list[TimedEvent] = []
    result = run_timed_block(scenario, scenario.teams[0], 0, scenario.run.runs, observer=seen.append)
    return seen, result


def run0(events: list[TimedEvent]) -> list[tuple[int, float, int]]:
    """(drone, time, cell) of run 0's readings in the order the loop took them."""
    out = []
    for e in events:
        for r, a, t, c in zip(e.runs, e.drones, e.times, e.cells):
            if r == 0:
                out.append((int(a), float(t), int(c)))
    return out


def test_a_sweep_without_battery_by_hand():
    # Sweep cycle 0 1 2 1 0 1 ..., joined at the depot (cell 0). Reading ends: climb 1 + hover 1
    # = 2; then 2 s flight + 1 s hover each: 5, 8, 11, 14, 17.
    events, result = events_of(line_config([FAST]))
    assert run0(events) == [(0, 2.0, 0), (0, 5.0, 1), (0, 8.0, 2), (0, 11.0, 1), (0, 14.0, 0),
                            (0, 17.0, 1)]
    assert result.truncated.all() and (result.ttd == 6).all()
    assert result.time_s == pytest.approx(17.0)
    assert result.air_time_s == pytest.approx(17.0)
    assert (result.recharges == 0).all()


def test_a_sweep_with_battery_by_hand():
    # flight_time_s 20: 19 s usable above the 5 % reserve; recharge 10 s.
    # Each reading needs its flight + hover + the way home (10 m per hop back, 2 s a hop) + the
    # 3 s descent to fit what is left:
    #   cell 0: 1 + 0 + 1 + 0 + 3 = 5 <= 19, ends t=2, 17 left
    #   cell 1: 2 + 1 + 2 + 3 = 8 <= 17, t=5, 14 left;  cell 2: 2 + 1 + 4 + 3 = 10 <= 14, t=8, 11 left
    #   cell 1: 8 <= 11, t=11, 8 left;  cell 0: 2 + 1 + 0 + 3 = 6 <= 8, t=14, 5 left
    #   cell 1: 8 > 5: home (already over the depot: 0 s) and land (3 s) by t=17, recharge to
    #   t=27 (sortie: 2+3+3+3+3+3 = 17 s of air); then climb 1 + 2 + hover 1: cell 1 at t=31.
    drone = {**FAST, "flight_time_s": 20.0, "recharge_time_s": 10.0}
    events, result = events_of(line_config([drone]))
    assert run0(events) == [(0, 2.0, 0), (0, 5.0, 1), (0, 8.0, 2), (0, 11.0, 1), (0, 14.0, 0),
                            (0, 31.0, 1)]
    assert result.time_s == pytest.approx(31.0)
    assert result.air_time_s == pytest.approx(17.0 + 4.0)
    assert (result.recharges == 1).all()
    assert result.max_sortie_air_s == pytest.approx(17.0)


def test_two_drones_read_in_time_order_and_share():
    # Drone 0 at 5 m/s, drone 1 at 2.5 m/s (4 s a hop), both from cell 0. Two sweepers are
    # spaced half the cycle (0 1 2 1) apart: drone 1 starts at cycle index 2 (cell 2).
    # Drone 0 reads at 2 (cell 0), 5 (1), 8 (2), 11 (1), 14 (0), 17 (1), 20 (2);
    # drone 1 at 1 + 8 + 1 = 10 (cell 2), 15 (1), 20 (0). At t=20 the lower index goes first.
    slow = {**FAST, "speed_m_s": 2.5}
    config = line_config([FAST, slow], max_steps=10,
                         agent=[{"fpr": 0.1, "fnr": 0.3}, {"fpr": 0.25, "fnr": 0.05}])
    events, result = events_of(config)
    assert run0(events) == [(0, 2.0, 0), (0, 5.0, 1), (0, 8.0, 2), (1, 10.0, 2), (0, 11.0, 1),
                            (0, 14.0, 0), (1, 15.0, 1), (0, 17.0, 1), (0, 20.0, 2),
                            (1, 20.0, 0)]
    # Shared at once, with the reader's rates: the belief after 5 readings (a snapshot) is the
    # closed-form posterior of those 5 readings (uniform prior, p_present 0.5, 3 cells).
    rates = [(0.1, 0.3), (0.25, 0.05)]
    first = [(int(a), int(c), int(v)) for e in events
             for r, a, c, v in zip(e.runs, e.drones, e.cells, e.values) if r == 0][:5]
    weights = np.array([0.5 / 3] * 3 + [0.5])
    for a, c, v in first:
        fpr, fnr = rates[a]
        hit = (1 - fnr) if v else fnr
        miss = fpr if v else 1 - fpr
        weights *= np.where(np.arange(4) == c, hit, miss)
    step = SNAPSHOT_STEPS.index(5)
    np.testing.assert_allclose(result.snapshots[step], weights / weights.sum(), rtol=1e-9)


def test_two_drones_of_different_speeds_finish_sooner_than_the_slower_alone():
    fast, slow = {"speed_m_s": 8.0}, {"speed_m_s": 3.0}
    both = run_experiment(config_from_dict(scene_config([fast, slow], ["saccadic"], 200)),
                          progress=False).summaries[0]
    alone = run_experiment(config_from_dict(scene_config([slow], ["saccadic"], 200)),
                           progress=False).summaries[0]
    se = math.hypot(both.sd_time_s, alone.sd_time_s) / math.sqrt(200)
    assert both.mean_time_s + 3 * se < alone.mean_time_s, (both.mean_time_s, alone.mean_time_s)


# -- batteries ---------------------------------------------------------------------------------

STRATEGIES = ["random", "sweep", "epsilon_greedy", "saccadic", "cost_weighted"]


def test_batteries_recharge_and_cost_time_for_every_strategy():
    # altitude 0: the rules (no take-off or landing legs); the far corner is then
    # 2 * 9 * sqrt(2) * 20 m / 5 m/s + 2 s = 103.8 s away and back, within 0.95 * 120 = 114 s.
    drone = {"speed_m_s": 5.0, "sample_time_s": 2.0, "altitude_m": 0.0}
    battery = {**drone, "flight_time_s": 120.0, "recharge_time_s": 60.0}
    with_battery = run_experiment(config_from_dict(scene_config([battery], STRATEGIES, 60)),
                                  progress=False)
    without = run_experiment(config_from_dict(scene_config([drone], STRATEGIES, 60)),
                             progress=False)
    for s, free in zip(with_battery.summaries, without.summaries, strict=True):
        assert s.max_sortie_air_time_s <= 120.0, s.strategy
        assert s.mean_recharges > 0, s.strategy
        assert s.mean_time_s >= free.mean_time_s, s.strategy
        assert free.mean_recharges == 0
    for record in with_battery.records:
        assert (record.arrays["max_sortie_air_s"] <= 0.95 * 120.0 + 1e-9).all()


def test_a_cell_out_of_reach_is_refused():
    # With the default 30 m altitude a sortie also climbs 10 s and lands 30 s: the far corner
    # needs 143.8 s > 114 s.
    config = scene_config([{"flight_time_s": 120.0, "recharge_time_s": 60.0}], ["saccadic"], 10)
    with pytest.raises(ValueError, match=r"drone 1 cannot reach cell .*drone 1.flight_time_s = 120"):
        build_scenario(config_from_dict(config))


def test_a_low_initial_charge_recharges_first():
    drone = {**FAST, "flight_time_s": 20.0, "recharge_time_s": 10.0, "initial_charge": 0.2}
    # 0.2 - 0.05 = 0.15 of 20 s = 3 s usable < the 5 s the first reading needs: recharge first
    # (10 s on the ground), then the readings of the full battery, 10 s later than without.
    events, result = events_of(line_config([drone], max_steps=3))
    assert run0(events) == [(0, 12.0, 0), (0, 15.0, 1), (0, 18.0, 2)]
    assert (result.recharges == 1).all()


# -- the keys ----------------------------------------------------------------------------------


def test_without_the_keys_nothing_changes():
    spec = ExperimentSpec()
    assert "drone" not in spec.to_dict() and "spacing_m" not in spec.to_dict()["grid"]
    # The default experiment's store key, as the toolkit wrote it before these keys existed.
    assert spec.fingerprint() == "9c4d472b8ae3"
    scenario = build_scenario(spec)
    assert scenario.scene is None
    assert search_loop(scenario, scenario.teams[0]) is not SearchLoop.TIMED


def test_the_scene_of_the_scenario():
    config = scene_config([{"speed_m_s": 4.0, "depot": 11}, {"depot": 99}], ["saccadic"], 10,
                          grid={"spacing_m": [10.0, 25.0]})
    spec = config_from_dict(config)
    assert spec.search.agents == 2  # set from the drones
    scene = build_scenario(spec).scene
    assert scene is not None
    np.testing.assert_array_equal(scene.depots, [11, 99])
    # Cell 11 is row 1, column 1: 10 m north, 25 m east.
    np.testing.assert_allclose(scene.xy_m[11], [10.0, 25.0])
    np.testing.assert_allclose(scene.speed_m_s, [4.0, 5.0])
    assert build_scenario(spec).teams[0].starts.tolist() == [11, 99]
    again = config_from_dict(spec.to_dict())
    assert again.fingerprint() == spec.fingerprint() != ExperimentSpec().fingerprint()


@pytest.mark.parametrize(("change", "message"), [
    ({"search": {"agents": 3}}, r"search.agents = 3 but 2 \[\[drone\]\] tables"),
    ({"drone": [{}], "search": {"agents": 2}}, r"search.agents = 2 but 1 \[\[drone\]\] table \("),
    ({"drone": [{}], "agent": [{}, {}]}, r"2 \[\[agent\]\] tables but 1 \[\[drone\]\] table \("),
    ({"grid": {"spacing_m": None}}, r"\[\[drone\]\] tables but no grid.spacing_m"),
    ({"drone": []}, r"grid.spacing_m is set but there are no \[\[drone\]\] tables"),
    ({"drone": [{"depot": 100}, {}]}, r"drone 1.depot = 100 is outside the grid's 100 cells"),
    ({"drone": [{}, {"speed_m_s": 0.0}]}, r"drone 2.speed_m_s must be positive"),
    ({"drone": [{}, {"speeds": 1.0}]}, r"unknown key 'speeds' in \[drone 2\]"),
    ({"grid": {"spacing_m": [20.0]}}, r"grid.spacing_m must be a positive number of metres"),
    ({"agent": [{}, {"start": [1, 1]}]}, r"agent 2.start is set, but each drone starts at its depot"),
])
def test_bad_scene_keys_are_refused(change, message):
    config = scene_config([{}, {}], ["saccadic"], 10)
    for key, value in change.items():
        if key in ("drone", "agent"):
            config[key] = value
        elif value.get("spacing_m", 0) is None:
            del config[key]["spacing_m"]
        else:
            config[key] = {**config[key], **value}
    with pytest.raises(ValueError, match=message):
        config_from_dict(config)


@pytest.mark.parametrize(("change", "message"), [
    ({"comms": {"model": "inverse_distance"}}, r"perfect comms.*inverse_distance"),
    ({"search": {"method": "occupancy"}}, r"sequential method.*occupancy"),
    ({"world": {"motion": "random_walk"}}, r"static target .* moving target"),
    ({"model": {"filter": "exact"}}, r"static target on the grid fast path"),
])
def test_what_the_timed_loop_does_not_run_is_refused(change, message):
    config = scene_config([{}, {}], ["saccadic"], 10)
    for key, value in change.items():
        config[key] = {**config.get(key, {}), **value}
    with pytest.raises(ValueError, match=message):
        build_scenario(config_from_dict(config))


# -- records, store, report ------------------------------------------------------------------


def test_the_store_workers_and_report_keep_the_times(tmp_path):
    from rocsafe_dbn.simulation.report import markdown_table, text_table, write_csv, write_figures

    config = config_from_dict(scene_config([{}, {"speed_m_s": 3.0}], ["saccadic", "sweep"], 60,
                                           run={"block_size": 30}))
    first = run_experiment(config, out=tmp_path, progress=False)
    again = run_experiment(config, out=tmp_path, progress=False)  # every block from the store
    spread = run_experiment(config, workers=2, progress=False)  # blocks in worker processes
    assert again.loaded_blocks == 4 and again.simulated_blocks == 0
    for other in (again, spread):
        for a, b in zip(first.records, other.records, strict=True):
            assert set(a.arrays) == set(b.arrays) and "time_s" in a.arrays
            for key in a.arrays:
                np.testing.assert_array_equal(a.arrays[key], b.arrays[key])
    table = text_table(first)
    assert "mean time" in table and "(s)" in table and "timed event loop" in table
    assert "mean time (s)" in markdown_table(first)
    write_csv(first, tmp_path / "table.csv")
    header = (tmp_path / "table.csv").read_text().splitlines()[0].split(",")
    assert header[-5:] == ["mean_time_s", "sd_time_s", "mean_air_time_s", "mean_recharges",
                           "max_sortie_air_time_s"]
    names = {p.name for p in write_figures(first, tmp_path / "figures")}
    assert {"time_histograms.png", "seconds_vs_readings.png", "ttd_histograms.png"} <= names
    summary = first.summaries[0].to_json()
    assert summary["mean_time_s"] == pytest.approx(first.records[0].arrays["time_s"].mean())
    # A search in readings reports none of them.
    plain = run_experiment(config_from_dict({"run": {"runs": 20}}), progress=False)
    assert "mean_time_s" not in plain.summaries[0].to_json()
    assert "mean time" not in text_table(plain)
    # ... and its figures in seconds say so rather than fail on a missing value.
    from rocsafe_dbn.plotting import seconds_vs_readings, time_histograms

    with pytest.raises(ValueError, match=r"seconds_vs_readings needs .* search in seconds"):
        seconds_vs_readings(plain.summaries)
    with pytest.raises(ValueError, match=r"time_histograms needs .*counted in readings"):
        time_histograms(plain.records)


def test_simulate_json_shows_the_times(tmp_path, capsys):
    import json

    from rocsafe_dbn.cli.main import main

    path = tmp_path / "scene.toml"
    path.write_text('[grid]\nrows = 4\ncols = 4\nspacing_m = [10, 20]\n'
                    '[[drone]]\nspeed_m_s = 4.0\n[[drone]]\ndepot = 15\n'
                    '[search]\nstrategy = ["saccadic", "information_rate"]\n', encoding="utf-8")
    assert main(["simulate", str(path), "--runs", "20", "--json", "--no-store"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["loops"] == {"saccadic": "timed event loop",
                                 "information_rate": "timed event loop"}
    for row in document["results"]:
        assert row["mean_time_s"] > 0 and row["mean_air_time_s"] >= row["mean_time_s"]
        assert row["mean_recharges"] == 0
