"""Every shell command of the README and the docs pages runs as written.

Each page's fenced ``bash``, ``sh``, ``shell`` and ``console`` blocks are run in order, by bash,
in a fresh folder holding a link to the repository's ``experiments/`` (the paths the pages name)
and the files the page itself shows: a fenced block whose first line is ``# NAME.ext`` is written
there as NAME.ext first, as a reader would save it. A command must exit 0; in a ``console`` block
(``$ command`` then its output) it must print the output shown (``...`` stands for any text),
whatever its exit code. ``SKIPPED`` lists, by name, the only commands not run: installs, servers
and those that need a machine a test does not have.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]

# Commands not run, by what they contain, and why.
SKIPPED = {
    "python3 -m venv": "installs the package (the test runs in the installed environment)",
    "pip install": "installs the package",
    "rocsafe-dbn serve": "a server that runs until stopped (tests/app covers it)",
    "mkdocs serve": "a server that runs until stopped",
    "dask scheduler": "a server that runs until stopped",
    "dask worker": "a server that runs until stopped",
    "tcp://HOST:8786": "needs the reader's Dask cluster at HOST (tests/study covers a local one)",
    "python -m pytest": "the test suite this test is part of",
    "mkdocs build --strict": "the site build, run by tests/test_docs.py",
}

FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
FILE_NAME = re.compile(r"#\s+([\w.-]+\.(?:toml|py|json|geojson|csv))\s*$")


@dataclass(frozen=True)
class Command:
    line: str
    expected: str | None = None  # a console block's output


def page_contents(page: Path) -> tuple[dict[str, str], list[Command]]:
    """The files a page shows (name -> text) and its commands, in order."""
    files: dict[str, str] = {}
    commands: list[Command] = []
    for lang, body in FENCE.findall(page.read_text(encoding="utf-8")):
        first = body.splitlines()[0] if body.strip() else ""
        if (m := FILE_NAME.match(first)) and lang not in ("bash", "sh", "shell", "console"):
            files[m[1]] = body
        elif lang in ("bash", "sh", "shell"):
            commands += [Command(line) for line in _lines(body)]
        elif lang == "console":
            for chunk in re.split(r"^\$ ", body, flags=re.M)[1:]:
                line, _, output = chunk.partition("\n")
                commands.append(Command(line.strip(), output.strip()))
    return files, commands


def _lines(body: str) -> list[str]:
    """The commands of a shell block: one a line, continued after a trailing backslash."""
    joined = re.sub(r"\\\n\s*", " ", body)
    return [line.strip() for line in joined.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def skip_reason(line: str) -> str | None:
    return next((reason for key, reason in SKIPPED.items() if key in line), None)


def _normalised(text: str) -> str:
    return " ".join(text.split())


def test_every_page_with_commands_is_collected():
    # The pages the newcomer meets first hold commands; a changed fence must not hide them.
    counted = {p.name: len(page_contents(p)[1]) for p in PAGES}
    assert counted["README.md"] >= 8 and counted["getting-started.md"] >= 6
    assert counted["inference.md"] >= 3 and counted["troubleshooting.md"] >= 1


@pytest.mark.parametrize("page", [p for p in PAGES if page_contents(p)[1]],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_the_page_commands_run_as_written(page, tmp_path):
    files, commands = page_contents(page)
    (tmp_path / "experiments").symlink_to(ROOT / "experiments")
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "MPLBACKEND": "Agg"}
    # The commands find this interpreter's python and rocsafe-dbn first.
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    ran = 0
    for command in commands:
        if skip_reason(command.line):
            continue
        done = subprocess.run(["bash", "-o", "pipefail", "-c", command.line], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
        said = done.stdout + done.stderr
        where = f"{page.relative_to(ROOT)}: {command.line}"
        assert "Traceback" not in said, f"{where}\n{said[-3000:]}"
        if command.expected is None:
            assert done.returncode == 0, f"{where}: exit {done.returncode}\n{said[-3000:]}"
        else:
            text = _normalised(said)
            position = 0
            for piece in command.expected.split("..."):
                piece = _normalised(piece)
                found = text.find(piece, position)
                assert found >= 0, f"{where}: expected {piece!r}, got\n{said[-3000:]}"
                position = found + len(piece)
        ran += 1
    assert ran > 0 or all(skip_reason(c.line) for c in commands)
    shutil.rmtree(tmp_path / "results", ignore_errors=True)  # the stores can be large
