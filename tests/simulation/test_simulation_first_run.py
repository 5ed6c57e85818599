"""The first run after installing: while the kernel is not compiled, static searches run on
the vectorised loop (the same records) and the kernel compiles in a background process."""

import json
import os
import pickle
import subprocess
import sys
from importlib.metadata import version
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


# After the compile, a search of each kind the kernels run (every strategy, teams, lossy
# links, a moving target in the world and in the model, the radiation sensor, the occupancy
# method, with and without run 0's trace) must compile nothing: numba's dispatchers count a
# cache miss for every specialisation they compile.
EVERY_KIND = """
import json
from rocsafe_dbn.simulation import config_from_dict, run_experiment
from rocsafe_dbn.simulation.kernels import loop, occupancy, trace
kinds = [
    {"search": {"strategy": ["random", "saccadic", "epsilon_greedy", "sweep", "cost_weighted"]}},
    {"search": {"agents": 3, "strategy": "saccadic"}},
    {"search": {"agents": 2, "strategy": "saccadic"},
     "comms": {"model": "inverse_distance", "range": 2}},
    {"world": {"motion": "random_walk"}},
    {"world": {"motion": "random_walk"}, "model": {"motion": "random_walk"}},
    {"sensor": {"kind": "radiation"}, "world": {"motion": "random_walk"}},
    {"search": {"method": "occupancy", "agents": 2, "strategy": ["random", "saccadic"]}},
    {"search": {"method": "occupancy"}, "sensor": {"kind": "radiation"}},
]
loops = set()
for trace_run_zero in (False, True):
    for kind in kinds:
        raw = {"grid": {"rows": 3, "cols": 3}, "run": {"runs": 4, "block_size": 2}, **kind}
        result = run_experiment(config_from_dict(raw), progress=False, background_compile=False,
                                first_run_trace=trace_run_zero)
        loops |= set(result.loop_names().values())
misses = {f"{module.__name__}.{name}": sum(f.stats.cache_misses.values())
          for module in (loop, occupancy, trace) for name, f in vars(module).items()
          if hasattr(f, "stats") and hasattr(f, "signatures")}
print(json.dumps({"loops": sorted(loops), "misses": misses}))
"""


def test_the_compile_fills_the_cache_for_every_kind_of_search_and_removes_its_lock(
        tmp_path, monkeypatch):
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
    later = subprocess.run([sys.executable, "-c", EVERY_KIND], env=env, check=True,
                           timeout=900, capture_output=True, text=True)
    seen = json.loads(later.stdout)
    assert seen["loops"] == ["compiled kernel", "compiled occupancy kernel"]
    assert seen["misses"]["rocsafe_dbn.simulation.kernels.loop.advance"] == 0  # it is counted
    assert {name: n for name, n in seen["misses"].items() if n} == {}


def _index(folder: Path, written_by: str) -> Path:
    """A numba index file as numba writes it: its release pickled first."""
    folder.mkdir(parents=True, exist_ok=True)
    index = folder / f"loop.advance-1.py{sys.version_info.major}{sys.version_info.minor}.nbi"
    index.write_bytes(pickle.dumps(written_by) + pickle.dumps(((0.0, 0), {})))
    return index


def test_a_cache_from_another_numba_release_or_older_than_its_source_is_not_ready(
        tmp_path, monkeypatch):
    kernels = tmp_path / "kernels"
    kernels.mkdir()
    (kernels / "loop.py").write_text("# the kernel's source\n")
    monkeypatch.setattr(kernel_cache, "KERNELS", kernels)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert not kernel_cache.kernel_cached()  # no cache at all
    index = _index(kernels / "__pycache__", "0.0.0")
    assert not kernel_cache.kernel_cached()  # written by a numba that is not installed
    index.write_bytes(pickle.dumps(version("numba")) + pickle.dumps(((0.0, 0), {})))
    assert kernel_cache.kernel_cached()
    source_time = (kernels / "loop.py").stat().st_mtime
    os.utime(index, (source_time - 10, source_time - 10))  # the source changed since
    assert not kernel_cache.kernel_cached()
