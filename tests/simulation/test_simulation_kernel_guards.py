"""The compiled kernel's guards: inputs checked before it runs (numba does not check bounds),
and Ctrl-C during a compiled simulate answered with one line and exit code 130."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rocsafe_dbn.choices import CommsModel
from rocsafe_dbn.inference import BatchStaticTargetFilter
from rocsafe_dbn.models import search_model
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.simulation import build_scenario, config_from_dict, kernels, run_block, teams
from rocsafe_dbn.sprt import SPRT
from rocsafe_dbn.strategies.greedy import SaccadicStrategy


def lowered(n_rows: int = 3, n_cols: int = 4, runs: int = 5):
    """A valid one-agent saccadic block on a small grid, lowered."""
    grid = Grid.lattice(n_rows, n_cols)
    n = grid.n_cells
    prior = np.tile(np.append(np.full(n, 0.5 / n), 0.5), (runs, 1))
    filt = BatchStaticTargetFilter(prior)
    strategy = SaccadicStrategy(grid)
    starts = np.zeros((runs, 1), dtype=np.int64)
    return kernels.lower(
        filt, filt.prior_log_odds.copy(), np.full((runs, 1), 2), starts,
        [(strategy, np.array([0]))], [strategy.initial_memory(starts, np.random.default_rng(0))],
        grid, np.array([[0.2, 0.15]]), np.array([[0.2, 0.15]]), np.array([0]),
        SPRT(0.1, 0.15), 1, 500, CommsModel.PERFECT, 0.0, 0, ())


def test_a_valid_plan_passes_and_runs():
    plan, state = lowered()
    out = kernels.run_search(plan, state, np.random.default_rng(1))
    assert (out.agent_ttd >= 1).all()


@pytest.mark.parametrize(("field", "bad", "named"), [
    # A grid with fewer cell coordinates than the beliefs have cells (a model file whose
    # layout is shorter than its variables): the kernel would read past the coordinates.
    ("coordinates", lambda p, s: np.zeros((7, 2)), "grid"),
    ("cycle", lambda p, s: np.array([0, 99]), None),
    ("all_cells", lambda p, s: np.where(p.all_cells == 3, 12, p.all_cells), "candidates cells"),
    ("all_count", lambda p, s: np.zeros_like(p.all_count), "candidates"),
    ("reading_order", lambda p, s: np.array([1]), "reading_order"),
    ("true_fpr", lambda p, s: np.zeros(2), "true_fpr"),
])
def test_an_input_out_of_bounds_is_refused_before_the_kernel_runs(field, bad, named):
    plan, state = lowered()
    if field == "cycle":  # a sweep with a cell past the grid's 12
        plan = plan._replace(agent_code=np.array([kernels.SWEEP]),
                             group_code=np.array([kernels.SWEEP]), cycle=bad(plan, state))
        named = "sweep path"
    else:
        plan = plan._replace(**{field: bad(plan, state)})
    with pytest.raises(kernels.KernelInputError, match=named):
        kernels.run_search(plan, state, np.random.default_rng(1))


@pytest.mark.parametrize(("field", "value", "named"), [
    ("positions", np.full((5, 1), 12), "start cells"),
    ("targets", np.full((5, 1), -2), "target cells"),
    ("w", np.zeros((5, 14)), "grid"),  # beliefs over 13 cells on a 12-cell grid
])
def test_a_state_out_of_bounds_is_refused(field, value, named):
    plan, state = lowered()
    state = state._replace(**{field: value})
    with pytest.raises(kernels.KernelInputError, match=named):
        kernels.run_search(plan, state, np.random.default_rng(1))


def test_a_model_file_with_a_too_short_layout_is_refused_not_run(tmp_path):
    # A 36-cell model whose layout lists 30 cells: refused with an error, never a crash or a
    # result; run in a child process so that a segfault would fail the test, not kill it.
    model = search_model(6, 6, 0.2, 0.15)
    path = tmp_path / "short.json"
    model.save(path)
    raw = json.loads(path.read_text())
    raw["layout"]["cells"] = raw["layout"]["cells"][:30]
    path.write_text(json.dumps(raw))
    script = (
        "import sys\n"
        "from rocsafe_dbn.simulation import build_scenario, config_from_dict, run_block, teams\n"
        f"c = config_from_dict({{'model': {{'file': {str(path)!r}}}, 'grid': {{'rows': 6, 'cols': 6}},"
        " 'run': {'runs': 4, 'block_size': 4}})\n"
        "try:\n"
        "    run_block(build_scenario(c), teams(c)[0], 0, 4)\n"
        "except ValueError as error:\n"
        "    print('refused:', error)\n"
        "    sys.exit(3)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 3, (done.returncode, done.stderr[-2000:])
    assert "refused:" in done.stdout


def test_the_kernel_ran_for_the_guarded_workload():
    # The Ctrl-C test below relies on this workload reaching the compiled kernel.
    config = config_from_dict(tomllib_loads(LONG.replace("runs = 3000", "runs = 8")
                                            .replace("block_size = 3000", "block_size = 8")))
    calls = []
    original = kernels.run_search
    try:
        kernels.run_search = lambda *a, **k: calls.append(1) or original(*a, **k)
        run_block(build_scenario(config), teams(config)[0], 0, 8)
    finally:
        kernels.run_search = original
    assert calls


# One block long enough to be inside the kernel when the signal arrives (tens of seconds).
LONG = """
[grid]
rows = 40
cols = 40
[search]
strategy = "random"
[sprt]
alpha = 0.001
beta = 0.001
[run]
runs = 3000
block_size = 3000
seed = 3
"""


def tomllib_loads(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


def interrupted_simulate(folder: Path, config: str, warm_runs: int) -> tuple[str, int, str]:
    """Run ``simulate`` of the TOML text ``config`` in ``folder`` once warm (``warm_runs``
    runs, so numba's cache is filled), then again, sent SIGINT while its block runs in the
    kernel; returns the warm run's stdout and the interrupted one's exit code and stderr.
    (Also used by the occupancy kernel's Ctrl-C test.)"""
    (folder / "long.toml").write_text(config)
    # Compile (or load) the kernel first, so that the signal lands in the kernel, not in numba.
    warm = subprocess.run([sys.executable, "-m", "rocsafe_dbn.cli.main", "simulate",
                           "long.toml", "--runs", str(warm_runs), "--no-plots", "--json"],
                          cwd=folder, capture_output=True, text=True, timeout=600)
    assert warm.returncode == 0, warm.stderr[-2000:]
    process = subprocess.Popen([sys.executable, "-m", "rocsafe_dbn.cli.main", "simulate",
                                "long.toml", "--out", "store", "--no-plots", "--json"],
                               cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    time.sleep(6)  # imports, the models, then the one block in the kernel
    assert process.poll() is None, process.communicate()
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    return warm.stdout, process.returncode, err


def test_ctrl_c_during_a_compiled_simulate_prints_one_line_and_exits_130(tmp_path: Path):
    _, returncode, err = interrupted_simulate(tmp_path, LONG, warm_runs=4)
    assert returncode == 130, err[-2000:]
    assert "Traceback" not in err and "SystemError" not in err
    lines = [line for line in err.replace("\r", "\n").splitlines()
             if line.strip() and "blocks" not in line and "compiling" not in line]
    assert len(lines) == 1 and "interrupted" in lines[0], lines


def test_a_ctrl_c_during_the_last_chunk_is_raised_after_it_not_lost():
    # The kernel's driver notes Ctrl-C while a chunk runs and raises it between chunks; one
    # noted during the block's last chunk (no check follows) must still be raised.
    with pytest.raises(KeyboardInterrupt):
        with kernels._interrupts_between_chunks() as interrupted:
            signal.raise_signal(signal.SIGINT)  # what the user's Ctrl-C delivers
            assert interrupted()  # noted, not raised inside the kernel's call
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored
    with kernels._interrupts_between_chunks() as interrupted:  # no Ctrl-C: nothing raised
        assert not interrupted()
