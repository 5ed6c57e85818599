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
    """True if numba's cache holds the kernel's entry point for this Python version, written
    by the installed numba release after the kernel's source last changed.

    The cache sits in the package's ``kernels/__pycache__`` (where an editable install's build
    step puts it, ``tools/build_backend.py``) or, where that is not writable, under
    ``NUMBA_CACHE_DIR``. numba reads an index written by another release, or older than its
    source, as stale; so does this check, without importing numba.
    """
    import pickle
    from importlib.metadata import PackageNotFoundError, version

    try:
        numba_version = version("numba")
    except PackageNotFoundError:
        return False
    source_mtime = (KERNELS / "loop.py").stat().st_mtime
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    places = [KERNELS / "__pycache__"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        places.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    for place in places:
        if not place.is_dir():
            continue
        for index in place.rglob(f"loop.advance-*.{tag}.nbi"):
            try:
                with open(index, "rb") as f:
                    written_by = pickle.load(f)  # numba's index starts with its release
            except (OSError, pickle.UnpicklingError, EOFError):
                continue
            if written_by == numba_version and index.stat().st_mtime >= source_mtime:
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


# One tiny search per compiled entry point and Plan layout: numba compiles one specialisation
# per argument types, and these are every layout the engine lowers (tests check that a search
# of each kind after ``fill`` compiles nothing).
FILL_SEARCHES: tuple[dict[str, dict[str, object]], ...] = (
    {},  # one agent, static target: `advance`
    {"search": {"agents": 2, "strategy": "saccadic"},  # a team on a moving target, lossy links
     "world": {"motion": "random_walk"}, "model": {"motion": "random_walk"},
     "comms": {"model": "inverse_distance"}},
    # the occupancy method: `advance_occupancy`, and `initial_scores` for a scored strategy
    {"search": {"method": "occupancy", "strategy": "saccadic"}},
)


def fill() -> None:
    """Compile every kernel entry point into numba's cache by running a one-run search of each
    kind on it, with run 0's trace recorded (the app's replay)."""
    from rocsafe_dbn.simulation import config_from_dict, run_experiment

    for extra in FILL_SEARCHES:
        raw = {"grid": {"rows": 2, "cols": 2}, "run": {"runs": 1, "block_size": 1}, **extra}
        run_experiment(config_from_dict(raw), progress=False, background_compile=False,
                       first_run_trace=True)


def _compile(lock: Path) -> None:
    """The background compile: :func:`fill`, then remove ``lock``."""
    try:
        fill()
    finally:
        lock.unlink(missing_ok=True)


if __name__ == "__main__":
    if sys.argv[1:] == ["--fill"]:  # the editable install's build step (tools/build_backend.py)
        fill()
    else:
        _compile(Path(sys.argv[1]))
