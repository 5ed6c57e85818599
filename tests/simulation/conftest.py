"""Fixtures shared by the simulation tests."""

import pytest

from rocsafe_dbn.simulation import kernels


@pytest.fixture
def kernel_calls(monkeypatch):
    """Counts calls of the compiled kernel, so a test can tell it actually ran."""
    calls = []
    original = kernels.run_search

    def spy(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(kernels, "run_search", spy)
    return calls
