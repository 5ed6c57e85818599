"""Shared test set-up: the helper modules in ``tests/`` (e.g. ``reference``) made importable, the
Hypothesis profile, and the fixture that counts calls of the compiled kernel."""

import compileall
import os
import sys
from pathlib import Path

_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)

# Where PYTHONDONTWRITEBYTECODE is set (this machine and CI set it), every process a test starts
# (the CLI, the server, the docs' commands, the notebooks' kernels) compiled the toolkit's
# modules again from source, ~0.3 CPU s each. Compiled once here into the (git-ignored)
# __pycache__ folders, they are read by every process; subprocesses may write the rest.
sys.dont_write_bytecode = False
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
compileall.compile_dir(Path(_TESTS).parent / "rocsafe_dbn", quiet=1)

# Property tests draw their examples from a fixed seed, so a CI run is reproducible; set
# HYPOTHESIS_PROFILE=explore to search with fresh random examples.
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

import pytest  # noqa: E402


@pytest.fixture
def kernel_calls(monkeypatch):
    """Counts calls of the compiled kernel, so a test can tell it actually ran."""
    from rocsafe_dbn.simulation import kernels

    calls = []
    original = kernels.run_search

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(kernels, "run_search", spy)
    return calls
