"""What a newcomer reads first: ``--version``, an example at the end of every ``--help`` (each one
a command the parser accepts, naming files that exist), the units of the ``simulate`` table, and
``plan`` naming every file it wrote."""

from __future__ import annotations

import argparse
import shlex
import tomllib
from pathlib import Path

import pytest

from rocsafe_dbn.cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def example_lines(help_text: str) -> list[str]:
    """The commands under the ``examples:`` heading, which must close the help text."""
    head, _, tail = help_text.rpartition("\nexamples:\n")
    assert head, "no examples: section"
    lines = [line.strip() for line in tail.splitlines() if line.strip()]
    assert lines and all(line.startswith(("rocsafe-dbn ", "python ")) for line in lines), lines
    return lines


def test_version_is_the_one_in_pyproject(capsys):
    # Expected value read from pyproject.toml itself, not from the installed metadata the
    # command reads.
    expected = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"rocsafe-dbn {expected}"


@pytest.mark.parametrize("name", [None, *subcommands()])
def test_every_help_ends_with_examples_the_parser_accepts(name):
    parser = build_parser() if name is None else subcommands()[name]
    commands = []
    for line in example_lines(parser.format_help()):
        if not line.startswith("rocsafe-dbn "):
            continue
        argv = shlex.split(line, comments=True)[1:]
        if argv == ["COMMAND", "--help"]:
            continue
        args = build_parser().parse_args(argv)  # exits (SystemExit 2) on an unknown option
        commands.append(args.command)
        for word in argv:  # the shipped files an example names exist
            if word.startswith("experiments/"):
                assert (ROOT / word).exists(), f"{line}: {word} does not exist"
    assert name is None or name in commands  # an example of the command itself


def test_examples_keep_their_lines(capsys):
    # argparse's default formatter would join the example commands into one paragraph.
    lines = example_lines(subcommands()["plan"].format_help())
    assert len(lines) == 2 and lines[1].endswith("--qgc missions/")


SMALL = """
[grid]
rows = 3
cols = 3
[search]
strategy = "saccadic"
[run]
runs = 4
block_size = 4
"""


def test_the_simulate_table_names_its_units(tmp_path, capsys):
    config = tmp_path / "small.toml"
    config.write_text(SMALL)
    assert main(["simulate", str(config), "--no-store"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header, units = lines[0], lines[1]
    # Each unit sits under its column, right-aligned like the column's name.
    for column, unit in (("mean TTD", "(steps)"), ("SD TTD", "(steps)"), ("distance", "(cells)")):
        end = header.index(column) + len(column)
        assert units[end - len(unit):end] == unit, (column, units)
    assert any("in steps" in line for line in lines) and any("cell units" in line for line in lines)


def test_plan_names_every_file_it_wrote(tmp_path, capsys):
    points = tmp_path / "points.geojson"
    assert main(["grid", str(ROOT / "experiments/survey/regions/rectangle.geojson"),
                 "--spacing", "40", "40", "-o", str(points)]) == 0
    capsys.readouterr()
    missions, csv = tmp_path / "missions", tmp_path / "routes.csv"
    assert main(["plan", str(points), "--drones", "2", "--method", "nearest", "--time-limit", "1",
                 "--no-progress", "--qgc", str(missions), "--csv", str(csv)]) == 0
    named = {line.split()[1] for line in capsys.readouterr().out.splitlines()
             if line.startswith("wrote ")}
    on_disk = {str(path) for path in missions.iterdir()} | {str(csv)}
    assert len(on_disk) >= 3 and named == on_disk
