"""The result store under faults: damaged and foreign blocks, interrupts, concurrent writers.

The expected results are always those of an undamaged, uninterrupted run of the same
configuration with no store at all, so nothing read back from disk is trusted in the check.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rocsafe_dbn._atomic import remove_stale_temporaries
from rocsafe_dbn.simulation import config_from_dict, run_experiment
from rocsafe_dbn.simulation.results import ResultStore

SMALL = {"grid": {"rows": 3, "cols": 3}, "search": {"strategy": ["random", "saccadic"]},
         "run": {"runs": 12, "block_size": 4, "seed": 7}}


def small_config():
    return config_from_dict(SMALL)


@pytest.fixture(scope="module")
def reference():
    """Records of an undamaged run kept in memory only."""
    result = run_experiment(small_config(), out=None, progress=False)
    return {r.label: r.arrays for r in result.records}


def assert_same_records(result, reference) -> None:
    for records in result.records:
        for name, array in reference[records.label].items():
            np.testing.assert_array_equal(records.arrays[name], array, err_msg=name)


def block_file(root: Path, team: str, block: int) -> Path:
    (path,) = root.glob(f"*/{team}/block_{block:05d}_*.npz")
    return path


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def empty(path: Path) -> None:
    path.write_bytes(b"")


def flip_a_bit(path: Path) -> None:
    # A bit of the array data itself (the last byte of ``ttd``), not of the zip's bookkeeping
    # (a flipped time stamp would change nothing that is read).
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("ttd.npy")
    data = bytearray(path.read_bytes())
    offset = info.header_offset
    name_length = int.from_bytes(data[offset + 26:offset + 28], "little")
    extra_length = int.from_bytes(data[offset + 28:offset + 30], "little")
    start = offset + 30 + name_length + extra_length  # the member's bytes
    data[start + info.compress_size - 1] ^= 0x10
    path.write_bytes(bytes(data))


def rewrite_one_value(path: Path) -> None:
    # A well-formed archive whose contents no longer match the checksum stored in it: the
    # zip's own CRCs are right, so only the block's checksum can tell.
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["ttd"] = arrays["ttd"].copy()
    arrays["ttd"][0] += 1
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)


@pytest.mark.parametrize("damage", [truncate, empty, flip_a_bit, rewrite_one_value],
                         ids=["truncated", "emptied", "bit-flipped", "altered"])
def test_a_damaged_block_is_reported_and_recomputed(damage, reference, tmp_path, capfd):
    run_experiment(small_config(), out=tmp_path, progress=False)
    victim = block_file(tmp_path, "saccadic", 1)
    damage(victim)
    capfd.readouterr()
    again = run_experiment(small_config(), out=tmp_path, progress=False)
    err = capfd.readouterr().err
    assert str(victim) in err and "simulating it again" in err
    assert again.simulated_blocks == 1  # only the damaged one
    assert_same_records(again, reference)
    third = run_experiment(small_config(), out=tmp_path, progress=False)  # replaced whole
    assert third.simulated_blocks == 0
    assert capfd.readouterr().err == ""


def test_a_block_copied_over_another_is_foreign(reference, tmp_path, capfd):
    run_experiment(small_config(), out=tmp_path, progress=False)
    source, victim = block_file(tmp_path, "random", 0), block_file(tmp_path, "random", 2)
    victim.write_bytes(source.read_bytes())  # a valid block, of another index
    capfd.readouterr()
    again = run_experiment(small_config(), out=tmp_path, progress=False)
    err = capfd.readouterr().err
    assert str(victim) in err and "another run" in err
    assert again.simulated_blocks == 1
    assert_same_records(again, reference)


def test_a_block_of_another_configuration_is_foreign(tmp_path):
    other = config_from_dict({**SMALL, "run": {**SMALL["run"], "seed": 8}})
    run_experiment(other, out=tmp_path / "other", progress=False)
    config = small_config()
    run_experiment(config, out=tmp_path / "mine", progress=False)
    source = block_file(tmp_path / "other", "random", 0)
    victim = block_file(tmp_path / "mine", "random", 0)
    victim.write_bytes(source.read_bytes())
    lines: list[str] = []
    store = ResultStore(tmp_path / "mine", config.fingerprint(), config.to_dict(), report=lines.append)
    assert store.load("random", 0, 4) is None
    assert len(lines) == 1 and other.fingerprint() in lines[0] and str(victim) in lines[0]


def test_stale_temporaries_are_removed_and_live_ones_kept(tmp_path):
    folder = tmp_path / "store"
    folder.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = folder / f"block_00000_4.npz.{dead.stdout.strip()}.abcdefgh.tmp"
    live = folder / f"block_00001_4.npz.{os.getpid()}.abcdefgh.tmp"
    stale.write_bytes(b"half")
    live.write_bytes(b"half")
    assert remove_stale_temporaries(folder) == [stale]
    assert live.exists() and not stale.exists()


def cli(*args: str, cwd: Path, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rocsafe_dbn.cli.main", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


# Slow enough that the run is still going when the signal arrives: the compiled kernel would
# finish every block within a second of the first (and a signal to an exiting interpreter
# kills it without a word), so the agents run the exact filter on the vectorised loop.
SLOW = """
[grid]
rows = 12
cols = 12
[model]
filter = "exact"
[search]
strategy = "random"
[run]
runs = 1000
block_size = 100
seed = 3
"""


def test_sigint_during_a_two_worker_run_stops_promptly_and_resumes(tmp_path):
    (tmp_path / "slow.toml").write_text(SLOW)
    args = ("simulate", "slow.toml", "--out", "store", "--workers", "2", "--json", "--no-plots")
    process = cli(*args, cwd=tmp_path)
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob("store/*/random/*.npz")):  # at least one block finished
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no block was stored"
        time.sleep(0.2)
    assert process.poll() is None, "the run ended before it could be interrupted"
    process.send_signal(signal.SIGINT)
    try:
        out, err = process.communicate(timeout=20)  # seconds, not the ~9 blocks left
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    assert process.returncode == 130, err
    assert "Traceback" not in err and "again to resume" in err
    kept = list(tmp_path.glob("store/*/random/*.npz"))
    assert 0 < len(kept) < 10
    assert not list(tmp_path.rglob("*.tmp"))
    rerun = cli(*args, cwd=tmp_path)
    out, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err
    expected = run_experiment(config_from_dict(_toml(SLOW)), out=None, progress=False)
    got = json.loads(out)["results"]
    assert got == [json.loads(json.dumps(s.to_json())) for s in expected.summaries]


def _toml(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


def test_concurrent_runs_on_one_store_all_succeed(tmp_path):
    (tmp_path / "s.toml").write_text(
        "[grid]\nrows = 3\ncols = 3\n[search]\nstrategy = \"saccadic\"\n[run]\nruns = 8\n"
        "block_size = 4\n")
    runs = [cli("simulate", "s.toml", "--out", "store", cwd=tmp_path) for _ in range(4)]
    outputs = [p.communicate(timeout=300) for p in runs]
    for process, (out, err) in zip(runs, outputs):
        assert process.returncode == 0, err
        assert "saccadic" in out  # each printed its table
    tables = {out.split("\n\nfigures")[0] for out, _ in outputs}
    assert len(tables) == 1
    assert not list(tmp_path.rglob("*.tmp"))
    figures = list(tmp_path.glob("store/*/figures/*.png"))
    assert figures and all(f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in figures)  # whole PNGs
