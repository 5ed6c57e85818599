"""Figures of Monte Carlo searches.

The user's matplotlib backend is left alone (a notebook keeps its inline figures); files are
written with ``Figure.savefig``, which needs no display.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.layout_engine import PlaceHolderLayoutEngine

from rocsafe_dbn._atomic import atomic_path
from rocsafe_dbn.sprt import SPRT

# Fixed margins, in inches, instead of ``tight_layout``: its layout pass measures every tick
# label and title once more before the drawing that is saved (about a fifth of a figure's
# cost). They are sized for the widest labels these figures get (counts up to six digits,
# probabilities to five decimals), so nothing is clipped whatever the data.
LEFT_IN = 0.85    # y tick labels and the y label
RIGHT_IN = 0.2    # half of the last x tick label
TOP_IN = 0.32     # a title
BOTTOM_IN = 0.52  # x tick labels and the x label
GAP_IN = 0.38     # between stacked axes: the lower one's title


# A belief map's panel: a square of MAP_PANEL_IN, the map within a square of MAP_SIDE_IN (its
# title above), then its colour bar and the bar's tick labels (up to "0.00125" at 9 points).
MAP_PANEL_IN = 3.0
MAP_SIDE_IN = 2.0
MAP_LEFT_IN = 0.1
MAP_BOTTOM_IN = 0.4
CBAR_PAD_IN = 0.08
CBAR_WIDTH_IN = 0.1
CBAR_MIN_IN = 1.2
CBAR_FONT_PT = 9


def _stacked_margins(fig: Figure, rows: int) -> None:
    """Fixed margins for ``rows`` axes stacked in one column, each with a title."""
    width, height = fig.get_size_inches()
    axes_height = (height - TOP_IN - BOTTOM_IN - (rows - 1) * GAP_IN) / rows
    fig.subplots_adjust(left=LEFT_IN / width, right=1 - RIGHT_IN / width,
                        top=1 - TOP_IN / height, bottom=BOTTOM_IN / height,
                        hspace=GAP_IN / axes_height)


def ttd_histograms(records: Sequence, bins: int = 40) -> Figure:
    """One histogram of time to decision per team (``records``: :class:`Records`)."""
    fig, axes = plt.subplots(len(records), 1, figsize=(7, 2.2 * len(records)), squeeze=False,
                             sharex=True)
    top = max(float(np.percentile(r.arrays["ttd"], 99)) for r in records)
    edges = np.linspace(0, max(top, 1.0), bins + 1)
    for ax, rec in zip(axes[:, 0], records):
        ttd = rec.arrays["ttd"]
        ax.hist(ttd, bins=edges, color="tab:blue", alpha=0.8)
        ax.axvline(ttd.mean(), color="k", linestyle="--", linewidth=1, label=f"mean {ttd.mean():.1f}")
        ax.set_ylabel("runs")
        ax.set_title(rec.label, fontsize=10, loc="left")
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time to decision (readings); 99th percentile shown")
    _stacked_margins(fig, len(records))
    return fig


def time_histograms(records: Sequence, bins: int = 40) -> Figure:
    """One histogram of the time to decision in seconds per team of a search in seconds
    (``records``: :class:`Records` with ``time_s``)."""
    for rec in records:
        if "time_s" not in rec.arrays:
            raise ValueError(f"time_histograms needs the records of a search in seconds ([grid] "
                             f"spacing_m and [[drone]] tables); {rec.label}'s are counted in "
                             f"readings: plot them with ttd_histograms")
    fig, axes = plt.subplots(len(records), 1, figsize=(7, 2.2 * len(records)), squeeze=False,
                             sharex=True)
    top = max(float(np.percentile(r.arrays["time_s"], 99)) for r in records)
    edges = np.linspace(0, max(top, 1.0), bins + 1)
    for ax, rec in zip(axes[:, 0], records):
        seconds = rec.arrays["time_s"]
        ax.hist(seconds, bins=edges, color="tab:orange", alpha=0.8)
        ax.axvline(seconds.mean(), color="k", linestyle="--", linewidth=1,
                   label=f"mean {seconds.mean():.0f} s")
        ax.set_ylabel("runs")
        ax.set_title(rec.label, fontsize=10, loc="left")
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time to decision (s, from take-off); 99th percentile shown")
    _stacked_margins(fig, len(records))
    return fig


def seconds_vs_readings(summaries: Sequence, title: str = "") -> Figure:
    """Each strategy's mean time to decision in readings against seconds, with 95 % intervals
    of the means (``summaries``: :class:`Summary` of a search in seconds). A strategy low on one
    axis and high on the other is the ranking that readings alone hide."""
    for s in summaries:
        if s.mean_time_s is None:
            raise ValueError(f"seconds_vs_readings needs the summaries of a search in seconds "
                             f"([grid] spacing_m and [[drone]] tables); {s.strategy}'s are "
                             f"counted in readings only")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    markers = "osD^vP*Xh<>"
    for i, s in enumerate(summaries):
        half_r = 1.96 * s.sd_ttd / np.sqrt(s.runs)
        half_t = 1.96 * s.sd_time_s / np.sqrt(s.runs)
        ax.errorbar(s.mean_ttd, s.mean_time_s, xerr=half_r, yerr=half_t, capsize=3,
                    fmt=markers[i % len(markers)],
                    label=f"{s.strategy}: {s.mean_ttd:.0f} readings, {s.mean_time_s:.0f} s")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("mean time to decision (readings)")
    ax.set_ylabel("mean time to decision (s, from take-off)")
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def belief_traces(record, sprt: SPRT, prior_log_odds: float, max_traces: int = 6) -> Figure:
    """Belief in presence over time for a few runs of block 0, with both SPRT thresholds.

    Runs that stopped wrongly (concluded absent, or returned a cell with no target) are
    drawn first in red, so at least one is shown when the block has any.
    """
    trace = record.trace
    fig, ax = plt.subplots(figsize=(7, 3.5))
    if trace.size == 0:
        ax.text(0.5, 0.5, "no trace recorded", ha="center")
        return fig
    runs = trace.shape[1]
    a = record.arrays
    correct = a["correct"][:runs].sum(axis=1)
    wrong = np.flatnonzero((a["n_found"][:runs] != correct) | (a["n_found"][:runs] == 0))
    right = np.flatnonzero(~np.isin(np.arange(runs), wrong))
    chosen = list(wrong[:2]) + list(right[: max_traces - min(len(wrong), 2)])
    steps = np.arange(1, trace.shape[0] + 1)
    for i in chosen:
        colour = "tab:red" if i in wrong else "tab:blue"
        ax.plot(steps, trace[:, i], color=colour, linewidth=1, alpha=0.8)
    thresholds = sprt.presence_thresholds(prior_log_odds)
    ax.axhline(thresholds.upper, color="k", linestyle="--", linewidth=1,
               label=f"accept present ({thresholds.upper:.3f})")
    ax.axhline(thresholds.lower, color="k", linestyle=":", linewidth=1,
               label=f"accept absent ({thresholds.lower:.3f})")
    ax.set_xlabel("step")
    ax.set_ylabel("P(target present | readings)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{record.label}: belief traces (red: stopped wrongly)", fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    _stacked_margins(fig, 1)
    return fig


def belief_maps(beliefs: np.ndarray, rows: int, cols: int, steps: Sequence[int],
                targets: Sequence[int] | Sequence[Sequence[int]] = (),
                drones: Sequence[int] | None = None) -> Figure:
    """Heat maps of beliefs (``(k, n+1)``, ``absent`` last) at the given steps.

    ``targets`` marks the true targets (red crosses): one list for all maps (a static target)
    or one list per map (a moving one; -1 entries are absent targets). ``drones`` marks the
    drone's cell in each map (white circles).
    """
    per_map = [list(t) if isinstance(t, (list, tuple, np.ndarray)) else None for t in targets]
    if not per_map or any(t is None for t in per_map):
        per_map = [list(targets)] * len(steps)  # type: ignore[list-item]
    shown = [(i, s, b) for i, (s, b) in enumerate(zip(steps, beliefs)) if np.isfinite(b).all()]
    fig = plt.figure(figsize=(MAP_PANEL_IN * max(len(shown), 1), MAP_PANEL_IN))
    if not shown:
        fig.add_subplot()
    width, height = fig.get_size_inches()
    # Each map in a fixed box of its panel, shaped like the grid and centred in the square (a
    # narrow map keeps its title inside the panel), its colour bar beside it (as tall as the
    # map, or CBAR_MIN_IN where the map is flat).
    map_w = MAP_SIDE_IN * min(1.0, cols / rows)
    map_h = MAP_SIDE_IN * min(1.0, rows / cols)
    bar_h = max(map_h, min(CBAR_MIN_IN, MAP_SIDE_IN))
    middle = MAP_BOTTOM_IN + MAP_SIDE_IN / 2
    for j, (i, step, belief) in enumerate(shown):
        left = j * MAP_PANEL_IN + MAP_LEFT_IN + (MAP_SIDE_IN - map_w) / 2
        ax = fig.add_axes((left / width, (middle - map_h / 2) / height, map_w / width, map_h / height))
        cax = fig.add_axes(((left + map_w + CBAR_PAD_IN) / width, (middle - bar_h / 2) / height,
                            CBAR_WIDTH_IN / width, bar_h / height))
        image = ax.imshow(belief[:-1].reshape(rows, cols), cmap="viridis", origin="upper")
        for t in per_map[i] or ():
            if int(t) >= 0:
                ax.plot(int(t) % cols, int(t) // cols, marker="x", color="red", markersize=8)
        if drones is not None:
            d = int(drones[i])
            ax.plot(d % cols, d // cols, marker="o", markerfacecolor="none", color="white", markersize=9)
        ax.set_title(f"step {step}, P(absent) = {belief[-1]:.2f}", fontsize=9)
        ax.set_xticks([]), ax.set_yticks([])
        fig.colorbar(image, cax=cax).ax.tick_params(labelsize=CBAR_FONT_PT)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG (whole: a temporary file, then renamed) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        # What ``tight_layout`` leaves behind: it lays nothing out, but makes ``savefig`` draw
        # the whole figure once more before the drawing it writes (about 40 % of a save).
        fig.set_layout_engine(None)
    try:
        # A unique temporary name: several runs may write the same figure at once. zlib level 1
        # instead of 6: the same pixels, written in a fraction of the time, files ~1.3x larger.
        with atomic_path(path) as temporary:
            fig.savefig(temporary, dpi=110, format="png", pil_kwargs={"compress_level": 1})
    finally:
        plt.close(fig)
    return path
