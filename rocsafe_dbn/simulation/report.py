"""Tables and figures of an experiment: plain text, Markdown, CSV and PNG."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from rocsafe_dbn._atomic import atomic_path
from rocsafe_dbn.simulation.engine import SNAPSHOT_STEPS
from rocsafe_dbn.simulation.runner import ExperimentResult

COLUMNS = ("strategy", "runs", "mean_ttd", "sd_ttd", "false_negative_rate", "wrong_location_rate",
           "mean_distance", "undecided_rate", "disagreement_rate")


def rows(result: ExperimentResult) -> list[dict]:
    return [{k: s.to_json()[k] for k in COLUMNS} for s in result.summaries]


# What the columns count, printed under every text table (the Markdown table names the units
# in its header).
UNITS_NOTE = ("TTD: time to decision, in steps (each drone takes one reading a step)\n"
              "FN rate, wrong loc: fractions of runs; distance: the team's total travel a run, "
              "in cell units")


def text_table(result: ExperimentResult) -> str:
    header = f"{'strategy':<28}{'runs':>6}{'mean TTD':>10}{'SD TTD':>9}{'FN rate':>9}{'wrong loc':>10}{'distance':>10}"
    units = f"{'':<28}{'':>6}{'(steps)':>10}{'(steps)':>9}{'':>9}{'':>10}{'(cells)':>10}"
    lines = [header, units, "-" * len(header)]
    for s in result.summaries:
        lines.append(f"{s.strategy:<28}{s.runs:>6}{s.mean_ttd:>10.2f}{s.sd_ttd:>9.2f}"
                     f"{s.false_negative_rate:>9.3f}{s.wrong_location_rate:>10.3f}{s.mean_distance:>10.1f}")
    lines.append(UNITS_NOTE)
    if result.loops:  # which implementation ran (docs/performance.md)
        lines.append("loop: " + "; ".join(f"{label}: {name}"
                                          for label, name in result.loop_names().items()))
    survey = result.scenario.survey
    if survey is not None:  # the survey's readings are reported apart from the search's
        where = "flown first in every run" if survey.flown else f"read from {Path(survey.source).name}"
        took = "" if survey.time_s is None else f", {survey.time_s:.0f} s"
        lines.append(f"survey: {survey.n_readings} readings{took} before the search ({where}), not "
                     f"counted in TTD; decided by the survey alone: " + "; ".join(
                         f"{s.strategy}: {s.survey_decided_rate:.3f}" for s in result.summaries))
    k = result.scenario.target_limit
    if k > 1 or result.scenario.n_agents > 1:
        for s in result.summaries:
            lines.append(f"\n{s.strategy}: decision matrix (rows: cells returned 0..{k}; "
                         f"columns: correctly localised 0..{k})")
            for i, row in enumerate(s.decision_matrix):
                lines.append(f"  {i}: " + " ".join(f"{v:6.3f}" for v in row))
            if result.scenario.n_agents > 1:
                lines.append(f"  agents disagreed in {s.disagreement_rate:.3f} of runs")
    return "\n".join(lines)


def markdown_table(result: ExperimentResult, title: str = "") -> str:
    out = io.StringIO()
    if title:
        out.write(f"### {title}\n\n")
    out.write("| strategy | runs | mean TTD (steps) | SD TTD (steps) | FN rate | wrong location | "
              "mean distance (cells) |\n")
    out.write("| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n")
    for s in result.summaries:
        out.write(f"| {s.strategy} | {s.runs} | {s.mean_ttd:.2f} | {s.sd_ttd:.2f} | "
                  f"{s.false_negative_rate:.3f} | {s.wrong_location_rate:.3f} | {s.mean_distance:.1f} |\n")
    return out.getvalue()


def write_csv(result: ExperimentResult, path: Path, extra: dict | None = None) -> None:
    """The summary table as CSV (written whole: a temporary file, then renamed)."""
    extra = extra or {}
    with atomic_path(path) as temporary, open(temporary, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=[*extra, *COLUMNS])
        writer.writeheader()
        for row in rows(result):
            writer.writerow({**extra, **row})


def write_figures(result: ExperimentResult, directory: Path, prefix: str = "") -> list[Path]:
    """TTD histograms, belief traces and belief maps of every team as PNG files."""
    from rocsafe_dbn.plotting import belief_maps, belief_traces, save, ttd_histograms
    from rocsafe_dbn.simulation.engine import agent_priors

    scenario = result.scenario
    sprt = scenario.sprt
    models = scenario.models[0]  # the grid and prior the agents searched with
    prior = agent_priors(scenario.prior, models, np.full((1, 1), -1))[0]
    prior_log_odds = math.log((1.0 - prior[-1]) / prior[-1])  # p_present strictly inside (0, 1)
    grid = models.grid
    written = [save(ttd_histograms(result.records), directory / f"{prefix}ttd_histograms.png")]
    for rec in result.records:
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in rec.label)
        written.append(save(belief_traces(rec, sprt, prior_log_odds), directory / f"{prefix}traces_{safe}.png"))
        if grid.is_full_lattice:  # a map needs the whole lattice
            written.append(save(
                belief_maps(rec.snapshots, grid.rows, grid.cols, SNAPSHOT_STEPS,
                            targets=rec.arrays["targets"][0].tolist()),
                directory / f"{prefix}belief_maps_{safe}.png"))
    return written
