"""Files written whole: to a unique temporary name beside the target, then renamed onto it.

A reader never sees half a file, a crash leaves at most a temporary file (named
``<name>.<pid>.<random>.tmp``, removed by :func:`remove_stale_temporaries`), and two writers
of the same file, in one process or in several, never share a temporary name: the last
rename wins and each rename is of a whole file.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "remove_stale_temporaries"]

# A temporary file whose writer cannot be checked (another host on a shared disk) is
# taken as abandoned after this long.
STALE_AFTER_S = 24 * 3600.0


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A fresh temporary path beside ``path``, renamed onto ``path`` if the block succeeds.

    Parameters
    ----------
    path
        The file to write. Its folder must exist.

    Yields
    ------
    Path
        An empty file of a unique name in the same folder (so the rename is atomic). Write
        it by name; on an exception (Ctrl-C included) it is removed and ``path`` is untouched.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
    >>> with atomic_path(target) as temporary:
    ...     _ = temporary.write_text("whole")
    >>> target.read_text()
    'whole'
    """
    path = Path(path)
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.{os.getpid()}.",
                                    suffix=".tmp")
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        temporary.replace(path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole (see :func:`atomic_path`)."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` whole, as UTF-8 (see :func:`atomic_path`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporary files under ``folder`` whose writer is gone.

    A temporary of a process still running on this machine is left alone (it may be about to
    be renamed); one whose process has ended, or that is older than a day, is removed.

    Returns
    -------
    list of Path
        The files removed.
    """
    removed = []
    now = time.time()
    for candidate in Path(folder).rglob("*.tmp"):
        pid = _writer_pid(candidate.name)
        try:
            old = now - candidate.stat().st_mtime > STALE_AFTER_S
        except OSError:
            continue  # renamed or removed meanwhile
        if old or (pid is not None and not _alive(pid)):
            try:
                candidate.unlink()
                removed.append(candidate)
            except OSError:
                pass  # taken by its writer or another cleaner
    return removed


def _writer_pid(name: str) -> int | None:
    # "<name>.<pid>.<random>.tmp", or the older "<name>.<pid>.tmp"
    parts = name.split(".")
    for part in (parts[-3:-1] if len(parts) >= 3 else []):
        if part.isdigit():
            return int(part)
    return None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True
