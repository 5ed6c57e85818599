"""A command whose optional library (an extra) is missing says which extra to install.

The missing library is simulated in a fresh interpreter by ``sys.modules[name] = None``, which
makes ``import name`` raise ``ModuleNotFoundError`` as on an install without the extra.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from rocsafe_dbn._extras import EXTRA_OF


def run_without(modules: list[str], argv: list[str]) -> subprocess.CompletedProcess[str]:
    script = (
        "import sys\n"
        f"for name in {modules!r}:\n"
        "    sys.modules[name] = None\n"
        "from rocsafe_dbn.cli.main import main\n"
        f"sys.exit(main({argv!r}))\n"
    )
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)


def test_serve_without_the_app_extra_names_it():
    done = run_without(["uvicorn", "fastapi"], ["serve", "--port", "1"])
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "rocsafe-dbn[app]" in lines[0]
    assert "Traceback" not in done.stderr


def test_study_on_a_cluster_without_the_cluster_extra_names_it(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text('[grid]\nrows = 3\ncols = 3\n[run]\nruns = 4\nblock_size = 4\n'
                     '[sweep]\n"model.p_present" = [0.25, 0.5]\n')
    done = run_without(["distributed", "dask"],
                       ["study", str(study), "--scheduler", "tcp://127.0.0.1:1",
                        "--out", str(tmp_path / "out")])
    assert done.returncode == 2, done.stderr
    assert "rocsafe-dbn[cluster]" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.parametrize("name", sorted(EXTRA_OF))
def test_every_extra_library_is_in_its_extra(name):
    # The table must agree with pyproject.toml: the library's distribution is listed in the
    # extra the message names (the distribution of starlette comes with fastapi's).
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).parents[2] / "pyproject.toml").read_text())["project"]
    listed = " ".join(project["optional-dependencies"][EXTRA_OF[name]])
    provider = {"starlette": "fastapi", "distributed": "dask"}.get(name, name)
    assert provider in listed
    assert not any(d.startswith(provider) for d in project["dependencies"])
