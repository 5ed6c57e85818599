"""Reproduce a directory of experiment configurations: one table (Markdown and CSV) and a set
of figures per configuration, and a combined summary of all of them."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

from rocsafe_dbn._atomic import atomic_path, atomic_write_text
from rocsafe_dbn.simulation.config import ExperimentConfig, config_from_dict, load_config
from rocsafe_dbn.simulation.limits import DEFAULT_LIMITS, Limits, check_size
from rocsafe_dbn.simulation.report import (
    COLUMNS,
    FigureWriter,
    figure_jobs,
    markdown_table,
    rows,
    write_csv,
)
from rocsafe_dbn.simulation.results import TIMED_SUMMARY
from rocsafe_dbn.simulation.runner import ExperimentResult, run_experiment
from rocsafe_dbn.simulation.scenario import build_scenario


@dataclass(frozen=True)
class ExperimentRun:
    name: str
    config_path: Path
    result: ExperimentResult


def find_configs(paths: list[Path]) -> list[Path]:
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found += sorted(path.rglob("*.toml"))
        elif path.exists():
            found.append(path)
        else:
            raise FileNotFoundError(f"{path} does not exist")
    if not found:
        raise ValueError(f"no .toml configuration under {', '.join(map(str, paths))}")
    return found


def _with_runs(config: ExperimentConfig, runs: int | None) -> ExperimentConfig:
    if runs is None:
        return config
    data = config.to_dict()
    data["run"]["runs"] = runs
    return config_from_dict(data)


def reproduce(paths: list[Path], out: Path, runs: int | None = None, workers: int = 1,
              progress: bool = True, limits: Limits = DEFAULT_LIMITS,
              figure_worker: bool = True) -> list[ExperimentRun]:
    """Run every configuration under ``paths`` and write tables and figures into ``out``.

    Layout: ``out/<name>/table.md``, ``table.csv``, ``*.png``; ``out/summary.md`` and
    ``out/summary.csv`` gather every table. ``<name>`` is the configuration's path below the
    directory given (``single_target/p_present_0.25``). Blocks are stored in ``out/store`` and
    a rerun resumes. Every configuration is validated, and its size checked against
    ``limits``, and built (:func:`~rocsafe_dbn.simulation.scenario.build_scenario`, which makes
    every cross-field check) before the first is run.

    With ``figure_worker`` a configuration's figures are drawn in worker processes (two, or
    one on a single core) while the next one searches
    (:class:`~rocsafe_dbn.simulation.report.FigureWriter`: the same files, each written
    whole; an error in a figure stops the command as it would in process).
    """
    # Every configuration is read, checked and built first: a bad one is reported before any
    # runs and before anything is written.
    configs = [(path, _with_runs(load_config(path), runs)) for path in find_configs(paths)]
    for _, config in configs:
        check_size(config, limits)
    scenarios = [(path, build_scenario(config)) for path, config in configs]
    done: list[ExperimentRun] = []
    processes = min(2, os.cpu_count() or 1) if figure_worker else 0
    with FigureWriter(processes) as figures:
        for path, scenario in scenarios:
            base = next((p for p in paths if p.is_dir() and path.is_relative_to(p)), path.parent)
            name = str(path.relative_to(base).with_suffix(""))
            if progress:
                print(f"== {name}", flush=True)
            result = run_experiment(scenario, out=out / "store", workers=workers,
                                    progress=progress, limits=limits)
            directory = out / name
            directory.mkdir(parents=True, exist_ok=True)
            atomic_write_text(directory / "table.md", markdown_table(result, title=name))
            write_csv(result, directory / "table.csv", extra={"experiment": name})
            figures.submit(figure_jobs(result, directory))
            done.append(ExperimentRun(name, path, result))
    summary = "# Search experiments\n\n" + "".join(
        markdown_table(run.result, title=run.name) + "\n" for run in done)
    atomic_write_text(out / "summary.md", summary)
    with atomic_path(out / "summary.csv") as temporary, open(temporary, "w", newline="") as handle:
        timed = any(s.timed for run in done for s in run.result.summaries)
        writer = csv.DictWriter(handle, fieldnames=["experiment", *COLUMNS,
                                                    *(TIMED_SUMMARY if timed else ())],
                                restval="")
        writer.writeheader()
        for run in done:
            for row in rows(run.result):
                writer.writerow({"experiment": run.name, **row})
    return done
