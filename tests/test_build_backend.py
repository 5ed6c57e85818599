"""The build backend (tools/build_backend.py): setuptools' hooks, plus the kernels compiled
into numba's cache by an editable install, which never fails the install."""

import json
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import build_backend  # noqa: E402  (tools/ is the backend's path, as pyproject.toml says)


def _dependencies() -> dict[str, str]:
    text = (ROOT / "pyproject.toml").read_text()
    return {re.match(r"[A-Za-z0-9._-]+", d).group().lower(): d
            for d in tomllib.loads(text)["project"]["dependencies"]}


def test_pyproject_names_this_backend():
    system = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]
    assert system["build-backend"] == "build_backend"
    assert system["backend-path"] == ["tools"]


def test_the_editable_build_asks_for_the_compiles_needs_with_the_packages_own_ranges(monkeypatch):
    monkeypatch.delenv("ROCSAFE_DBN_NO_PRECOMPILE", raising=False)
    asked = build_backend.get_requires_for_build_editable()
    # each numerical dependency, exactly as the package requires it (so the same numba release)
    wanted = [_dependencies()[name] for name in build_backend.COMPILE_NEEDS]
    assert [a for a in asked if a in wanted] == wanted
    monkeypatch.setenv("ROCSAFE_DBN_NO_PRECOMPILE", "1")
    assert not set(build_backend.get_requires_for_build_editable()) & set(wanted)


def test_a_failed_compile_is_reported_and_the_install_goes_on(monkeypatch, capsys):
    calls = []

    def failing_run(command, **kwargs):
        calls.append((command, kwargs))
        return subprocess.CompletedProcess(command, 1, "", "Traceback ...\nImportError: no numba")

    monkeypatch.setattr(build_backend.subprocess, "run", failing_run)
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/elsewhere")
    build_backend._fill_kernel_cache()  # does not raise
    (command, kwargs), = calls
    assert command[1:] == ["-m", "rocsafe_dbn.simulation.kernel_cache", "--fill"]
    assert kwargs["cwd"] == build_backend.ROOT
    assert "NUMBA_CACHE_DIR" not in kwargs["env"]  # the cache beside the sources
    assert kwargs["env"]["PYTHONPATH"].split(":")[0] == str(build_backend.ROOT)
    assert "ImportError: no numba" in capsys.readouterr().err


@pytest.mark.parametrize("setting", ["1", "yes"])
def test_the_compile_can_be_turned_off(monkeypatch, setting):
    monkeypatch.setenv("ROCSAFE_DBN_NO_PRECOMPILE", setting)
    monkeypatch.setattr(build_backend._setuptools, "build_editable", lambda *a, **k: "x.whl")
    monkeypatch.setattr(build_backend, "_fill_kernel_cache", lambda: pytest.fail("compiled"))
    assert build_backend.build_editable("dist") == "x.whl"


def _closure(names) -> set[str]:
    """The distributions ``names`` need, themselves included, read from their metadata."""
    seen, todo = set(), [n.lower().replace("_", "-") for n in names]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for requirement in metadata.requires(name) or []:
            if "extra ==" not in requirement:  # optional extras are not installed for the build
                todo.append(re.match(r"[A-Za-z0-9._-]+", requirement).group().lower()
                            .replace("_", "-"))
    return seen


# The fill as it runs in pip's isolated build environment, which holds only COMPILE_NEEDS and
# their own requirements: here without site's .pth files (python -S), and with every other
# installed distribution's modules refused, as if absent (optional imports then fall back).
AS_IN_THE_BUILD_ENVIRONMENT = """
import importlib.abc, importlib.metadata, json, sys, sysconfig
sys.path[:0] = [{root!r}, sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
allowed = set(json.loads({allowed!r}))
owners = importlib.metadata.packages_distributions()


class Absent(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        dists = {{d.lower().replace("_", "-") for d in owners.get(top, [])}}
        if top != "rocsafe_dbn" and dists and not dists & allowed:
            raise ModuleNotFoundError(f"No module named {{name!r}} (not in the build env)")
        return None


sys.meta_path.insert(0, Absent())
from rocsafe_dbn.simulation import kernel_cache
kernel_cache.fill()
print("filled")
"""


def test_the_compile_runs_with_only_the_build_environment_it_asks_for():
    allowed = json.dumps(sorted(_closure(build_backend.COMPILE_NEEDS)))
    script = AS_IN_THE_BUILD_ENVIRONMENT.format(root=str(ROOT), allowed=allowed)
    done = subprocess.run([sys.executable, "-S", "-c", script], capture_output=True, text=True,
                          timeout=900, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["filled"]
