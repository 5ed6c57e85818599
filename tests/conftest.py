"""Shared test set-up: the helper modules in ``tests/`` (e.g. ``reference``) made importable, the
Hypothesis profile, and the fixture that counts calls of the compiled kernel."""

import sys
from pathlib import Path

_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)

# Property tests draw their examples from a fixed seed, so a CI run is reproducible; set
# HYPOTHESIS_PROFILE=explore to search with fresh random examples.
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
import os  # noqa: E402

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
