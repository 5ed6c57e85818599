"""Which implementation simulates a block: ``search_loop`` names it, ``run_block`` runs it, and
``simulate`` prints it per team (table footer and ``--json``)."""

import json

import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.simulation import (
    build_scenario,
    config_from_dict,
    engine,
    kernels,
    occupancy_engine,
)
from rocsafe_dbn.simulation.engine import SearchLoop, run_block, search_loop
from rocsafe_dbn.simulation.kernels import occupancy as occupancy_kernel

SMALL = {"grid": {"rows": 3, "cols": 3}, "run": {"runs": 20, "block_size": 20, "seed": 3}}
MOVING = {"world": {"motion": "random_walk", "stay": 0.9},
          "model": {"motion": "random_walk", "stay": 0.9}}

# (configuration sections, compiled, the loop expected from docs/performance.md's table)
CASES = {
    "static target, binary detector": ({}, True, SearchLoop.KERNEL),
    "static target, kernel turned off": ({}, False, SearchLoop.STATIC_TARGET),
    "moving target, filter auto": (MOVING, True, SearchLoop.KERNEL),
    "moving target, exact filter asked for": (
        {**MOVING, "model": {**MOVING["model"], "filter": "exact"}}, True, SearchLoop.EXACT),
    "moving target, kernel turned off": (MOVING, False, SearchLoop.EXACT),
    "particle filter asked for": (
        {**MOVING, "model": {**MOVING["model"], "filter": "particle", "particles": 30}}, True,
        SearchLoop.PARTICLE),
    # The occupancy method is lowered to its kernel since it has one (it was OCCUPANCY).
    "occupancy method": ({"search": {"method": "occupancy"}}, True, SearchLoop.OCCUPANCY_KERNEL),
    "occupancy method, kernel turned off": ({"search": {"method": "occupancy"}}, False,
                                            SearchLoop.OCCUPANCY),
}


@pytest.fixture
def ran(monkeypatch):
    """Records which implementation actually ran: the kernel's driver, the occupancy engine,
    or the beliefs the vectorised loop was given."""
    seen: list[str] = []

    def spy(name, target, attribute):
        original = getattr(target, attribute)

        def wrapper(*args, **kwargs):
            seen.append(name)
            return original(*args, **kwargs)

        monkeypatch.setattr(target, attribute, wrapper)

    spy("kernel", kernels, "run_search")
    spy("occupancy", occupancy_engine, "run_occupancy_block")
    spy("occupancy kernel", occupancy_kernel, "run_occupancy_search")
    spy("static", engine, "StaticTargetBeliefs")
    spy("exact", engine, "ExactBeliefs")
    spy("particle", engine, "ParticleBeliefs")
    return seen


# What each loop leaves in ``ran``: the kernel's beliefs are the grid filter's, lowered.
TRACES = {SearchLoop.KERNEL: ["static", "kernel"], SearchLoop.STATIC_TARGET: ["static"],
          SearchLoop.EXACT: ["exact"], SearchLoop.PARTICLE: ["particle"],
          SearchLoop.OCCUPANCY: ["occupancy"],
          SearchLoop.OCCUPANCY_KERNEL: ["occupancy", "occupancy kernel"]}


@pytest.mark.parametrize("case", list(CASES))
def test_the_named_loop_is_the_one_that_runs(case, ran):
    sections, compiled, expected = CASES[case]
    raw = {**SMALL, "search": {"strategy": "saccadic"}}
    for section, values in sections.items():
        raw[section] = {**raw.get(section, {}), **values}
    scenario = build_scenario(config_from_dict(raw))
    team = scenario.teams[0]
    assert search_loop(scenario, team, compiled=compiled) is expected
    run_block(scenario, team, 0, 20, compiled=compiled)
    assert ran == TRACES[expected]


def test_an_observer_keeps_the_search_on_the_vectorised_loop(ran):
    scenario = build_scenario(config_from_dict(SMALL))
    run_block(scenario, scenario.teams[0], 0, 5, observer=lambda view: None)
    assert ran == ["static"]


def test_simulate_names_the_loop_of_every_team(tmp_path, capsys):
    static, moving = tmp_path / "static.toml", tmp_path / "moving.toml"
    common = '[grid]\nrows = 3\ncols = 3\n[run]\nruns = 10\nblock_size = 10\n'
    static.write_text(common + '[search]\nstrategy = ["random", "saccadic"]\n')
    moving.write_text(common + '[world]\nmotion = "random_walk"\n'
                      '[model]\nmotion = "random_walk"\nfilter = "exact"\n')
    assert main(["simulate", str(static), "--no-store", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert [r["strategy"] for r in document["results"]] == ["random", "saccadic"]
    assert document["loops"] == {"random": "compiled kernel", "saccadic": "compiled kernel"}

    assert main(["simulate", str(moving), "--no-store", "--no-plots"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert "loop: random: batched exact filter" in table  # the default strategy
