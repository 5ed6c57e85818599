"""Shared test set-up: make the helper modules in ``tests/`` (e.g. ``reference``) importable."""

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
