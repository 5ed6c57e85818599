"""Tests of rocsafe_dbn.simulation.scenario: the built scenario (docs/concepts/simulation.md).

What is checked: the engine, the kernels, the agent and the occupancy method import no
configuration module (an import walk over the package's source); every cross-field refusal
happens in build_scenario; a built scenario survives pickling (blocks run in other processes)
with the same results; the deprecated entry points still work and warn.
"""

from __future__ import annotations

import ast
import importlib.util
import pickle
from pathlib import Path

import numpy as np
import pytest
from records import assert_same_block

import rocsafe_dbn
from rocsafe_dbn.models import Grid, world_model
from rocsafe_dbn.models.sensors import SensorRates
from rocsafe_dbn.simulation import (
    Agent,
    World,
    build_scenario,
    config_from_dict,
    default_config,
    run_block,
    run_experiment,
)

PACKAGE = Path(rocsafe_dbn.__file__).parent
FORBIDDEN = ("rocsafe_dbn.simulation.config", "rocsafe_dbn.spec")
# The one known way through, not followed: the survey's route planner takes its drones as the
# drone file's record (spec.drones), and the sweep strategy's coverage path is the planner's
# nearest-neighbour path. The experiment configuration is not on that way.
KNOWN_EXCEPTION = "rocsafe_dbn.spec.drones"


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def _module_file(name: str) -> Path | None:
    spec = importlib.util.find_spec(name)
    return Path(spec.origin) if spec is not None and spec.origin else None


def imported_modules(name: str) -> set[str]:
    """The rocsafe_dbn modules that module ``name`` imports anywhere in its source (module level
    or inside functions): ``import X`` gives X, ``from X import Y`` gives X.Y when that is a
    module and X when Y is a name defined in X. Imports under ``if TYPE_CHECKING:`` are for the type checker only and never run,
    so they are not counted; nor are parent packages (importing ``a.b`` runs
    ``a/__init__.py``, which is not ``a.b``'s dependency)."""
    path = _module_file(name)
    assert path is not None, name
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                source = f"{base}.{node.module}" if node.module else base
            else:
                source = node.module or ""
            submodules = {f"{source}.{alias.name}" for alias in node.names
                          if _is_module(f"{source}.{alias.name}")}
            found.update(submodules)
            if len(submodules) < len(node.names):  # a name defined in ``source`` itself
                found.add(source)
    return {m for m in found if m.split(".")[0] == "rocsafe_dbn" and _is_module(m)}


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except the bodies of ``if TYPE_CHECKING:`` blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        yield node
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def forbidden_path(root: str) -> list[str] | None:
    """The chain of imports from ``root`` to a configuration module, or None (breadth first)."""
    parents: dict[str, str | None] = {root: None}
    queue = [root]
    while queue:
        current = queue.pop(0)
        if current == KNOWN_EXCEPTION:
            continue
        if current.startswith(FORBIDDEN):
            chain = [current]
            while parents[chain[-1]] is not None:
                chain.append(parents[chain[-1]])  # type: ignore[arg-type]
            return chain[::-1]
        for module in sorted(imported_modules(current)):
            if module not in parents:
                parents[module] = current
                queue.append(module)
    return None


def below_the_builder() -> list[str]:
    """The engine, the occupancy method, the agent and every kernel module: any module of
    ``simulation/`` whose name starts with ``compiled`` or that lives in ``simulation/kernels/``."""
    simulation = PACKAGE / "simulation"
    names = ["rocsafe_dbn.simulation.engine", "rocsafe_dbn.simulation.occupancy_engine",
             "rocsafe_dbn.simulation.agent"]
    for path in sorted(simulation.rglob("*.py")):
        relative = path.relative_to(simulation)
        if relative.name.startswith("compiled") or relative.parts[0] == "kernels":
            parts = relative.with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            names.append(".".join(("rocsafe_dbn", "simulation", *parts)))
    return names


def test_the_walk_covers_the_kernels():
    names = below_the_builder()
    assert any("compiled" in n or ".kernels" in n for n in names)


def test_the_walk_skips_type_checking_blocks_only():
    tree = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import a\n"
                     "else:\n    import b\ndef f():\n    import c\n")
    names = {alias.name for node in _runtime_nodes(tree) if isinstance(node, ast.Import)
             for alias in node.names}
    assert names == {"b", "c"}


def test_the_walk_finds_the_configuration_where_it_is_imported():
    # A positive control: the builder imports the configuration, and the runner reaches it
    # through the builder, so the walk must report both.
    assert forbidden_path("rocsafe_dbn.simulation.scenario")[-1] == "rocsafe_dbn.simulation.config"
    chain = forbidden_path("rocsafe_dbn.simulation.runner")
    assert chain is not None and chain[-1].startswith(FORBIDDEN)


@pytest.mark.parametrize("module", below_the_builder())
def test_nothing_below_the_builder_imports_the_configuration(module):
    assert forbidden_path(module) is None


def test_the_known_exception_is_only_the_drone_record():
    # The walk does not follow it, so follow it here: the drone record reaches neither the
    # experiment configuration nor the simulation package.
    reached, queue = {KNOWN_EXCEPTION}, [KNOWN_EXCEPTION]
    while queue:
        for module in imported_modules(queue.pop()) - reached:
            reached.add(module)
            queue.append(module)
    assert reached - {KNOWN_EXCEPTION}  # it does import something (the walk really ran)
    assert not [m for m in reached if m.startswith(("rocsafe_dbn.simulation",
                                                    "rocsafe_dbn.spec.experiment",
                                                    "rocsafe_dbn.spec.study"))]


