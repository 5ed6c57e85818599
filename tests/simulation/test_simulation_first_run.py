"""The first run after installing: while the kernel is not compiled, static searches run on
the vectorised loop (the same records) and the kernel compiles in a background process."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rocsafe_dbn.simulation import config_from_dict, kernel_cache, run_experiment, runner

ROOT = Path(__file__).resolve().parents[2]
RAW = {"grid": {"rows": 3, "cols": 4}, "search": {"strategy": ["random", "saccadic"]},
       "run": {"runs": 60, "block_size": 20, "seed": 5}}


@pytest.fixture
def cold_kernel(monkeypatch):
    """The kernel reads as not compiled for the first ``ready_after`` checks; compiles asked for are counted."""
    state = {"checks": 0, "ready_after": 10**9, "compiles": 0}

    def ready():
        state["checks"] += 1
        return state["checks"] > state["ready_after"]

    def compile_in_background():
        state["compiles"] += 1

    monkeypatch.setattr(runner, "kernel_ready", ready)
    monkeypatch.setattr(runner, "compile_in_background", compile_in_background)
    return state


def _same_records(a, b):
    for x, y in zip(a.records, b.records, strict=True):
        assert x.arrays.keys() == y.arrays.keys()
        for key in x.arrays:
            assert (x.arrays[key] == y.arrays[key]).all(), key


def test_static_blocks_run_on_the_vectorised_loop_until_the_kernel_is_ready(cold_kernel):
    config = config_from_dict(RAW)
    warm = run_experiment(config, background_compile=False)
    assert warm.loop_names() == {"random": "compiled kernel", "saccadic": "compiled kernel"}
    cold_kernel["ready_after"] = 4  # 3 blocks a team: random's 3 and saccadic's first fall back
    first = run_experiment(config)
    _same_records(first, warm)
    assert first.loop_names() == {
        "random": "vectorised static-target loop",
        "saccadic": "vectorised static-target loop, then compiled kernel"}
    assert cold_kernel["compiles"] == 4


def test_a_moving_target_waits_for_the_kernel(cold_kernel):
    # The kernel draws a moving target's steps differently: falling back would change results.
    config = config_from_dict({**RAW, "world": {"motion": "random_walk"},
                               "model": {"motion": "random_walk"}})
    result = run_experiment(config)
    assert set(result.loop_names().values()) == {"compiled kernel"}
    assert cold_kernel["compiles"] == 0


def test_the_background_compile_fills_the_cache_and_removes_its_lock(tmp_path, monkeypatch):
    cache, lock = tmp_path / "cache", tmp_path / "compile.lock"
    lock.touch()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "rocsafe_dbn.simulation.kernel_cache", str(lock)],
                   env=env, check=True, timeout=900)
    # numba's index of the kernel's entry point, where NUMBA_CACHE_DIR sends the cache
    assert list(cache.rglob("loop.advance-*.nbi"))
    assert kernel_cache.kernel_cached()
    assert not lock.exists()
