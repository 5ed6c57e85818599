"""Long jobs (plans, searches) in worker processes: a few at once, a bounded queue, each
cancellable, results on disk.

Each job runs :func:`rocsafe_dbn.app.work.execute` in a process of its own, started from
a fork server that has already imported the toolkit (so a job starts in milliseconds,
and a fork never copies the web server's threads). A process, unlike a thread, can be
stopped mid-computation: cancelling a running job terminates it. At most ``max_running``
jobs run at once (one runner thread each); at most ``max_queued`` more wait, in
submission order, and a submission beyond that is refused (:class:`QueueFull`).

Nothing big stays in memory: a job's request, parameters, result and export files are in
its folder under the server's data folder, read back when asked for. A cancelled job's
files are deleted at once; of the finished jobs, the newest ``keep`` are kept (and no more
than ``max_disk_bytes`` of files). A worker dies with the server (Linux: the kernel kills
it when its parent, the fork server, exits; elsewhere a watchdog thread looks at the
server's pid), and the folders that servers killed without a shutdown left behind are
deleted when the next one starts.
"""

from __future__ import annotations

import contextlib
import ctypes
import enum
import json
import multiprocessing
import multiprocessing.connection
import os
import queue
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Job", "JobManager", "JobSnapshot", "JobState", "ProgressProbe", "QueueFull", "default_data_dir"]

#: ``probe(directory, seconds running) -> fraction done`` (clipped to ``[0, 0.99]`` while
#: the job runs; it is 1 once done).
ProgressProbe = Callable[[Path, float], float]

# How often a runner thread looks at its process, and a worker's watchdog at the server.
_POLL_S = 0.1
_WATCHDOG_S = 0.5

# What the fork server imports once for every job (a plan's exports draw with matplotlib's
# colour maps: 0.8 s a job when each worker imported it; the warm-up compiles the kernels).
_PRELOAD = ["rocsafe_dbn.app.work", "rocsafe_dbn.survey.routing", "rocsafe_dbn.simulation",
            "rocsafe_dbn.survey.route_export", "rocsafe_dbn.survey.maps", "matplotlib.colors",
            "rocsafe_dbn.app.warmup"]

REQUEST_FILE = "request.json"
PARAMS_FILE = "params.json"


class QueueFull(RuntimeError):
    """Every running slot and queue place is taken (the API answers 429)."""


