"""The figures ``write_figures`` writes: which files, and what their axes hold (not pixels).

Each expected value is computed here from the result's records with numpy, independently of
the plotting code, so a faster way of drawing (figures reused, layouts fixed, ...) that drops,
adds or mixes up any plotted data fails here.
"""

from __future__ import annotations

import numpy as np
import pytest

from rocsafe_dbn.simulation import config_from_dict, run_experiment
from rocsafe_dbn.simulation.engine import SNAPSHOT_STEPS


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    """The result, the files written and, for each file, the Figure that was saved to it."""
    import rocsafe_dbn.plotting as plotting
    from rocsafe_dbn.simulation.report import write_figures

    result = run_experiment(config_from_dict({"run": {"runs": 60, "block_size": 30}}),
                            progress=False)
    saved: dict[str, object] = {}
    real_save = plotting.save

    def spy(fig, path):
        # Read the axes before save closes the figure.
        saved[path.name] = [(ax.get_title(loc="left") or ax.get_title(), ax.get_xlabel(),
                             ax.get_ylabel(), [p.get_height() for p in ax.patches],
                             [line.get_xydata().copy() for line in ax.get_lines()],
                             [im.get_array().copy() for im in ax.get_images()])
                            for ax in fig.axes]
        return real_save(fig, path)

    patch = pytest.MonkeyPatch()
    patch.setattr(plotting, "save", spy)
    try:
        written = write_figures(result, tmp_path_factory.mktemp("figures"))
    finally:
        patch.undo()
    return result, written, saved


def safe(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in label)


def test_the_set_of_files(drawn):
    result, written, saved = drawn
    # One histogram figure for the experiment, then a trace and a map per team (the default
    # grid is a full lattice).
    expected = {"ttd_histograms.png"} | {f"{kind}_{safe(r.label)}.png" for r in result.records
                                         for kind in ("traces", "belief_maps")}
    assert {p.name for p in written} == expected == set(saved)
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)


def test_the_histograms_hold_each_teams_ttd(drawn):
    result, _, saved = drawn
    axes = saved["ttd_histograms.png"]
    assert len(axes) == len(result.records)
    # The shared edges: 40 bins from 0 to the largest 99th percentile of the teams.
    top = max(float(np.percentile(r.arrays["ttd"], 99)) for r in result.records)
    edges = np.linspace(0, max(top, 1.0), 41)
    for (title, _, ylabel, heights, lines, _), rec in zip(axes, result.records):
        counts, _ = np.histogram(rec.arrays["ttd"], bins=edges)
        assert title == rec.label and ylabel == "runs"
        np.testing.assert_array_equal(heights, counts)
        assert lines[0][0, 0] == pytest.approx(rec.arrays["ttd"].mean())  # the mean's line
    assert axes[-1][1].startswith("time to decision (readings)")


def test_the_traces_are_runs_of_block_0(drawn):
    result, _, saved = drawn
    for rec in result.records:
        (title, xlabel, ylabel, _, lines, _), = saved[f"traces_{safe(rec.label)}.png"]
        assert title.startswith(rec.label) and xlabel == "step"
        assert ylabel == "P(target present | readings)"
        curves = [xy for xy in lines if len(xy) == rec.trace.shape[0]
                  and np.array_equal(xy[:, 0], np.arange(1, rec.trace.shape[0] + 1))]
        # Up to six runs drawn, each one column of the recorded trace.
        assert 1 <= len(curves) <= min(6, rec.trace.shape[1])
        columns = [rec.trace[:, i] for i in range(rec.trace.shape[1])]
        for xy in curves:
            assert any(np.array_equal(xy[:, 1], c, equal_nan=True) for c in columns)


def test_the_maps_are_the_snapshots(drawn):
    result, _, saved = drawn
    grid = result.scenario.models[0].grid
    for rec in result.records:
        axes = saved[f"belief_maps_{safe(rec.label)}.png"]
        maps = [a for a in axes if a[5] and a[0].startswith("step")]
        shown = [(s, b) for s, b in zip(SNAPSHOT_STEPS, rec.snapshots) if np.isfinite(b).all()]
        assert len(maps) == len(shown)
        for (title, *_, images), (step, belief) in zip(maps, shown):
            assert title == f"step {step}, P(absent) = {belief[-1]:.2f}"
            np.testing.assert_array_equal(images[0], belief[:-1].reshape(grid.rows, grid.cols))
