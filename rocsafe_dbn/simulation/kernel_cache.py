"""Whether the compiled kernel is ready, told without importing numba, and its compilation in
a background process on the first run after installing.

While numba's on-disk cache lacks the kernel, the runner simulates the blocks whose vectorised
loop gives the kernel's records exactly (static targets on the grid fast path) on that loop,
and a background process (``python -m rocsafe_dbn.simulation.kernel_cache``) compiles the
kernel into the cache; the blocks after it is ready run on the kernel. Results are the same
records either way; only the time differs (docs/performance.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KERNELS = Path(__file__).parent / "kernels"
# A lock older than this is from a compile that died: another may start.
STALE_LOCK_S = 900.0

_background: subprocess.Popen[bytes] | None = None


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


def kernel_ready() -> bool:
    """True if a block sent to the kernel now would not wait for numba to compile it: the
    kernel is compiled in this process, in the on-disk cache, or this process's background
    compile has ended (if it failed, the kernel compiles in process as before)."""
    loop = sys.modules.get("rocsafe_dbn.simulation.kernels.loop")
    if loop is not None and getattr(loop, "advance").signatures:
        return True
    if _background is not None and _background.poll() is not None:
        return True
    return kernel_cached()


def _lock_path() -> Path:
    import hashlib

    key = hashlib.sha1(str(KERNELS.resolve()).encode()).hexdigest()[:16]
    return Path(tempfile.gettempdir()) / f"rocsafe-dbn-kernel-compile-{key}.lock"


def compile_in_background() -> None:
    """Start the background compile, once per machine and package folder at a time (a lock
    file in the temporary folder; the compile removes it when it ends)."""
    global _background
    if _background is not None:
        return
    lock = _lock_path()
    try:
        if lock.exists() and time.time() - lock.stat().st_mtime > STALE_LOCK_S:
            lock.unlink()
        os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except OSError:  # another process is compiling it (or the folder is not writable)
        return
    # Its own session: a Ctrl-C to the command does not stop the compile, which the next
    # run would otherwise start again.
    # This copy of the package first on the path: the cache is per source file.
    root = str(Path(__file__).resolve().parents[2])
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    _background = subprocess.Popen(
        [sys.executable, "-m", "rocsafe_dbn.simulation.kernel_cache", str(lock)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": path}, start_new_session=True)


def _compile(lock: Path) -> None:
    """Compile the kernel into numba's cache by running a one-run search on it (every
    search shares the kernel's one signature), then remove ``lock``."""
    try:
        from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block

        scenario = build_scenario(config_from_dict({"grid": {"rows": 2, "cols": 2},
                                                    "run": {"runs": 1, "block_size": 1}}))
        run_block(scenario, scenario.teams[0], 0, 1, compiled=True)
    finally:
        lock.unlink(missing_ok=True)


if __name__ == "__main__":
    _compile(Path(sys.argv[1]))
