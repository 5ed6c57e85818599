"""Bad and edge-case inputs over every command, as a new user would try them.

Each row of ``CASES`` is one command run in a fresh folder (a real subprocess of the
``rocsafe-dbn`` entry point): the files it starts with, its arguments, the exit code it must give,
the words its message must contain, and the paths it must not leave behind. Every case must end
without a Python traceback; a refused input must leave nothing half-written.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

SMALL = """
[grid]
rows = 3
cols = 3
[search]
strategy = "saccadic"
[run]
runs = 6
block_size = 3
"""

SQUARE = json.dumps({"type": "Polygon",
                     "coordinates": [[[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]]})

# Three WGS84 vertices on one line (a meridian-crossing diagonal): rounding made it pass.
SLIVER = json.dumps({"type": "Polygon", "coordinates": [
    [[-9.0, 53.0], [-9.001, 53.001], [-9.002, 53.002], [-9.0, 53.0]]]})


def planar_points(n: int = 4, row: object = None) -> str:
    """A points file as ``rocsafe-dbn grid --planar -o`` writes it (n points on one row)."""
    features = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [20.0 * i, 0.0]},
                 "properties": {"index": i, "row": 0 if row is None else row, "col": i}}
                for i in range(n)]
    return json.dumps({"type": "FeatureCollection", "crs": "planar", "spacing_m": [20.0, 20.0],
                       "origin_m": [0.0, 0.0], "lattice_shape": [1, n], "features": features})


def nested_json(depth: int) -> str:
    return "[" * depth + "]" * depth


def study_text(sweep: str, base: str = SMALL) -> str:
    return base + "\n[sweep]\n" + sweep + "\n"


File = str | bytes | None  # None: a directory


@dataclass(frozen=True)
class Case:
    """One command: the files it starts with, its arguments, and what it must give."""

    name: str
    args: list[str]
    code: int
    words: tuple[str, ...] = ()
    files: dict[str, File] = field(default_factory=dict)
    absent: tuple[str, ...] = ()  # paths that must not exist afterwards
    timeout: float = 120.0


CASES = [
    # --- files that are not what they should be -------------------------------------------
    Case("simulate missing file", ["simulate", "nope.toml"], 2, ("nope.toml", "does not exist")),
    Case("simulate a directory", ["simulate", "adir"], 2, ("adir", "directory"),
         files={"adir": None}),
    Case("study a directory", ["study", "adir"], 2, ("adir", "directory"), files={"adir": None}),
    Case("grid a directory", ["grid", "adir", "--spacing", "10", "10"], 2, ("adir", "directory"),
         files={"adir": None}),
    Case("plan a directory", ["plan", "adir", "--drones", "1"], 2, ("adir", "directory"),
         files={"adir": None}),
    Case("plan --drone-config a directory", ["plan", "p.geojson", "--drone-config", "adir"], 2,
         ("adir", "directory"), files={"adir": None, "p.geojson": planar_points()}),
    # A 1.1e9-point grid with the point limit raised: the memory estimate refuses it at once
    # (100 m x 100 m at 3 mm: (100 / 0.003)^2 = 1.1e9 points, about 66 GiB at 64 bytes each).
    Case("grid of a billion points", ["grid", "sq.geojson", "--planar", "--spacing", "0.003",
                                      "0.003", "--max-points", "2000000000"], 2,
         ("GiB", "--max-memory"), files={"sq.geojson": SQUARE}, timeout=60.0),
    # An unusable output found only after planning used to leave the earlier outputs behind.
    Case("plan --png a directory after -o", ["plan", "p.geojson", "--drones", "1", "-o",
                                              "routes.geojson", "--png", "adir"], 2,
         ("--png", "folder"), files={"adir": None, "p.geojson": planar_points()},
         absent=("routes.geojson",)),
    Case("plan --qgc in a missing folder", ["plan", "p.geojson", "--drones", "1", "--qgc",
                                             "no/such/dir"], 2, ("--qgc", "does not exist"),
         files={"p.geojson": planar_points()}),
    Case("grid -o a directory", ["grid", "sq.geojson", "--planar", "--spacing", "20", "20",
                                  "-o", "adir"], 2, ("adir", "directory"),
         files={"adir": None, "sq.geojson": SQUARE}),
    Case("simulate --out a regular file", ["simulate", "s.toml", "--out", "afile"], 2,
         ("afile", "not a directory"), files={"s.toml": SMALL, "afile": "x"}),
    Case("simulate binary garbage", ["simulate", "bin.toml"], 2, ("bin.toml", "UTF-8"),
         files={"bin.toml": b"\xff\xfe\x00garbage"}),
    Case("study binary garbage", ["study", "bin.toml"], 2, ("bin.toml", "UTF-8"),
         files={"bin.toml": b"\xff\xfe\x00garbage"}),
    Case("grid binary garbage", ["grid", "bin.geojson", "--spacing", "10", "10"], 2,
         ("bin.geojson", "UTF-8"), files={"bin.geojson": b"\xff\xfe\x00garbage"}),
    Case("plan binary garbage", ["plan", "bin.geojson", "--drones", "1"], 2,
         ("bin.geojson", "UTF-8"), files={"bin.geojson": b"\xff\xfe\x00garbage"}),
    Case("plan --drone-config binary garbage",
         ["plan", "p.geojson", "--drone-config", "bin.toml"], 2, ("bin.toml", "UTF-8"),
         files={"bin.toml": b"\xff\xfe\x00garbage", "p.geojson": planar_points()}),
    Case("grid deeply nested JSON", ["grid", "deep.geojson", "--spacing", "10", "10"], 2,
         ("nested too deeply",), files={"deep.geojson": nested_json(200_000)}),
    Case("plan deeply nested JSON", ["plan", "deep.geojson", "--drones", "1"], 2,
         ("nested too deeply",), files={"deep.geojson": nested_json(200_000)}),
    Case("plan a row number too large", ["plan", "p.geojson", "--drones", "1", "--method",
                                          "nearest", "--no-progress"], 2, ("too large",),
         files={"p.geojson": planar_points(row=10**30)}),
    # --- simulate options and configuration keys -------------------------------------------
    Case("simulate --workers 0", ["simulate", "s.toml", "--workers", "0"], 2, ("workers", "0"),
         files={"s.toml": SMALL}, absent=("results",)),
    Case("simulate --runs 0", ["simulate", "s.toml", "--runs", "0"], 2, ("runs", "0"),
         files={"s.toml": SMALL}, absent=("results",)),
    Case("simulate an unknown strategy", ["simulate", "s.toml", "--strategy", "zigzag"], 2,
         ("zigzag", "saccadic"), files={"s.toml": SMALL}, absent=("results",)),
    Case("simulate a grid above the cell limit", ["simulate", "big.toml"], 2,
         ("100000 x 100000", "--max-cells"),
         files={"big.toml": "[grid]\nrows = 100000\ncols = 100000\n"}, absent=("results",)),
    Case("simulate blocks above the memory limit", ["simulate", "big.toml"], 2,
         ("GiB", "block_size", "--max-memory"),
         files={"big.toml": "[run]\nruns = 1000000000\nblock_size = 1000000000\n"},
         absent=("results",)),
    Case("simulate --runs 10^12", ["simulate", "s.toml", "--runs", str(10**12)], 2,
         ("GiB", "--max-memory"), files={"s.toml": SMALL}, absent=("results",)),
    Case("simulate --max-memory 0", ["simulate", "s.toml", "--max-memory", "0"], 2,
         ("--max-memory",), files={"s.toml": SMALL}, absent=("results",)),
    Case("simulate a strategy listed twice", ["simulate", "s.toml"], 2, ("'random'", "twice"),
         files={"s.toml": SMALL.replace('"saccadic"', '["random", "random"]')},
         absent=("results",)),
    Case("simulate look_cost < 0 with a strategy that ignores it", ["simulate", "s.toml"], 2,
         ("search.look_cost", "-1"),
         files={"s.toml": SMALL.replace('strategy = "saccadic"',
                                        'strategy = "random"\nlook_cost = -1')},
         absent=("results",)),
    Case("simulate look_cost < 0 with cost_weighted", ["simulate", "s.toml"], 2,
         ("search.look_cost",),
         files={"s.toml": SMALL.replace('strategy = "saccadic"',
                                        'strategy = "cost_weighted"\nlook_cost = -1')},
         absent=("results",)),
    Case("simulate a bad radiation key with the binary sensor", ["simulate", "s.toml"], 2,
         ("radiation", "strength"), files={"s.toml": SMALL + "[radiation]\nstrength = -1\n"},
         absent=("results",)),
    Case("experiments a missing path", ["experiments", "nowhere"], 2, ("nowhere",),
         absent=("results",)),
    Case("experiments: a bad configuration after a good one runs nothing",
         ["experiments", "cfg", "--out", "out"], 2, ("b.toml", "model.fpr"),
         files={"cfg": None, "cfg/a.toml": SMALL, "cfg/b.toml": SMALL + "[model]\nfpr = 2\n"},
         absent=("out",)),
    # --- study ------------------------------------------------------------------------------
    Case("study of 10^6 points", ["study", "st.toml", "--out", "out"], 2,
         ("1000000 points", "--max-points"), absent=("out",), timeout=60,
         files={"st.toml": study_text(
             '"run.seed" = [' + ", ".join(map(str, range(1000))) + ']\n"run.max_steps" = ['
             + ", ".join(map(str, range(1, 1001))) + "]")}),
    Case("study a point above the cell limit", ["study", "st.toml", "--out", "out"], 2,
         ("point 2", "--max-cells"), absent=("out",),
         files={"st.toml": study_text('"grid.rows" = [3, 2000000]')}),
    Case("study --scheduler with nothing listening",
         ["study", "st.toml", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "2",
          "--out", "out"], 2, ("scheduler", "tcp://127.0.0.1:9"), absent=("out",),
         files={"st.toml": study_text('"model.p_present" = [0.5]')}),
    Case("study with a bad point", ["study", "st.toml", "--out", "out"], 2,
         ("point 2", "model.p_present"),
         files={"st.toml": study_text('"model.p_present" = [0.5, 1.5]')}, absent=("out",)),
    Case("study --workers 0", ["study", "st.toml", "--workers", "0", "--out", "out"], 2,
         ("workers",), files={"st.toml": study_text('"model.p_present" = [0.5]')},
         absent=("out",)),
    # --- survey -----------------------------------------------------------------------------
    Case("grid a bad spacing", ["grid", "sq.geojson", "--planar", "--spacing", "0", "10"], 2,
         ("spacing", "0"), files={"sq.geojson": SQUARE}),
    Case("plan no drones", ["plan", "p.geojson"], 2, ("--drones",),
         files={"p.geojson": planar_points()}),
    Case("plan --time-limit inf", ["plan", "p.geojson", "--drones", "1", "--time-limit", "inf"],
         2, ("--time-limit", "finite"), files={"p.geojson": planar_points()}),
    Case("plan --time-limit inf --no-progress",
         ["plan", "p.geojson", "--drones", "1", "--time-limit", "inf", "--no-progress"], 2,
         ("--time-limit",), files={"p.geojson": planar_points()}),
    Case("plan a planar depot 10^12 m away", ["plan", "p.geojson", "--drones", "1", "--depot",
                                              "1e12,0", "--method", "nearest"], 2,
         ("--depot", "km", "x,y"), files={"p.geojson": planar_points()}),
    Case("grid three WGS84 vertices on one line", ["grid", "sliver.geojson", "--spacing", "1", "1"],
         2, ("zero area", "collinear"), files={"sliver.geojson": SLIVER}),
    Case("plan a drone whose battery cannot cover the sampling",
         ["plan", "p.geojson", "--drone-config", "d.toml", "--no-progress"], 2,
         ("sampl", "flight_time_s"),
         files={"p.geojson": planar_points(), "d.toml": "[[drone]]\nflight_time_s = 1\n"}),
]


def prepare(root: Path, files: dict[str, File]) -> None:
    for name, content in files.items():
        path = root / name
        if content is None:
            path.mkdir(parents=True)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def run_cli(args: list[str], cwd: Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """``rocsafe-dbn ARGS`` in ``cwd``, as a separate process."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "rocsafe_dbn.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


