"""Run an experiment: every team, every block, serially or on local worker processes,
with a progress bar and the results streamed into a :class:`ResultStore`.

The scenario is built once (:func:`~rocsafe_dbn.simulation.scenario.build_scenario`), which makes
every check that can refuse the configuration, before the store is created or a progress bar
shown; worker processes receive it once, when they start.
"""

from __future__ import annotations

import signal
import sys
import warnings
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from rocsafe_dbn.simulation.config import ExperimentConfig, config_from_dict
from rocsafe_dbn.simulation.engine import (
    BlockResult,
    SearchLoop,
    block_sizes,
    run_block,
    search_loop,
)
from rocsafe_dbn.simulation.kernel_cache import compile_in_background, kernel_cached, kernel_ready
from rocsafe_dbn.simulation.limits import DEFAULT_LIMITS, Limits, check_size
from rocsafe_dbn.simulation.results import Records, ResultStore, Summary, summarise
from rocsafe_dbn.simulation.run_trace import RunTrace
from rocsafe_dbn.simulation.scenario import build_scenario
from rocsafe_dbn.simulation.scenario_types import Scenario
from rocsafe_dbn.simulation.team import Team


@dataclass(frozen=True)
class ExperimentResult:
    """An experiment's records and per-team summaries, with the scenario they came from.

    ``loops`` names, per team, the implementations that simulated its blocks in the order
    they were used (the team's loop alone when every block was loaded from the store; empty
    when not known, e.g. a result put together from a study's store). ``first_runs`` holds,
    per team, run 0's :class:`~rocsafe_dbn.simulation.run_trace.RunTrace` when
    ``run_experiment(..., first_run_trace=True)`` simulated block 0 (None where it was loaded
    from the store, or for the occupancy method); empty when not asked for.
    """

    scenario: Scenario
    records: tuple[Records, ...]
    summaries: tuple[Summary, ...]
    simulated_blocks: int
    loaded_blocks: int
    loops: tuple[tuple[SearchLoop, ...], ...] = ()
    first_runs: tuple[RunTrace | None, ...] = ()

    def loop_names(self) -> dict[str, str]:
        """``{team label: loop}`` as ``simulate`` prints them (``"A, then B"`` when the first
        blocks ran on ``A`` while the kernel compiled)."""
        if not self.loops:
            return {}
        return {s.strategy: ", then ".join(loop.value for loop in loops)
                for s, loops in zip(self.summaries, self.loops, strict=True)}

    @property
    def config(self) -> ExperimentConfig:
        """Deprecated: the configuration, read back from ``scenario.settings``."""
        warnings.warn("ExperimentResult.config is deprecated; read ExperimentResult.scenario",
                      DeprecationWarning, stacklevel=2)
        return config_from_dict(self.scenario.settings)


# A worker process's scenarios, installed once when it starts (worker_pool's ``scenarios``):
# tasks name a scenario by its index, so a scenario with large strategy tables crosses to a
# worker once, not with every block.
_WORKER_SCENARIOS: tuple[Scenario, ...] = ()


def _install(scenarios: tuple[Scenario, ...]) -> None:
    global _WORKER_SCENARIOS
    _ignore_sigint()
    _WORKER_SCENARIOS = scenarios


def worker_scenario(index: int) -> Scenario:
    """Scenario ``index`` of those this worker process was started with."""
    return _WORKER_SCENARIOS[index]


def _task(team: Team, block: int, runs: int, stream: tuple[int, ...],
          exact_fallback: bool = False, scenario: Scenario | None = None,
          first_run_trace: bool = False) -> tuple[str, BlockResult, SearchLoop]:
    """One block (of this worker's scenario unless ``scenario`` is given); with
    ``exact_fallback`` (the team's vectorised loop gives the kernel's records exactly) it runs
    on that loop while the kernel is not compiled yet, and the kernel is compiled in the
    background (:mod:`~rocsafe_dbn.simulation.kernel_cache`)."""
    scenario = worker_scenario(0) if scenario is None else scenario
    compiled = True
    if exact_fallback and not kernel_ready():
        compile_in_background()
        compiled = False
    result = run_block(scenario, team, block, runs, stream, compiled=compiled,
                       first_run_trace=first_run_trace)
    return team.label, result, search_loop(scenario, team, compiled)


