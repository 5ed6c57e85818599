"""The figures of ``experiments`` drawn in a worker process, and the figures' fixed layouts.

The worker must write the very files the caller's process writes (compared pixel for pixel
with PIL), raise a figure's error in the caller, and leave nothing half-written and no
process behind when the command is interrupted. The fixed margins that replace
``tight_layout`` must not clip any text, for the widest labels the figures get.
"""

from __future__ import annotations

import multiprocessing
import time

import matplotlib
import numpy as np
import pytest
from PIL import Image

import rocsafe_dbn.simulation.experiments as experiments
from rocsafe_dbn.plotting import belief_maps, belief_traces, ttd_histograms
from rocsafe_dbn.simulation.experiments import reproduce
from rocsafe_dbn.simulation.report import FigureJob, FigureWriter
from rocsafe_dbn.simulation.results import Records
from rocsafe_dbn.sprt import SPRT

matplotlib.use("Agg")

CONFIGS = ("""# two strategies, a small grid: quick
[grid]
rows = 4
cols = 5
[search]
strategy = ["random", "saccadic"]
""", """[grid]
rows = 3
cols = 6
[model]
p_present = 0.75
[search]
strategy = ["saccadic"]
""")


@pytest.fixture
def folder(tmp_path):
    configs = tmp_path / "configs"
    configs.mkdir()
    for i, text in enumerate(CONFIGS):
        (configs / f"c{i}.toml").write_text(text)
    return configs


def files(root):
    return {p.relative_to(root): p for p in root.rglob("*")
            if p.is_file() and "store" not in p.relative_to(root).parts}


def test_the_worker_writes_the_files_written_in_process(folder, tmp_path):
    reproduce([folder], tmp_path / "here", runs=20, progress=False, figure_worker=False)
    reproduce([folder], tmp_path / "worker", runs=20, progress=False, figure_worker=True)
    here, worker = files(tmp_path / "here"), files(tmp_path / "worker")
    # c0: histograms, then a trace and a map per strategy (2); c1: the same for one.
    assert sum(p.suffix == ".png" for p in here.values()) == (1 + 2 * 2) + (1 + 2 * 1)
    assert set(here) == set(worker)
    for name, path in here.items():
        if path.suffix == ".png":
            np.testing.assert_array_equal(np.asarray(Image.open(path)),
                                          np.asarray(Image.open(worker[name])), err_msg=str(name))
        else:
            assert path.read_bytes() == worker[name].read_bytes(), name
    assert not multiprocessing.active_children()


def test_an_error_in_a_figure_stops_the_command_and_names_the_file(folder, tmp_path):
    out = tmp_path / "out"
    # A folder where the first figure of c0 goes: renaming the written PNG onto it fails
    # in the worker.
    (out / "c0" / "ttd_histograms.png").mkdir(parents=True)
    with pytest.raises(IsADirectoryError) as raised:
        reproduce([folder], out, runs=20, progress=False)
    assert any("c0/ttd_histograms.png" in note for note in raised.value.__notes__)
    assert not (out / "summary.md").exists()  # the command stopped, as in process
    assert not list(out.rglob("*.tmp"))
    assert not multiprocessing.active_children()


def test_an_interrupt_leaves_whole_files_and_no_worker(folder, tmp_path, monkeypatch):
    real = experiments.run_experiment
    calls = []

    def interrupted_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:  # Ctrl-C while c1 searches, c0's figures queued or drawing
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(experiments, "run_experiment", interrupted_second)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        reproduce([folder], out, runs=20, progress=False)
    assert not multiprocessing.active_children()
    assert not list(out.rglob("*.tmp"))
    for png in out.rglob("*.png"):  # whatever was written is whole
        with Image.open(png) as image:
            image.verify()
    assert (out / "c0" / "table.md").exists() and not (out / "c1").exists()