def small(**sections):
    base = {"grid": {"rows": 4, "cols": 4}, "search": {"strategy": ["saccadic", "sweep"]},
            "run": {"runs": 60, "block_size": 30}}
    return config_from_dict({**base, **sections})


def test_a_pickled_scenario_runs_the_same_blocks():
    scenario = build_scenario(small())
    copy = pickle.loads(pickle.dumps(scenario))
    for team in scenario.teams:
        assert_same_block(run_block(scenario, team, 1, 30), run_block(copy, team, 1, 30))


def test_the_scenario_holds_what_the_configuration_says():
    config = small(sprt={"alpha": 0.05, "beta": 0.2}, model={"p_present": 0.3},
                   comms={"model": "inverse_distance", "range": 2.5})
    scenario = build_scenario(config)
    assert [t.label for t in scenario.teams] == ["saccadic", "sweep"]
    assert set(scenario.strategies) == {t.strategies[0] for t in scenario.teams}
    assert (scenario.sprt.alpha, scenario.sprt.beta) == (0.05, 0.2)
    assert scenario.prior.p_present == 0.3 and scenario.comms.range == 2.5
    assert (scenario.run.runs, scenario.run.block_size) == (60, 30)
    assert scenario.fingerprint == config.fingerprint() and scenario.settings == config.to_dict()
    # The teams share one sensor, so one set of models serves both.
    assert scenario.models[0] is scenario.models[1]
    # p_present 0.3 over 16 cells: 0.3 / 16 per cell, 0.7 on absent (by hand).
    np.testing.assert_allclose(scenario.models[0].target_priors[0], [0.3 / 16] * 16 + [0.7])


def test_a_team_not_in_the_scenario_is_named():
    scenario = build_scenario(small())
    with pytest.raises(ValueError, match="no team 'random'.*saccadic, sweep"):
        scenario.team("random")


@pytest.mark.parametrize("sections, message", [
    ({"world": {"motion": "random_walk"}, "model": {"motion": "random_walk", "filter": "exact"},
      "search": {"agents": 2, "strategy": "saccadic"},
      "comms": {"model": "inverse_distance", "range": 3.0}}, "perfect"),
    ({"search": {"method": "occupancy"}, "world": {"motion": "random_walk"}}, "static target"),
    ({"search": {"method": "occupancy", "agents": 2},
      "comms": {"model": "inverse_distance", "range": 3.0}}, "perfect"),
])
def test_contradictions_are_refused_when_the_scenario_is_built(sections, message):
    with pytest.raises(ValueError, match=message):
        build_scenario(small(**sections))


def test_a_model_file_that_does_not_fit_is_refused_when_built(tmp_path):
    world_model(Grid.lattice(3, 3), [SensorRates(0.2, 0.15)], 1).save(tmp_path / "w.json")
    other_grid = config_from_dict({"grid": {"rows": 4, "cols": 4}, "world": {"file": "w.json"}},
                                  base=tmp_path)
    with pytest.raises(ValueError, match="different grids"):
        build_scenario(other_grid)
    two = config_from_dict({"grid": {"rows": 3, "cols": 3}, "world": {"file": "w.json"},
                            "search": {"agents": 2}}, base=tmp_path)
    with pytest.raises(ValueError, match="declares 1 agent.*the team has 2"):
        build_scenario(two)
    (tmp_path / "bad.json").write_text("{}")
    bad = config_from_dict({"grid": {"rows": 3, "cols": 3}, "model": {"file": "bad.json"}},
                           base=tmp_path)
    with pytest.raises(ValueError, match="model.file"):
        build_scenario(bad)


def test_run_experiment_takes_a_scenario_or_a_configuration():
    config = small()
    a = run_experiment(config, progress=False)
    b = run_experiment(build_scenario(config), progress=False)
    assert [s.to_json() for s in a.summaries] == [s.to_json() for s in b.summaries]
    assert a.scenario.fingerprint == config.fingerprint()


def test_the_deprecated_entry_points_warn_and_agree():
    from rocsafe_dbn.simulation import agent as agent_module
    from rocsafe_dbn.simulation import scenario as scenario_module
    from rocsafe_dbn.simulation import team as team_module

    config = default_config()
    scenario = build_scenario(config)
    with pytest.warns(DeprecationWarning, match="Agent.from_scenario"):
        old = agent_module.agent_from_config(config, "saccadic")
    new = Agent.from_scenario(scenario, "saccadic")
    assert old.max_targets == new.max_targets and old.sprt == new.sprt
    np.testing.assert_array_equal(old.new_filter(0).belief, new.new_filter(0).belief)
    old_sensor, new_sensor = (a.model.transition_cpd("SensorReading") for a in (old, new))
    assert (old_sensor.fpr, old_sensor.fnr) == (new_sensor.fpr, new_sensor.fnr) == (0.2, 0.15)
    with pytest.warns(DeprecationWarning, match="World.from_scenario"):
        world = agent_module.world_from_config(config)
    assert world.grid.n_cells == World.from_scenario(scenario).grid.n_cells == 100
    with pytest.warns(DeprecationWarning, match="models_of"):
        models = scenario_module.search_models(config, scenario.teams[0])
    assert models.filter is scenario.models[0].filter
    with pytest.warns(DeprecationWarning, match="moved to rocsafe_dbn.simulation.scenario.teams"):
        teams = team_module.teams
    assert [t.label for t in teams(config)] == [t.label for t in scenario.teams]
    result = run_experiment(small(), progress=False)
    with pytest.warns(DeprecationWarning, match="ExperimentResult.scenario"):
        assert result.config == small()
