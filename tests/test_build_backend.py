"""The build backend (tools/build_backend.py): setuptools' hooks, plus the kernels compiled
into numba's cache by an editable install, which never fails the install."""

import re
import subprocess
import sys
import tomllib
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
    wanted = [_dependencies()[name] for name in ("numpy", "scipy", "numba", "pydantic", "tqdm")]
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
