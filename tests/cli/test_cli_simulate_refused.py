"""A refused ``rocsafe-dbn simulate`` writes nothing and shows no progress bar.

The scenario is built (every cross-field check) before the result store is created and before
the progress bar is drawn, so a refusal leaves no ``<out>/<fingerprint>/`` folder, no
``config.json``, and no ``--out`` folder at all when there was none.
"""

from __future__ import annotations

import json

import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.models import Grid, grid_search_model, world_model
from rocsafe_dbn.models.sensors import BinarySensor, SensorRates

SMALL = '[grid]\nrows = 3\ncols = 3\n[run]\nruns = 20\nblock_size = 10\n'


def refused(tmp_path, capsys, toml: str) -> str:
    """Run simulate on ``toml`` with ``--out`` a folder that does not exist; return stderr."""
    config = tmp_path / "experiment.toml"
    config.write_text(toml)
    out = tmp_path / "results"
    code = main(["simulate", str(config), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert not out.exists(), sorted(p.name for p in out.rglob("*"))
    # tqdm draws "blocks:  0%|" on stderr; a refusal prints one error line and nothing else.
    assert "blocks" not in captured.err and "%|" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rocsafe-dbn simulate: error: "), captured.err
    assert captured.out == ""
    return lines[0]


def test_moving_target_with_lossy_comms(tmp_path, capsys):
    line = refused(tmp_path, capsys, SMALL + (
        # The exact filter asked for: the compiled kernel (which runs this with the fast
        # filter) is not used, and the exact filter's loop cannot apply late readings.
        '[world]\nmotion = "random_walk"\n[model]\nmotion = "random_walk"\nfilter = "exact"\n'
        '[search]\nagents = 2\nstrategy = "saccadic"\n'
        '[comms]\nmodel = "inverse_distance"\nrange = 3.0\n'))
    assert "perfect" in line


def test_occupancy_on_a_moving_target(tmp_path, capsys):
    line = refused(tmp_path, capsys, SMALL + (
        '[world]\nmotion = "random_walk"\n[search]\nmethod = "occupancy"\n'))
    assert "static target" in line


def test_occupancy_with_lossy_comms(tmp_path, capsys):
    line = refused(tmp_path, capsys, SMALL + (
        '[search]\nmethod = "occupancy"\nagents = 2\n'
        '[comms]\nmodel = "inverse_distance"\nrange = 3.0\n'))
    assert "perfect" in line


@pytest.mark.parametrize("content, message", [
    ("{}", "is not a model file"),
    # A declared model with no hypothesis and no layout: not a search model.
    ("no_hypothesis", "is not a search model"),
    # A two-agent world model given as the agents' model.
    ("two_agents", "declares 2 agent"),
])
def test_a_bad_model_file(tmp_path, capsys, content, message):
    path = tmp_path / "model.json"
    if content == "no_hypothesis":
        model = grid_search_model(Grid.lattice(3, 3), [BinarySensor(0.2, 0.15)], 0.5)
        data = model.to_dict()
        data.pop("hypothesis", None)
        data.pop("layout", None)
        path.write_text(json.dumps(data))
    elif content == "two_agents":
        world_model(Grid.lattice(3, 3), [SensorRates(0.2, 0.15)] * 2, 1).save(path)
    else:
        path.write_text(content)
    line = refused(tmp_path, capsys, SMALL + '[model]\nfile = "model.json"\n')
    assert "model.file" in line and message in line


def test_a_world_on_another_grid(tmp_path, capsys):
    world_model(Grid.lattice(4, 4), [SensorRates(0.2, 0.15)], 1).save(tmp_path / "world.json")
    line = refused(tmp_path, capsys, SMALL + '[world]\nfile = "world.json"\n')
    assert "different grids" in line


def test_an_existing_out_folder_gets_no_fingerprint_folder(tmp_path, capsys):
    out = tmp_path / "results"
    out.mkdir()
    config = tmp_path / "experiment.toml"
    config.write_text(SMALL + '[world]\nmotion = "random_walk"\n[search]\nmethod = "occupancy"\n')
    assert main(["simulate", str(config), "--out", str(out)]) == 2
    assert list(out.iterdir()) == []
    assert "%|" not in capsys.readouterr().err


def test_an_accepted_config_still_writes_its_store(tmp_path, capsys):
    # The control: the same command on a consistent configuration creates the store.
    config = tmp_path / "experiment.toml"
    config.write_text(SMALL)
    out = tmp_path / "results"
    assert main(["simulate", str(config), "--out", str(out), "--no-plots", "--json"]) == 0
    assert len(list(out.glob("*/config.json"))) == 1