def leftovers(root: Path) -> list[str]:
    """Temporary files a command must never leave behind."""
    return [str(p.relative_to(root)) for p in root.rglob("*") if ".tmp" in p.name]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, subprocess.CompletedProcess]]:
    """Every case run once, a few at a time (each is its own process; most of a case's time
    is the interpreter starting)."""
    from concurrent.futures import ThreadPoolExecutor

    def one(case: Case, root: Path) -> tuple[Path, subprocess.CompletedProcess]:
        prepare(root, case.files)
        return root, run_cli(case.args, root, case.timeout)

    runnable = list(CASES)
    # The folders are made here, in one thread: under pytest-xdist the first use of the
    # worker's temporary folder empties it, which would race with the other threads.
    roots = [tmp_path_factory.mktemp("case") for _ in runnable]
    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(zip((c.name for c in runnable), pool.map(one, runnable, roots)))


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_campaign(case: Case, outcomes: dict[str, tuple[Path, subprocess.CompletedProcess]]) -> None:
    root, done = outcomes[case.name]
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == case.code, (done.stdout, done.stderr)
    if case.code == 2:
        lines = [line for line in done.stderr.splitlines() if "error:" in line]
        assert len(lines) == 1, done.stderr  # one line, naming the problem
        message = lines[0].lower()
        for word in case.words:
            assert word.lower() in message, (word, lines[0])
    for path in case.absent:
        assert not (root / path).exists(), f"{path} was left behind"
    assert leftovers(root) == []


