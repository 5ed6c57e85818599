"""Tables and figures of an experiment: plain text, Markdown, CSV and PNG."""

from __future__ import annotations

import csv
import io
import math
import multiprocessing
import signal
import sys
import threading
from collections.abc import Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class FigureJob:
    """One figure to write: a function of :mod:`rocsafe_dbn.plotting` (by name, so a worker
    process looks it up as the caller does), its arguments, and the PNG file it goes to."""

    plot: str
    args: tuple
    kwargs: dict[str, Any]
    path: Path

    def write(self) -> Path:
        """Draw the figure and write it whole (:func:`rocsafe_dbn.plotting.save`)."""
        import rocsafe_dbn.plotting as plotting

        return plotting.save(getattr(plotting, self.plot)(*self.args, **self.kwargs), self.path)


def figure_jobs(result: ExperimentResult, directory: Path, prefix: str = "") -> list[FigureJob]:
    """The figures :func:`write_figures` writes, each as a :class:`FigureJob`, in its order."""
    from rocsafe_dbn.simulation.engine import agent_priors

    scenario = result.scenario
    sprt = scenario.sprt
    models = scenario.models[0]  # the grid and prior the agents searched with
    prior = agent_priors(scenario.prior, models, np.full((1, 1), -1))[0]
    prior_log_odds = math.log((1.0 - prior[-1]) / prior[-1])  # p_present strictly inside (0, 1)
    grid = models.grid
    directory = Path(directory)
    jobs = [FigureJob("ttd_histograms", (result.records,), {},
                      directory / f"{prefix}ttd_histograms.png")]
    if all(r.timed for r in result.records):  # a search in seconds
        jobs.append(FigureJob("time_histograms", (result.records,), {},
                              directory / f"{prefix}time_histograms.png"))
        jobs.append(FigureJob("seconds_vs_readings", (result.summaries,), {},
                              directory / f"{prefix}seconds_vs_readings.png"))
    for rec in result.records:
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in rec.label)
        jobs.append(FigureJob("belief_traces", (rec, sprt, prior_log_odds), {},
                              directory / f"{prefix}traces_{safe}.png"))
        if grid.is_full_lattice:  # a map needs the whole lattice
            jobs.append(FigureJob("belief_maps", (rec.snapshots, grid.rows, grid.cols, SNAPSHOT_STEPS),
                                  {"targets": rec.arrays["targets"][0].tolist()},
                                  directory / f"{prefix}belief_maps_{safe}.png"))
    return jobs


def write_figures(result: ExperimentResult, directory: Path, prefix: str = "") -> list[Path]:
    """TTD histograms, belief traces and belief maps of every team as PNG files; for a search
    in seconds also the TTD histograms in seconds and the seconds-against-readings figure."""
    return [job.write() for job in figure_jobs(result, directory, prefix)]


class FigureWriter:
    """Writes figures in worker processes while the caller goes on (the next configuration's
    search): the same files as :func:`write_figures` in this process.

    Use it as a context manager; :meth:`submit` queues figures and first raises the error of
    any figure already failed, the exit of the ``with`` block waits for the rest and raises
    the first error (noted with its file). When the block ends in an exception (Ctrl-C
    included) the queued figures are dropped and only the one being drawn is finished, so no
    file is left half-written (each is written whole) and the worker is gone when the
    exception goes on; a rerun draws the dropped figures again.

    Two processes by default in :func:`~rocsafe_dbn.simulation.experiments.reproduce`: the
    figures take more CPU than the compiled searches, so with one worker it would be the last
    to finish.

    Parameters
    ----------
    processes
        How many worker processes draw (each figure is drawn by one of them); 0 writes each
        figure at once in this process (what ``write_figures`` does).
    """

    def __init__(self, processes: int = 1) -> None:
        if processes < 0:
            raise ValueError(f"processes must be >= 0, got {processes!r}")
        self._processes = processes
        self._pool: ProcessPoolExecutor | None = None
        self._pending: list[tuple[FigureJob, Future]] = []

    def __enter__(self) -> FigureWriter:
        if self._processes:
            # Forked where the platform allows: the worker starts with the toolkit and
            # matplotlib already imported, and before any progress bar's thread exists.
            context = multiprocessing.get_context(
                "fork" if sys.platform.startswith("linux") else "spawn")
            self._pool = ProcessPoolExecutor(max_workers=self._processes, mp_context=context,
                                             initializer=_figure_worker)
            # Started now, with Ctrl-C ignored from their first instruction: only this process
            # acts on Ctrl-C (it stops the workers), so a worker never prints a traceback.
            with _sigint_ignored():
                for _ in range(self._processes):
                    self._pool.submit(int)  # a no-op: it starts a worker
        return self

    def submit(self, jobs: Iterable[FigureJob]) -> None:
        """Queue ``jobs`` (or, without a worker, write them now)."""
        self._raise_failed(wait=False)
        for job in jobs:
            if self._pool is None:
                job.write()
            else:
                self._pending.append((job, self._pool.submit(job.write)))

    def _raise_failed(self, wait: bool) -> None:
        for job, future in list(self._pending):
            if not wait and not future.done():
                continue
            error = future.exception()
            # By identity: jobs hold arrays, so == between two of them raises.
            self._pending = [entry for entry in self._pending if entry[1] is not future]
            if error is not None:
                error.add_note(f"while writing the figure {job.path}")
                raise error

    def __exit__(self, kind, error, traceback) -> None:
        if self._pool is None:
            return
        try:
            if kind is None:
                self._raise_failed(wait=True)
        finally:
            # After an exception the queued figures are cancelled and those being drawn are
            # finished (a figure takes well under a second).
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _figure_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import matplotlib.pyplot as plt

    plt.switch_backend("agg")  # files only, whatever the caller's backend (a notebook's)


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers; the worker's initializer still does
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
