"""The installed command's exit: what Python's exit does that anyone sees, without its teardown.

Each case runs ``console()`` in a fresh process (the entry point that ``pyproject.toml`` gives
the ``rocsafe-dbn`` script and that ``python -m rocsafe_dbn.cli.main`` runs).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# An object whose finaliser reports when the interpreter is torn down (module globals are
# cleared then), an exit handler, and a worker thread that is still running when the command
# returns and writes a file when it ends.
PROBES = """
import atexit, sys, threading, time

class Probe:
    def __del__(self):
        sys.stderr.write("torn down\\n")

probe = Probe()
atexit.register(lambda: sys.stderr.write("exit handler ran\\n"))
thread_file = sys.argv[1]
if thread_file != "-":
    def late():
        time.sleep(0.5)
        with open(thread_file, "w") as f:
            f.write("finished")
    threading.Thread(target=late).start()
"""


def run(entry: str, command: list[str], thread_file: str = "-") -> subprocess.CompletedProcess:
    script = PROBES + f"""
sys.argv = ["rocsafe-dbn"] + {command!r}
from rocsafe_dbn.cli.main import console, main
{entry}
"""
    return subprocess.run([sys.executable, "-c", script, thread_file], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)


def test_the_script_runs_console() -> None:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["rocsafe-dbn"] == "rocsafe_dbn.cli.main:console"


def test_console_skips_the_teardown_but_not_the_exit_handlers_or_the_output() -> None:
    done = run("console()", ["schema", "simulate"])
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["title"] == "rocsafe-dbn simulate configuration"  # all written
    assert "exit handler ran" in done.stderr
    assert "torn down" not in done.stderr


def test_the_probe_sees_an_ordinary_exit() -> None:
    # The control: with Python's own exit the finaliser does run, so the test above can fail.
    done = run("sys.exit(main())", ["schema", "simulate"])
    assert done.returncode == 0, done.stderr
    assert "exit handler ran" in done.stderr
    assert "torn down" in done.stderr


def test_console_exits_with_the_commands_code() -> None:
    # A configuration file that does not exist: main's error boundary returns 2.
    done = run("console()", ["simulate", "no-such-file.toml", "--no-store"])
    assert done.returncode == 2
    assert "no-such-file.toml" in done.stderr
    assert "exit handler ran" in done.stderr


def test_console_waits_for_a_running_thread(tmp_path: Path) -> None:
    marker = tmp_path / "thread.txt"
    done = run("console()", ["schema", "drones"], thread_file=str(marker))
    assert done.returncode == 0, done.stderr
    assert marker.read_text() == "finished"  # the thread outlived the command and ended
