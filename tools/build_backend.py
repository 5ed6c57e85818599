"""The project's build backend: setuptools', plus numba's cache filled by an editable install.

numba compiles the search kernel on first use (half a minute), which made the first
``rocsafe-dbn simulate`` after ``pip install -e .`` several times slower than the next. An
editable install leaves the sources where they are, and numba caches machine code beside them
(``rocsafe_dbn/simulation/kernels/__pycache__``), keyed by the source file, the numba version,
the Python version and the CPU. So here, after setuptools has built the editable wheel, the
kernels are compiled once into that cache, in pip's build environment, which is given the
dependencies that compiling imports (the same requirements as the package's own, so the same numba
release). A compile that fails, or an install whose numba later differs, only leaves the
cache empty: the first run then compiles in the background as before.

Set ``ROCSAFE_DBN_NO_PRECOMPILE=1`` to skip the compile. A wheel (``pip install .``) is
built by setuptools alone: its files are copied into site-packages with new times, which
numba's cache would read as stale.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F403  (every other hook is setuptools')

ROOT = Path(__file__).resolve().parents[1]
# What compiling the kernels imports (kernel_cache.fill): their requirements are taken from
# pyproject.toml's dependencies, so the build environment resolves the same releases.
COMPILE_NEEDS = ("numpy", "scipy", "numba", "pydantic", "tqdm")


def _requirements(names: tuple[str, ...]) -> list[str]:
    """The package's own requirement strings for ``names``, from pyproject.toml."""
    dependencies = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    by_name = {re.match(r"[A-Za-z0-9._-]+", d).group().lower(): d for d in dependencies}
    missing = [name for name in names if name not in by_name]
    if missing:
        raise RuntimeError(f"build backend: {missing} not among pyproject.toml's dependencies")
    return [by_name[name] for name in names]


def _precompile() -> bool:
    return os.environ.get("ROCSAFE_DBN_NO_PRECOMPILE", "") in ("", "0")


def get_requires_for_build_editable(config_settings=None):
    needs = _setuptools.get_requires_for_build_editable(config_settings)
    return needs + (_requirements(COMPILE_NEEDS) if _precompile() else [])


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    name = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    if _precompile():
        _fill_kernel_cache()
    return name


def _fill_kernel_cache() -> None:
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "PYTHONPATH": path}
    env.pop("NUMBA_CACHE_DIR", None)  # the cache beside the sources, where the install looks
    print("rocsafe-dbn: compiling the search kernels into numba's cache (once per install)",
          file=sys.stderr, flush=True)
    done = subprocess.run([sys.executable, "-m", "rocsafe_dbn.simulation.kernel_cache", "--fill"],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    if done.returncode != 0:  # the install goes on: the first run compiles instead
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        print(f"rocsafe-dbn: the kernels were not compiled ahead ({tail}); the first run will "
              "compile them", file=sys.stderr, flush=True)
