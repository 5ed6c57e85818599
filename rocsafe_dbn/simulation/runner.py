"""Run an experiment: every team, every block, serially or on local worker processes,
with a progress bar and the results streamed into a :class:`ResultStore`."""

from __future__ import annotations

import signal
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from rocsafe_dbn.simulation.config import ExperimentConfig
from rocsafe_dbn.simulation.engine import BlockResult, block_sizes, run_block
from rocsafe_dbn.simulation.kernel_cache import kernel_cached
from rocsafe_dbn.simulation.limits import DEFAULT_LIMITS, Limits, check_size
from rocsafe_dbn.simulation.results import Records, ResultStore, Summary, summarise
from rocsafe_dbn.simulation.team import Team, teams


@dataclass(frozen=True)
class ExperimentResult:
    config: ExperimentConfig
    records: tuple[Records, ...]
    summaries: tuple[Summary, ...]
    simulated_blocks: int
    loaded_blocks: int


def _task(config: ExperimentConfig, team: Team, block: int, runs: int,
          stream: tuple[int, ...]) -> tuple[str, BlockResult]:
    return team.label, run_block(config, team, block, runs, stream)


def run_experiment(
    config: ExperimentConfig,
    out: str | Path | None = None,
    workers: int = 1,
    progress: bool = True,
    stream: tuple[int, ...] = (),
    limits: Limits = DEFAULT_LIMITS,
) -> ExperimentResult:
    """Simulate ``config.run.runs`` searches of every team of ``config``.

    Results are identical for a given configuration whatever ``workers`` is: each block has
    its own random streams (see :mod:`rocsafe_dbn.simulation.engine`). The size of the
    experiment is checked against ``limits`` before the store is created; on an exception
    (Ctrl-C included) queued blocks are cancelled and every finished block stays stored.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    check_size(config, limits, workers)
    store = ResultStore(out, config.fingerprint(), config.to_dict()) if out is not None else None
    sizes = block_sizes(config.run.runs, config.run.block_size)
    done: dict[str, dict[int, BlockResult]] = {}
    pending: list[tuple[Team, int, int]] = []
    all_teams = teams(config)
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
    compiling = bool(progress and pending) and not kernel_cached()
    bar = tqdm(total=len(pending) * 1, desc="compiling (first run only)" if compiling else "blocks",
               unit="block", disable=not progress or not pending, file=sys.stderr,
               bar_format="{desc}: {n_fmt}/{total_fmt} [{elapsed}]" if compiling else None)

    def finish(label: str, result: BlockResult) -> None:
        nonlocal compiling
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
                finish(*_task(config, team, block, runs, stream))
        elif pending:
            with worker_pool(workers) as pool:
                futures = [pool.submit(_task, config, team, block, runs, stream)
                           for team, block, runs in pending]
                for future in as_completed(futures):
                    finish(*future.result())
    finally:
        bar.close()
    records = tuple(Records.from_blocks(t.label, done[t.label].values()) for t in all_teams)
    summaries = tuple(summarise(r, config.search.target_limit) for r in records)
    return ExperimentResult(config, records, summaries, len(pending), loaded)


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group; only the parent acts on it (it stops the
    # workers), so a worker never prints a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """Local worker processes that stop at once when the caller fails or is interrupted.

    A plain ``with ProcessPoolExecutor()`` waits, on the way out of an exception, for every
    queued task to run; here queued tasks are cancelled and running ones are stopped (their
    blocks were not stored yet, so nothing is lost that a rerun does not redo), and the
    exception goes on.
    """
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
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
