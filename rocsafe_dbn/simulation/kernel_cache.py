"""Whether the compiled kernel is already in numba's on-disk cache, told without importing
numba (the progress bar says "compiling (first run only)" while it is not)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

KERNELS = Path(__file__).parent / "kernels"


def kernel_cached() -> bool:
    """True if numba's cache holds the kernel's entry point for this Python version.

    The cache sits in the package's ``kernels/__pycache__`` or, where that is not writable,
    under ``NUMBA_CACHE_DIR``; an index there that is stale (the source changed) reads as
    cached, so the message can only be missing, never shown for nothing but a load.
    """
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    places = [KERNELS / "__pycache__"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        places.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    for place in places:
        if place.is_dir() and any(place.rglob(f"loop.advance-*.{tag}.nbi")):
            return True
    return False
