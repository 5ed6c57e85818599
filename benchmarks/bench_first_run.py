"""First run after installing against a warm run: `rocsafe-dbn simulate` from a fresh clone.

    python benchmarks/bench_first_run.py [--source .] [--runs 5000] [--warm-repeats 2]

The working tree's committed files (``git archive HEAD``) are unpacked into a temporary
folder, so that no numba cache from earlier runs is there, and installed as a user would,
``pip install -e`` into a new virtual environment (``--system-site-packages``, so the
dependencies are this machine's and only the project's own build is timed; pip still builds
it in an isolated build environment). ``rocsafe-dbn simulate`` of the default experiment (one
agent, random and saccadic) is then run from that environment as a whole process, first,
then warm. Two installs are measured:

- ``compiled at install``: the README's install; the build step fills numba's cache with the
  kernels (``tools/build_backend.py``), so the first run loads them;
- ``compiled on first run``: the same with ``ROCSAFE_DBN_NO_PRECOMPILE=1``; the first run's
  static searches run on the vectorised loop while a background process compiles the kernel
  (the benchmark waits for that compile to end before the warm runs).

Prints each install's time, each run's wall time, the load average, and the first-run /
warm-run ratio. ``NUMBA_CACHE_DIR`` is unset for the children, so the cache is the clone's own,
and so is ``PYTHONDONTWRITEBYTECODE``, as on a machine that writes Python's bytecode.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path


def child_env(**extra: str) -> dict[str, str]:
    # As on a machine that writes Python's bytecode (a first run writes it, warm runs read it).
    unset = ("NUMBA_CACHE_DIR", "PYTHONPATH", "PYTHONDONTWRITEBYTECODE")
    env = {k: v for k, v in os.environ.items() if k not in unset}
    return {**env, **extra}


def install(folder: Path, archive: bytes, precompile: bool) -> tuple[Path, Path, float]:
    """Unpack the archive, make a venv, ``pip install -e`` the clone; (clone, python, seconds)."""
    clone = folder / "clone"
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(clone, filter="data")
    venv = folder / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                   check=True)
    python = venv / "bin" / "python"
    start = time.perf_counter()
    subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", "-e", str(clone)],
                   check=True, cwd=folder, stdout=subprocess.DEVNULL,
                   env=child_env(**({} if precompile else {"ROCSAFE_DBN_NO_PRECOMPILE": "1"})))
    return clone, python, time.perf_counter() - start


def simulate(python: Path, cwd: Path, runs: int, out: Path) -> float:
    start = time.perf_counter()
    subprocess.run([str(python), "-m", "rocsafe_dbn.cli.main", "simulate", "--runs", str(runs),
                    "--out", str(out), "--no-plots", "--json"], cwd=cwd, env=child_env(),
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def wait_for_background_compile(clone: Path) -> None:
    cache = clone / "rocsafe_dbn" / "simulation" / "kernels" / "__pycache__"
    key = hashlib.sha1(str(cache.parent.resolve()).encode()).hexdigest()[:16]
    lock = Path(tempfile.gettempdir()) / f"rocsafe-dbn-kernel-compile-{key}.lock"
    while lock.exists() or not list(cache.glob("loop.advance-*.nbi")):
        time.sleep(0.5)


def measure(archive: bytes, precompile: bool, runs: int, warm_repeats: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        clone, python, installed = install(folder, archive, precompile)
        first = simulate(python, folder, runs, folder / "store0")
        if not precompile:
            wait_for_background_compile(clone)
        warm = [simulate(python, folder, runs, folder / f"store{i + 1}")
                for i in range(warm_repeats)]
    return {"install": installed, "first": first, "warm": statistics.median(warm)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", default=".", help="a git checkout of the project")
    parser.add_argument("--runs", type=int, default=5000)
    parser.add_argument("--warm-repeats", type=int, default=2)
    args = parser.parse_args()
    archive = subprocess.run(["git", "-C", args.source, "archive", "HEAD"], check=True,
                             capture_output=True).stdout
    print(f"load average at the start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"rocsafe-dbn simulate --runs {args.runs} (default experiment), wall seconds")
    print(f"{'install':<24}{'pip install -e':>16}{'first run':>11}{'warm run':>10}"
          f"{'first / warm':>14}")
    for label, precompile in (("compiled at install", True), ("compiled on first run", False)):
        m = measure(archive, precompile, args.runs, args.warm_repeats)
        print(f"{label:<24}{m['install']:>16.1f}{m['first']:>11.1f}{m['warm']:>10.1f}"
              f"{m['first'] / m['warm']:>14.2f}", flush=True)
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
