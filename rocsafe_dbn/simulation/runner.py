"""Run an experiment: every team, every block, serially or on local worker processes,
with a progress bar and the results streamed into a :class:`ResultStore`."""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from rocsafe_dbn.simulation.config import ExperimentConfig
from rocsafe_dbn.simulation.engine import BlockResult, block_sizes, run_block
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
) -> ExperimentResult:
    """Simulate ``config.run.runs`` searches of every team of ``config``.

    Results are identical for a given configuration whatever ``workers`` is: each block has
    its own random streams (see :mod:`rocsafe_dbn.simulation.engine`).
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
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
    bar = tqdm(total=len(pending) * 1, desc="blocks", unit="block", disable=not progress or not pending,
               file=sys.stderr)

    def finish(label: str, result: BlockResult) -> None:
        if store:
            store.save(label, result)
        done[label][result.block] = result
        bar.update(1)

    if workers == 1:
        for team, block, runs in pending:
            finish(*_task(config, team, block, runs, stream))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_task, config, team, block, runs, stream)
                       for team, block, runs in pending]
            for future in as_completed(futures):
                finish(*future.result())
    bar.close()
    records = tuple(Records.from_blocks(t.label, done[t.label].values()) for t in all_teams)
    summaries = tuple(summarise(r, config.search.target_limit) for r in records)
    return ExperimentResult(config, records, summaries, len(pending), loaded)