def assert_no_text_clipped(fig):
    # The box of everything drawn (titles, labels, the tick labels in view, legends, colour
    # bars), in inches, inside the figure's.
    fig.canvas.draw()
    drawn = fig.get_tightbbox(fig.canvas.get_renderer())
    width, height = fig.get_size_inches()
    assert drawn.x0 >= 0 and drawn.y0 >= 0 and drawn.x1 <= width and drawn.y1 <= height, drawn


def test_histograms_of_six_digit_counts_are_not_clipped():
    # 200,000 runs, 150,000 with one TTD: a six-digit count on the y axis.
    ttd = np.r_[np.full(150_000, 40), np.arange(50_000) % 9000]
    records = [Records(label, {"ttd": ttd}, np.zeros((0, 0)), np.zeros((0, 0)))
               for label in ("random", "epsilon_greedy")]
    fig = ttd_histograms(records)
    # The 150,000 runs at 40 share a bin: its count has six digits.
    assert max(p.get_height() for p in fig.axes[0].patches) >= 150_000
    assert_no_text_clipped(fig)


def test_traces_of_long_runs_are_not_clipped():
    steps, runs = 25_000, 3  # five-digit step numbers on the x axis
    trace = np.linspace(0.5, 0.9, steps)[:, None] * np.ones(runs)
    arrays = {"correct": np.ones((runs, 1), bool), "n_found": np.ones(runs, int)}
    fig = belief_traces(Records("saccadic", arrays, trace, np.zeros((0, 0))), SPRT(0.1, 0.15), 0.0)
    assert_no_text_clipped(fig)


@pytest.mark.parametrize("rows, cols", [(20, 20), (3, 12), (12, 3)])
def test_maps_and_their_colour_bars_are_not_clipped_and_do_not_overlap(rows, cols):
    n = rows * cols
    rng = np.random.default_rng(0)
    # Small, close beliefs: the colour bars get long tick labels ("0.00125").
    cells = 0.5 / n * (1 + 0.2 * rng.random((3, n)))
    beliefs = np.c_[cells, 1 - cells.sum(axis=1)]
    fig = belief_maps(beliefs, rows, cols, (1, 5, 20), targets=[0])
    assert_no_text_clipped(fig)
    renderer = fig.canvas.get_renderer()
    maps = [ax for ax in fig.axes if ax.get_images()]
    bars = [ax for ax in fig.axes if not ax.get_images()]
    assert len(maps) == len(bars) == 3
    for bar, next_map in zip(bars, maps[1:]):
        labels = [t.get_window_extent(renderer) for t in bar.get_yticklabels() if t.get_text()]
        assert labels and max(e.x1 for e in labels) < next_map.get_window_extent(renderer).x0
    for ax in maps:  # the map's box has the grid's shape (square cells)
        extent = ax.get_window_extent(renderer)
        assert extent.width / extent.height == pytest.approx(cols / rows, rel=0.02)


class _Sleeper(FigureJob):
    """A figure job that sleeps instead of drawing, then writes an empty file."""

    def write(self):
        time.sleep(self.kwargs["seconds"])
        self.path.write_bytes(b"")
        return self.path


def test_a_figure_finished_before_an_earlier_one_is_collected(tmp_path):
    # Two workers: the later job finishes while the earlier one still sleeps. Jobs hold
    # arrays, so comparing two with == raises; collecting the finished one used to compare it
    # with the earlier one (list.remove) and failed with "The truth value of an array ... is
    # ambiguous", stopping `experiments` whenever a later figure finished first.
    slow = _Sleeper("none", (np.zeros(3),), {"seconds": 3.0}, tmp_path / "slow.png")
    fast = _Sleeper("none", (np.ones(3),), {"seconds": 0.0}, tmp_path / "fast.png")
    with FigureWriter(2) as figures:
        figures.submit([slow, fast])
        deadline = time.monotonic() + 30
        while not fast.path.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert fast.path.exists() and not slow.path.exists()
        time.sleep(0.1)  # the worker has reported the job done
        figures.submit([])  # collects the finished job
    assert slow.path.exists()