def run_experiment(
    scenario: Scenario | ExperimentConfig,
    out: str | Path | None = None,
    workers: int = 1,
    progress: bool = True,
    stream: tuple[int, ...] = (),
    limits: Limits = DEFAULT_LIMITS,
    background_compile: bool = True,
    first_run_trace: bool = False,
) -> ExperimentResult:
    """Simulate ``scenario.run.runs`` searches of every team of ``scenario``.

    ``scenario`` is a built :class:`~rocsafe_dbn.simulation.scenario_types.Scenario`, or an
    experiment configuration, which is then checked against ``limits`` and built first.
    Results are identical for a given configuration whatever ``workers`` is: each block has
    its own random streams (see :mod:`rocsafe_dbn.simulation.engine`); with
    ``background_compile``, on the first run after installing, blocks whose vectorised loop
    gives the compiled kernel's records exactly run on it while the kernel compiles in a
    background process (the same results, sooner). The size of the
    experiment is checked against ``limits`` before the store is created; on an exception
    (Ctrl-C included) queued blocks are cancelled and every finished block stays stored.
    With ``first_run_trace``, block 0 records run 0 step by step
    (:attr:`ExperimentResult.first_runs`, what the app's replay draws; not stored).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    check_size(scenario, limits, workers)
    if not isinstance(scenario, Scenario):
        scenario = build_scenario(scenario)  # every refusal happens here, before the store
    store = ResultStore(out, scenario.fingerprint, scenario.settings) if out is not None else None
    sizes = block_sizes(scenario.run.runs, scenario.run.block_size)
    done: dict[str, dict[int, BlockResult]] = {}
    pending: list[tuple[Team, int, int]] = []
    all_teams = scenario.teams
    for team in all_teams:
        done[team.label] = {}
        for block, runs in enumerate(sizes):
            stored = store.load(team.label, block, runs) if store else None
            if stored is not None:
                done[team.label][block] = stored
            else:
                pending.append((team, block, runs))
    loaded = sum(len(v) for v in done.values())
    # While numba compiles the kernel (first run after installing), an ETA would be wrong.
    compiling = (bool(progress and pending) and not kernel_cached()
                 and any(search_loop(scenario, t) is SearchLoop.KERNEL for t in all_teams))
    bar = tqdm(total=len(pending) * 1, desc="compiling (first run only)" if compiling else "blocks",
               unit="block", disable=not progress or not pending, file=sys.stderr,
               bar_format="{desc}: {n_fmt}/{total_fmt} [{elapsed}]" if compiling else None)

    used: dict[str, list[SearchLoop]] = {t.label: [] for t in all_teams}
    fallback = {t.label: background_compile and exact_on_the_vectorised_loop(scenario, t)
                for t in all_teams}

    def finish(label: str, result: BlockResult, loop: SearchLoop) -> None:
        nonlocal compiling
        if loop not in used[label]:
            used[label].append(loop)
        if store:
            store.save(label, result)
        done[label][result.block] = result
        if compiling:  # the first block is done: the kernel is compiled, an ETA means something
            compiling = False
            bar.set_description("blocks", refresh=False)
            bar.bar_format = None  # type: ignore[assignment]  # tqdm's own default
        bar.update(1)

    try:
        if workers == 1:
            for team, block, runs in pending:
                finish(*_task(team, block, runs, stream, fallback[team.label], scenario,
                              first_run_trace))
        elif pending:
            with worker_pool(workers, (scenario,)) as pool:
                futures = [pool.submit(_task, team, block, runs, stream, fallback[team.label],
                                       None, first_run_trace)
                           for team, block, runs in pending]
                for future in as_completed(futures):
                    finish(*future.result())
    finally:
        bar.close()
    records = tuple(Records.from_blocks(t.label, done[t.label].values()) for t in all_teams)
    summaries = tuple(summarise(r, scenario.target_limit, scenario.survey_time_s)
                      for r in records)
    loops = tuple(tuple(used[t.label]) or (search_loop(scenario, t),) for t in all_teams)
    first_runs = (tuple(getattr(done[t.label].get(0), "first_run", None) for t in all_teams)
                  if first_run_trace else ())
    return ExperimentResult(scenario, records, summaries, len(pending), loaded, loops, first_runs)


def exact_on_the_vectorised_loop(scenario: Scenario, team: Team) -> bool:
    """Whether ``team``'s searches run on the kernel and its vectorised loop gives the same
    records (a static target on the grid fast path; a moving target's steps are drawn
    differently there, so it always waits for the kernel)."""
    return (search_loop(scenario, team) is SearchLoop.KERNEL
            and search_loop(scenario, team, compiled=False) is SearchLoop.STATIC_TARGET
            and scenario.models_of(team).static_world)


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group; only the parent acts on it (it stops the
    # workers), so a worker never prints a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def worker_pool(workers: int,
                scenarios: tuple[Scenario, ...] = ()) -> Iterator[ProcessPoolExecutor]:
    """Local worker processes that stop at once when the caller fails or is interrupted.

    Each process starts with ``scenarios`` (:func:`worker_scenario` reads them), so tasks need
    not carry them.

    A plain ``with ProcessPoolExecutor()`` waits, on the way out of an exception, for every
    queued task to run; here queued tasks are cancelled and running ones are stopped (their
    blocks were not stored yet, so nothing is lost that a rerun does not redo), and the
    exception goes on.
    """
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_install, initargs=(scenarios,))
    try:
        yield pool
    except BaseException:
        processes = list((getattr(pool, "_processes", None) or {}).values())  # no public API
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5)
        raise
    pool.shutdown(wait=True)