class JobState(enum.Enum):
    """Where a job is in its life."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def finished(self) -> bool:
        """Whether the job will not change any more."""
        return self in (JobState.DONE, JobState.FAILED, JobState.CANCELLED)


@dataclass(frozen=True)
class JobSnapshot:
    """A job as the API reports it (a copy: it never changes)."""

    id: str
    kind: str
    state: JobState
    progress: float
    error: str | None
    exports: tuple[str, ...]
    created: float
    seconds: float
    directory: Path

    def params(self) -> dict[str, Any] | None:
        """The job's parameters (read from its folder)."""
        try:
            return json.loads((self.directory / PARAMS_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def to_json(self) -> dict[str, Any]:
        """The ``GET /api/jobs/ID`` document without its result and view (``None``; the
        server reads them from the job's folder)."""
        return {
            "id": self.id,
            "kind": self.kind,
            "state": self.state.value,
            "progress": self.progress,
            "params": self.params(),
            "result": None,
            "view": None,
            "error": self.error,
            "exports": list(self.exports) if self.state is JobState.DONE else [],
            "created": self.created,
            "seconds": round(self.seconds, 3),
        }


@dataclass(eq=False)
class Job:
    """One job's mutable record; read it through :meth:`snapshot` (under its lock)."""

    id: str
    kind: str
    exports: tuple[str, ...]
    probe: ProgressProbe
    directory: Path
    state: JobState = JobState.QUEUED
    progress: float = 0.0
    error: str | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    ended: float | None = None
    bytes: int = 0
    cancel_requested: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def snapshot(self) -> JobSnapshot:
        with self.lock:
            end = self.ended if self.ended is not None else time.time()
            return JobSnapshot(
                id=self.id, kind=self.kind, state=self.state, progress=self.progress,
                error=self.error, exports=self.exports, created=self.created,
                seconds=0.0 if self.started is None else end - self.started,
                directory=self.directory,
            )

    def _finish(self, state: JobState, **values: Any) -> bool:
        """Record the end (once: a job cancelled while queued stays cancelled)."""
        with self.lock:
            if self.state.finished:
                return False
            self.state = state
            self.ended = time.time()
            for name, value in values.items():
                setattr(self, name, value)
            return True


def default_data_dir() -> Path:
    """The folder under which servers keep their jobs' files (one sub-folder per server)."""
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"rocsafe-dbn-serve-{uid}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_stale(data_dir: Path) -> list[Path]:
    """Delete the job folders of servers that are gone (``<pid>-<suffix>``); the folders removed."""
    removed: list[Path] = []
    if not data_dir.is_dir():
        return removed
    for entry in data_dir.iterdir():
        pid = entry.name.split("-", 1)[0]
        if entry.is_dir() and pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _die_with(server_pid: int) -> None:
    """Make this worker process end when the server does."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if not _alive(server_pid):  # it died before the request above took effect
        os._exit(1)

    def watch() -> None:  # for other systems, and for a fork server that outlives the server
        while _alive(server_pid):
            time.sleep(_WATCHDOG_S)
        os._exit(1)

    threading.Thread(target=watch, name="server-watchdog", daemon=True).start()


def _child(kind: str, directory: str, server_pid: int, conn: multiprocessing.connection.Connection) -> None:
    """Worker-process body: run the job (its files are written into ``directory``) and send
    ``("done",)`` or ``("failed", message)``."""
    _die_with(server_pid)
    from rocsafe_dbn.app.work import execute

    try:
        payload = json.loads((Path(directory) / REQUEST_FILE).read_text(encoding="utf-8"))
        execute(kind, payload, directory)
        conn.send(("done",))
    except MemoryError:
        conn.send(("failed", "the job ran out of memory"))
    except Exception as error:  # the job fails; the server carries on
        detail = traceback.format_exception_only(type(error), error)[-1].strip()
        conn.send(("failed", detail))
    finally:
        conn.close()


def _start_fork_server() -> None:
    from multiprocessing import forkserver

    with contextlib.suppress(Exception):  # a failure shows when a job starts
        forkserver.ensure_running()


def _folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


class JobManager:
    """Runs jobs in worker processes and keeps their records.

    Parameters
    ----------
    max_running:
        Jobs that run at once.
    max_queued:
        Jobs that may wait for a slot; a submission beyond is refused with :class:`QueueFull`.
    keep:
        Finished jobs kept (the oldest are forgotten, their files deleted).
    max_disk_bytes:
        Files of the finished jobs kept, in bytes (the oldest are forgotten beyond).
    root:
        Folder for the jobs' files, kept at shutdown; if None, a folder of its own under
        ``data_dir`` (named by the server's pid, removed by :meth:`shutdown`; those of
        servers that are gone are removed first).
    data_dir:
        See ``root`` (default :func:`default_data_dir`).
    """

    def __init__(self, max_running: int = 2, max_queued: int = 32, keep: int = 200,
                 max_disk_bytes: int = 2 * 1024**3, root: Path | None = None,
                 data_dir: Path | None = None) -> None:
        if max_running < 1:
            raise ValueError(f"max_running must be >= 1, got {max_running!r}")
        if max_queued < 0:
            raise ValueError(f"max_queued must be >= 0, got {max_queued!r}")
        self._owns_root = root is None
        if root is None:
            data_dir = Path(data_dir) if data_dir is not None else default_data_dir()
            data_dir.mkdir(parents=True, exist_ok=True)
            remove_stale(data_dir)
            # The pid names the server (for the next start's clean-up); the suffix tells apart
            # the managers of one process (tests make several).
            root = data_dir / f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.max_running, self.max_queued = max_running, max_queued
        self._keep, self._max_disk = keep, max_disk_bytes
        self._jobs: dict[str, Job] = {}
        self._queue: queue.Queue[Job | None] = queue.Queue()
        self._lock = threading.Lock()
        self._closed = False
        self._context = multiprocessing.get_context("forkserver")
        # Imported once by the fork server, then shared by every job it forks.
        self._context.set_forkserver_preload(_PRELOAD)
        # Start the fork server now, so that the first job does not wait for its imports.
        threading.Thread(target=_start_fork_server, name="fork-server-start", daemon=True).start()
        self._runners = [threading.Thread(target=self._runner, name=f"job-runner-{k}", daemon=True)
                         for k in range(max_running)]
        for thread in self._runners:
            thread.start()

    def submit(self, kind: str, payload: dict[str, Any], params: dict[str, Any],
               exports: list[str], probe: ProgressProbe) -> Job:
        """Queue a job; it starts as soon as a slot is free.

        Raises
        ------
        QueueFull
            ``max_running + max_queued`` jobs are running or waiting already.
        """
        with self._lock:
            if self._closed:
                raise RuntimeError("the job manager is shut down")
            waiting = sum(1 for j in self._jobs.values() if not j.state.finished)
            if waiting >= self.max_running + self.max_queued:
                raise QueueFull(f"{waiting} jobs are running or queued, the most this server takes; "
                                f"retry when one has finished")
            job_id = uuid.uuid4().hex[:12]
            directory = self.root / job_id
            directory.mkdir(parents=True)
            job = Job(job_id, kind, tuple(exports), probe, directory)
            self._jobs[job_id] = job
        try:
            (directory / REQUEST_FILE).write_text(json.dumps(payload), encoding="utf-8")
            (directory / PARAMS_FILE).write_text(json.dumps(params), encoding="utf-8")
        except BaseException:
            with self._lock:
                self._jobs.pop(job_id, None)
            shutil.rmtree(directory, ignore_errors=True)
            raise
        self._queue.put(job)
        return job

    def get(self, job_id: str) -> Job | None:
        with self._lock:
            return self._jobs.get(job_id)

    def jobs(self) -> list[Job]:
        with self._lock:
            return list(self._jobs.values())

    def cancel(self, job_id: str) -> Job | None:
        """Stop a job: a queued one is cancelled at once, a running one within a poll (a
        finished job is left as it is). Its files, but for its parameters, are deleted."""
        job = self.get(job_id)
        if job is None:
            return None
        job.cancel_requested.set()
        with job.lock:
            queued = job.state is JobState.QUEUED
            if queued:  # its runner, when it takes it, skips it
                job.state, job.ended, job.error = JobState.CANCELLED, time.time(), "cancelled before it started"
        if queued:
            self._free(job)
        return job

    def wait(self, job_id: str, timeout: float | None = None) -> JobSnapshot:
        """Block until the job has finished (or ``timeout`` seconds passed); its snapshot."""
        deadline = None if timeout is None else time.monotonic() + timeout
        job = self.get(job_id)
        if job is None:
            raise KeyError(job_id)
        while not job.snapshot().state.finished and (deadline is None or time.monotonic() < deadline):
            time.sleep(_POLL_S / 2)
        return job.snapshot()

    def shutdown(self) -> None:
        """Cancel every job, wait for the processes to stop, delete the files (if the folder
        is the manager's own)."""
        with self._lock:
            self._closed = True
            jobs = list(self._jobs.values())
        for job in jobs:
            self.cancel(job.id)
        for _ in self._runners:
            self._queue.put(None)
        for thread in self._runners:
            thread.join(10)
        if self._owns_root:
            shutil.rmtree(self.root, ignore_errors=True)

    # -- internals ------------------------------------------------------------------------

    def _free(self, job: Job) -> None:
        """Delete a stopped job's files but for its parameters."""
        for entry in job.directory.iterdir() if job.directory.exists() else ():
            if entry.name != PARAMS_FILE:
                shutil.rmtree(entry, ignore_errors=True) if entry.is_dir() else entry.unlink(missing_ok=True)

    def _forget_old(self) -> None:
        with self._lock:
            finished = sorted((j for j in self._jobs.values() if j.state.finished),
                              key=lambda j: j.ended or j.created)
            total = sum(j.bytes for j in finished)
            forget = []
            while finished and (len(finished) > self._keep or total > self._max_disk):
                job = finished.pop(0)
                total -= job.bytes
                forget.append(job)
                del self._jobs[job.id]
        for job in forget:
            shutil.rmtree(job.directory, ignore_errors=True)

    def _runner(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            if job.state.finished:  # cancelled while queued
                continue
            try:
                self._run(job)
            except Exception as error:  # a broken worker start must not kill the runner
                if job._finish(JobState.FAILED, error=f"the job could not run: {error}"):
                    self._free(job)
            with job.lock:
                job.bytes = _folder_bytes(job.directory) if job.directory.exists() else 0
            self._forget_old()

    def _run(self, job: Job) -> None:
        receiver, sender = self._context.Pipe(duplex=False)
        process = self._context.Process(
            target=_child, args=(job.kind, str(job.directory), os.getpid(), sender), daemon=True
        )
        if job.state.finished:
            return
        process.start()  # the first start waits for the fork server to import the toolkit
        sender.close()  # the child holds the only writer: EOF once it exits
        with job.lock:
            if not job.state.finished:  # else cancelled while the process started
                job.state = JobState.RUNNING
                job.started = time.time()
        message = None
        try:
            while message is None:
                if job.cancel_requested.is_set():
                    process.terminate()
                    process.join(5)
                    if process.is_alive():
                        process.kill()
                        process.join()
                    job._finish(JobState.CANCELLED, error="cancelled")  # a no-op if cancelled queued
                    self._free(job)
                    return
                if receiver.poll(_POLL_S):
                    try:
                        message = receiver.recv()
                    except EOFError:
                        process.join()
                        job._finish(JobState.FAILED,
                                    error=f"the worker process exited with code {process.exitcode}")
                        self._free(job)
                        return
                else:
                    elapsed = time.time() - (job.started or time.time())
                    try:
                        fraction = float(job.probe(job.directory, elapsed))
                    except (OSError, ValueError):
                        fraction = job.progress
                    with job.lock:
                        job.progress = max(job.progress, min(0.99, max(0.0, fraction)))
        finally:
            receiver.close()
        process.join()
        (job.directory / REQUEST_FILE).unlink(missing_ok=True)
        if message[0] == "done":
            job._finish(JobState.DONE, progress=1.0)
        else:
            job._finish(JobState.FAILED, error=message[1])
            self._free(job)
