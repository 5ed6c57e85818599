"""Long jobs (plans, searches) in worker processes: several at once, each cancellable.

Each job runs :func:`rocsafe_dbn.app.work.execute` in a process of its own, started from
a fork server that has already imported the toolkit (so a job starts in milliseconds,
and a fork never copies the web server's threads). A process, unlike a thread, can be
stopped mid-computation: cancelling a running job terminates it. At most ``max_running``
jobs run at once; the others wait in the queue, in submission order.

A monitor thread per job waits for a free slot, starts the process, updates the
progress while it runs (from the job's probe: elapsed time against the solver's budget,
or result blocks written), and records the result or the error.
"""

from __future__ import annotations

import enum
import multiprocessing
import multiprocessing.connection
import shutil
import tempfile
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Job", "JobManager", "JobSnapshot", "JobState", "ProgressProbe"]

#: ``probe(directory, seconds running) -> fraction done`` (clipped to ``[0, 0.99]`` while
#: the job runs; it is 1 once done).
ProgressProbe = Callable[[Path, float], float]

# How often a monitor thread looks at its process.
_POLL_S = 0.1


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
    params: dict[str, Any]
    result: dict[str, Any] | None
    view: dict[str, Any] | None
    error: str | None
    exports: tuple[str, ...]
    created: float
    seconds: float

    def to_json(self) -> dict[str, Any]:
        """The ``GET /api/jobs/ID`` document."""
        return {
            "id": self.id,
            "kind": self.kind,
            "state": self.state.value,
            "progress": self.progress,
            "params": self.params,
            "result": self.result,
            "view": self.view,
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
    payload: dict[str, Any]
    params: dict[str, Any]
    exports: tuple[str, ...]
    probe: ProgressProbe
    directory: Path
    state: JobState = JobState.QUEUED
    progress: float = 0.0
    result: dict[str, Any] | None = None
    view: dict[str, Any] | None = None
    error: str | None = None
    created: float = field(default_factory=time.time)
    started: float | None = None
    ended: float | None = None
    cancel_requested: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def snapshot(self) -> JobSnapshot:
        with self.lock:
            end = self.ended if self.ended is not None else time.time()
            return JobSnapshot(
                id=self.id, kind=self.kind, state=self.state, progress=self.progress,
                params=self.params, result=self.result, view=self.view, error=self.error,
                exports=self.exports, created=self.created,
                seconds=0.0 if self.started is None else end - self.started,
            )

    def _finish(self, state: JobState, **values: Any) -> None:
        with self.lock:
            self.state = state
            self.ended = time.time()
            for name, value in values.items():
                setattr(self, name, value)


def _child(kind: str, payload: dict[str, Any], directory: str,
           conn: multiprocessing.connection.Connection) -> None:
    """Worker-process body: run the job and send ``("done", result, view)`` or
    ``("failed", message)``."""
    from rocsafe_dbn.app.work import execute

    try:
        result, view = execute(kind, payload, directory)
        conn.send(("done", result, view))
    except Exception as error:  # the job fails; the server carries on
        detail = traceback.format_exception_only(type(error), error)[-1].strip()
        conn.send(("failed", detail))
    finally:
        conn.close()


class JobManager:
    """Runs jobs in worker processes and keeps their records.

    Parameters
    ----------
    max_running:
        Jobs that run at once (the others are queued).
    keep:
        Finished jobs kept (the oldest are forgotten, their files deleted).
    root:
        Folder for the jobs' files (a temporary one, removed by :meth:`shutdown`, if None).
    """

    def __init__(self, max_running: int = 2, keep: int = 200, root: Path | None = None) -> None:
        if max_running < 1:
            raise ValueError(f"max_running must be >= 1, got {max_running!r}")
        self._owns_root = root is None
        self.root = Path(tempfile.mkdtemp(prefix="rocsafe-jobs-")) if root is None else Path(root)
        self._slots = threading.BoundedSemaphore(max_running)
        self._keep = keep
        self._jobs: dict[str, Job] = {}
        self._threads: dict[str, threading.Thread] = {}
        self._lock = threading.Lock()
        self._closed = False
        self._context = multiprocessing.get_context("forkserver")
        # Imported once by the fork server, then shared by every job it forks.
        self._context.set_forkserver_preload(
            ["rocsafe_dbn.app.work", "rocsafe_dbn.survey.routing", "rocsafe_dbn.simulation"]
        )

    def submit(self, kind: str, payload: dict[str, Any], params: dict[str, Any],
               exports: list[str], probe: ProgressProbe) -> Job:
        """Queue a job; it starts as soon as a slot is free."""
        job_id = uuid.uuid4().hex[:12]
        directory = self.root / job_id
        directory.mkdir(parents=True)
        job = Job(job_id, kind, payload, params, tuple(exports), probe, directory)
        thread = threading.Thread(target=self._monitor, args=(job,), name=f"job-{job_id}", daemon=True)
        with self._lock:
            if self._closed:
                raise RuntimeError("the job manager is shut down")
            self._jobs[job_id] = job
            self._threads[job_id] = thread
            self._forget_old()
        thread.start()
        return job

    def get(self, job_id: str) -> Job | None:
        with self._lock:
            return self._jobs.get(job_id)

    def jobs(self) -> list[Job]:
        with self._lock:
            return list(self._jobs.values())

    def cancel(self, job_id: str) -> Job | None:
        """Ask a job to stop (a finished job is left as it is)."""
        job = self.get(job_id)
        if job is not None:
            job.cancel_requested.set()
        return job

    def wait(self, job_id: str, timeout: float | None = None) -> JobSnapshot:
        """Block until the job has finished (or ``timeout`` seconds passed); its snapshot."""
        thread = self._threads.get(job_id)
        if thread is not None:
            thread.join(timeout)
        job = self.get(job_id)
        if job is None:
            raise KeyError(job_id)
        return job.snapshot()

    def shutdown(self) -> None:
        """Cancel every job, wait for the processes to stop, delete the files."""
        with self._lock:
            self._closed = True
            jobs = list(self._jobs.values())
            threads = list(self._threads.values())
        for job in jobs:
            job.cancel_requested.set()
        for thread in threads:
            thread.join(10)
        if self._owns_root:
            shutil.rmtree(self.root, ignore_errors=True)

    # -- internals ------------------------------------------------------------------------

    def _forget_old(self) -> None:
        finished = [j for j in self._jobs.values() if j.state.finished]
        for job in sorted(finished, key=lambda j: j.created)[: max(0, len(self._jobs) - self._keep)]:
            del self._jobs[job.id]
            self._threads.pop(job.id, None)
            shutil.rmtree(job.directory, ignore_errors=True)

    def _monitor(self, job: Job) -> None:
        # Wait for a slot, looking out for a cancellation meanwhile.
        while not self._slots.acquire(timeout=_POLL_S):
            if job.cancel_requested.is_set():
                job._finish(JobState.CANCELLED, error="cancelled before it started")
                return
        try:
            if job.cancel_requested.is_set():
                job._finish(JobState.CANCELLED, error="cancelled before it started")
                return
            self._run(job)
        except Exception as error:  # a broken worker start must not kill the monitor silently
            job._finish(JobState.FAILED, error=f"the job could not run: {error}")
        finally:
            self._slots.release()

    def _run(self, job: Job) -> None:
        receiver, sender = self._context.Pipe(duplex=False)
        process = self._context.Process(
            target=_child, args=(job.kind, job.payload, str(job.directory), sender), daemon=True
        )
        with job.lock:
            job.state = JobState.RUNNING
            job.started = time.time()
        process.start()
        sender.close()  # the child holds the only writer: EOF once it exits
        message = None
        while message is None:
            if job.cancel_requested.is_set():
                process.terminate()
                process.join(5)
                if process.is_alive():
                    process.kill()
                    process.join()
                job._finish(JobState.CANCELLED, error="cancelled")
                receiver.close()
                return
            if receiver.poll(_POLL_S):
                try:
                    message = receiver.recv()
                except EOFError:
                    process.join()
                    job._finish(JobState.FAILED,
                                error=f"the worker process exited with code {process.exitcode}")
                    receiver.close()
                    return
            else:
                elapsed = time.time() - (job.started or time.time())
                try:
                    fraction = float(job.probe(job.directory, elapsed))
                except (OSError, ValueError):
                    fraction = job.progress
                with job.lock:
                    job.progress = max(job.progress, min(0.99, max(0.0, fraction)))
        receiver.close()
        process.join()
        if message[0] == "done":
            job._finish(JobState.DONE, result=message[1], view=message[2], progress=1.0)
        else:
            job._finish(JobState.FAILED, error=message[1])
