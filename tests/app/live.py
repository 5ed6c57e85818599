"""Real uvicorn servers on 127.0.0.1 for the HTTP tests: ``rocsafe-dbn serve`` as a
subprocess, or the same uvicorn configuration in a thread of the test (to set limits the
command line does not expose)."""

from __future__ import annotations

import contextlib
import os
import queue
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass
class Served:
    """A ``rocsafe-dbn serve`` process and what it printed."""

    process: subprocess.Popen
    port: int
    url: str  # the address it printed (with ?token= when it has one)
    base: str  # http://127.0.0.1:PORT
    errors: list[str]  # its standard error lines so far

    @property
    def stderr(self) -> str:
        return "".join(self.errors)

    def rss(self) -> int:
        return psutil.Process(self.process.pid).memory_info().rss

    def children(self) -> list[psutil.Process]:
        return psutil.Process(self.process.pid).children(recursive=True)


@contextlib.contextmanager
def serve(*args: str, timeout_s: float = 60.0) -> Iterator[Served]:
    """Start ``rocsafe-dbn serve --port P ARGS`` and wait for its address line."""
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    process = subprocess.Popen(
        [sys.executable, "-m", "rocsafe_dbn.cli.main", "serve", "--port", str(port), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT,
    )
    lines: queue.Queue[str] = queue.Queue()
    errors: list[str] = []
    threading.Thread(target=lambda: [lines.put(x) for x in process.stdout], daemon=True).start()  # type: ignore[union-attr]
    threading.Thread(target=lambda: [errors.append(x) for x in process.stderr], daemon=True).start()  # type: ignore[union-attr]
    try:
        first = lines.get(timeout=timeout_s)
        url = first.split(" at ", 1)[1].split(" ", 1)[0]
        _wait_listening(port, process, timeout_s)
        yield Served(process, port, url, f"http://127.0.0.1:{port}", errors)
    except queue.Empty:
        pytest.fail(f"the server printed nothing within {timeout_s} s: {''.join(errors)}")
    finally:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(15)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def _wait_listening(port: int, process: subprocess.Popen | None, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process is not None and process.poll() is not None:
            pytest.fail(f"the server exited with code {process.returncode}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=1):
            return
        time.sleep(0.05)
    pytest.fail(f"nothing listens on port {port} after {timeout_s} s")


@contextlib.contextmanager
def serve_in_thread(settings, **uvicorn_options) -> Iterator[str]:
    """The app of ``settings`` on ``serve``'s uvicorn configuration, in a thread; its base URL."""
    import uvicorn

    from rocsafe_dbn.app import create_app
    from rocsafe_dbn.cli.serve import uvicorn_config

    port = free_port()
    server = uvicorn.Server(uvicorn_config(create_app(settings), "127.0.0.1", port, **uvicorn_options))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not server.started and thread.is_alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    if not server.started:
        pytest.fail("the in-thread server did not start")
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(30)


def wait_job(client, base: str, job_id: str, timeout_s: float = 120.0, **kwargs) -> dict:
    """Poll a job until it has finished; its document."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"{base}/api/jobs/{job_id}", **kwargs).json()
        if job["state"] in ("done", "failed", "cancelled"):
            return job
        time.sleep(0.1)
    pytest.fail(f"job {job_id} did not finish within {timeout_s} s")


def wait_state(client, base: str, job_id: str, state: str, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"{base}/api/jobs/{job_id}").json()
        if job["state"] == state:
            return job
        time.sleep(0.05)
    pytest.fail(f"job {job_id} never reached {state!r}")
