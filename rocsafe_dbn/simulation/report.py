"""Tables and figures of an experiment: plain text, Markdown, CSV and PNG."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from rocsafe_dbn._atomic import atomic_path
from rocsafe_dbn.simulation.engine import SNAPSHOT_STEPS
from rocsafe_dbn.simulation.results import TIMED_SUMMARY
from rocsafe_dbn.simulation.runner import ExperimentResult

COLUMNS = ("strategy", "runs", "mean_ttd", "sd_ttd", "false_negative_rate", "wrong_location_rate",
           "mean_distance", "undecided_rate", "disagreement_rate")


def columns(result: ExperimentResult) -> tuple[str, ...]:
    """The summary's columns: :data:`COLUMNS`, and for a search in seconds its times too."""
    timed = any(s.timed for s in result.summaries)
    return COLUMNS + (TIMED_SUMMARY if timed else ())


def rows(result: ExperimentResult) -> list[dict]:
    keys = columns(result)
    return [{k: s.to_json()[k] for k in keys} for s in result.summaries]


# What the columns count, printed under every text table (the Markdown table names the units
# in its header).
UNITS_NOTE = ("TTD: time to decision, in steps (each drone takes one reading a step)\n"
              "FN rate, wrong loc: fractions of runs; distance: the team's total travel a run, "
              "in cell units")
TIMED_UNITS_NOTE = ("TTD: the team's readings until the decision; time: seconds from take-off to "
                    "the reading that stopped the SPRT\n"
                    "air: the team's air time (flight and hover) a run, s; recharges: the team's "
                    "a run; max sortie: longest air time between two recharges, s\n"
                    "FN rate, wrong loc: fractions of runs; distance: the team's total travel a "
                    "run, in cell units")


def text_table(result: ExperimentResult) -> str:
    timed = any(s.timed for s in result.summaries)
    steps = "(readings)" if timed else "(steps)"
    header = f"{'strategy':<28}{'runs':>6}{'mean TTD':>11}{'SD TTD':>11}{'FN rate':>9}{'wrong loc':>10}{'distance':>10}"
    units = f"{'':<28}{'':>6}{steps:>11}{steps:>11}{'':>9}{'':>10}{'(cells)':>10}"
    if timed:
        header += f"{'mean time':>11}{'SD time':>10}{'air':>10}{'recharges':>10}{'max sortie':>11}"
        units += f"{'(s)':>11}{'(s)':>10}{'(s)':>10}{'':>10}{'(s)':>11}"
    lines = [header, units, "-" * len(header)]
    for s in result.summaries:
        line = (f"{s.strategy:<28}{s.runs:>6}{s.mean_ttd:>11.2f}{s.sd_ttd:>11.2f}"
                f"{s.false_negative_rate:>9.3f}{s.wrong_location_rate:>10.3f}{s.mean_distance:>10.1f}")
        if s.timed:
            line += (f"{s.mean_time_s:>11.1f}{s.sd_time_s:>10.1f}{s.mean_air_time_s:>10.1f}"
                     f"{s.mean_recharges:>10.2f}{s.max_sortie_air_time_s:>11.1f}")
        lines.append(line)
    lines.append(TIMED_UNITS_NOTE if timed else UNITS_NOTE)
    if result.loops:  # which implementation ran (docs/performance.md)
        lines.append("loop: " + "; ".join(f"{label}: {name}"
                                          for label, name in result.loop_names().items()))
    survey = result.scenario.survey
    if survey is not None:  # the survey's readings are reported apart from the search's
        where = "flown first in every run" if survey.flown else f"read from {Path(survey.source).name}"
        took = "" if survey.time_s is None else f", {survey.time_s:.0f} s"
        # A search in seconds counts its time from the start of the search, after the survey.
        counted = "TTD or time" if result.scenario.scene is not None else "TTD"
        lines.append(f"survey: {survey.n_readings} readings{took} before the search ({where}), not "
                     f"counted in {counted}; decided by the survey alone: " + "; ".join(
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
    timed = any(s.timed for s in result.summaries)
    steps = "readings" if timed else "steps"
    out.write(f"| strategy | runs | mean TTD ({steps}) | SD TTD ({steps}) | FN rate | "
              f"wrong location | mean distance (cells) |")
    out.write(" mean time (s) | SD time (s) | air time (s) | recharges | max sortie (s) |\n"
              if timed else "\n")
    out.write("| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
              + (" ---: | ---: | ---: | ---: | ---: |\n" if timed else "\n"))
    for s in result.summaries:
        out.write(f"| {s.strategy} | {s.runs} | {s.mean_ttd:.2f} | {s.sd_ttd:.2f} | "
                  f"{s.false_negative_rate:.3f} | {s.wrong_location_rate:.3f} | {s.mean_distance:.1f} |")
        out.write(f" {s.mean_time_s:.1f} | {s.sd_time_s:.1f} | {s.mean_air_time_s:.1f} | "
                  f"{s.mean_recharges:.2f} | {s.max_sortie_air_time_s:.1f} |\n" if s.timed else "\n")
    return out.getvalue()


def write_csv(result: ExperimentResult, path: Path, extra: dict | None = None) -> None:
    """The summary table as CSV (written whole: a temporary file, then renamed)."""
    extra = extra or {}
    with atomic_path(path) as temporary, open(temporary, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=[*extra, *columns(result)])
        writer.writeheader()
        for row in rows(result):
            writer.writerow({**extra, **row})


def write_figures(result: ExperimentResult, directory: Path, prefix: str = "") -> list[Path]:
    """TTD histograms, belief traces and belief maps of every team as PNG files; for a search
    in seconds also the TTD histograms in seconds and the seconds-against-readings figure."""
    from rocsafe_dbn.plotting import (
        belief_maps,
        belief_traces,
        save,
        seconds_vs_readings,
        time_histograms,
        ttd_histograms,
    )
    from rocsafe_dbn.simulation.engine import agent_priors

    scenario = result.scenario
    sprt = scenario.sprt
    models = scenario.models[0]  # the grid and prior the agents searched with
    prior = agent_priors(scenario.prior, models, np.full((1, 1), -1))[0]
    prior_log_odds = math.log((1.0 - prior[-1]) / prior[-1])  # p_present strictly inside (0, 1)
    grid = models.grid
    written = [save(ttd_histograms(result.records), directory / f"{prefix}ttd_histograms.png")]
    if all(r.timed for r in result.records):  # a search in seconds
        written.append(save(time_histograms(result.records),
                            directory / f"{prefix}time_histograms.png"))
        written.append(save(seconds_vs_readings(result.summaries),
                            directory / f"{prefix}seconds_vs_readings.png"))
    for rec in result.records:
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in rec.label)
        written.append(save(belief_traces(rec, sprt, prior_log_odds), directory / f"{prefix}traces_{safe}.png"))
        if grid.is_full_lattice:  # a map needs the whole lattice
            written.append(save(
                belief_maps(rec.snapshots, grid.rows, grid.cols, SNAPSHOT_STEPS,
                            targets=rec.arrays["targets"][0].tolist()),
                directory / f"{prefix}belief_maps_{safe}.png"))
    return written