def test_permission_denied_names_the_file(tmp_path: Path, monkeypatch, capsys) -> None:
    """An unreadable configuration, through the whole command. The tests may run as root, who
    reads any file, so the operating system's refusal is played by the file read itself."""
    from rocsafe_dbn.cli.main import main

    locked = tmp_path / "locked.toml"
    locked.write_text(SMALL)
    real_read = Path.read_text

    def refuse(self: Path, *args, **kwargs):  # type: ignore[no-untyped-def]
        if self.name == "locked.toml":
            raise PermissionError(13, "Permission denied", str(self))
        return real_read(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", refuse)
    assert main(["simulate", str(locked)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len([x for x in err.splitlines() if x.strip()]) == 1
    assert "locked.toml" in err and "permission" in err.lower()


def test_permission_message_names_the_file() -> None:
    # As root no file is unreadable, so the boundary's message is also checked directly.
    import argparse

    from rocsafe_dbn.cli.main import user_error_message

    error = PermissionError(13, "Permission denied", "/data/locked.toml")
    message = user_error_message(error, argparse.Namespace())
    assert message is not None
    assert "/data/locked.toml" in message and "permission" in message.lower()


def test_unexpected_errors_are_not_hidden() -> None:
    # A bug (here a TypeError) keeps its traceback: only the user's errors become one line.
    import argparse

    from rocsafe_dbn.cli.main import user_error_message

    assert user_error_message(TypeError("unsupported operand"), argparse.Namespace()) is None
    assert user_error_message(KeyError("x"), argparse.Namespace()) is None
