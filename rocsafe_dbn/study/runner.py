"""Run a study: every point, every team, every block; serially, on local worker processes or on
a Dask cluster, with a progress bar and the results streamed into one :class:`ResultStore` per
point.

Randomness. A point's blocks are the engine's blocks (``[run] block_size`` runs each), simulated
by :func:`~rocsafe_dbn.simulation.engine.run_block` with ``stream=(point.index,)``: block ``b`` of
point ``i`` draws from ``SeedSequence(seed, spawn_key=(i, b, ...))``. So a block's results depend
only on the point's configuration, its index, the team and the block, never on where it ran, on
how blocks are grouped into tasks (``blocks_per_task``) or on the order they finish: serial, local
and cluster runs are bit-identical (on the same numpy).

Scenarios. Every point's scenario is built once, before anything is written
(:func:`~rocsafe_dbn.simulation.scenario.build_scenario`, which makes every cross-field check),
and handed to the workers: local worker processes receive all of them when they start, a Dask
cluster receives each once (scattered) and its tasks name it.

Tasks. A task simulates a few blocks of one team of one point and returns them; it reads and
writes nothing else, and its Dask key is a hash of everything its result depends on, so a task
that Dask reruns after a worker died (or that two clients submit) gives the same result. Only the
client process writes to the store, each block atomically, so an interrupted study leaves whole
blocks and a rerun loads them instead of simulating them again.

Store layout (``out``)::

    study.json                         the study and, per point, its values and store directory
    point_0000/<fingerprint>/config.json
    point_0000/<fingerprint>/<team>/block_00000_<runs>.npz
    point_0001/...

A point's directory is keyed by its index (its random stream) and by its configuration's
fingerprint, so editing a study reuses exactly the blocks that are still valid.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn._atomic import atomic_write_text
from rocsafe_dbn.simulation.engine import BlockResult, block_sizes, run_block
from rocsafe_dbn.simulation.limits import (
    DEFAULT_LIMITS,
    GIB,
    Limits,
    SizeLimitError,
    check_size,
    estimated_memory,
)
from rocsafe_dbn.simulation.results import Records, ResultStore, summarise
from rocsafe_dbn.simulation.runner import ExperimentResult, worker_scenario
from rocsafe_dbn.simulation.scenario import build_scenario
from rocsafe_dbn.simulation.scenario_types import Scenario
from rocsafe_dbn.simulation.team import Team
from rocsafe_dbn.study.spec import Study, StudyPoint

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["PointResult", "StudyResult", "run_study", "simulate_blocks"]

DEFAULT_RETRIES = 3  # retries of a task that raised (a dead worker is handled by the scheduler)


@dataclass(frozen=True)
class PointResult:
    """One point of a study and its experiment (records and per-strategy summaries)."""

    point: StudyPoint
    experiment: ExperimentResult


@dataclass(frozen=True)
class StudyResult:
    """Every point's results, in point order; ``simulated_blocks`` were run now and
    ``loaded_blocks`` were found in the store."""

    study: Study
    points: tuple[PointResult, ...]
    simulated_blocks: int
    loaded_blocks: int

    def to_json(self) -> dict[str, Any]:
        """``{"results": [{"point": {path: value}, "strategy": ..., "runs": ..., ...}]}``: one
        entry per point and strategy, with the fields of :meth:`Summary.to_json`."""
        return {"results": [
            {"point": dict(p.point.values), **s.to_json()}
            for p in self.points for s in p.experiment.summaries
        ]}


@dataclass(frozen=True)
class _Task:
    point: int
    team: Team
    blocks: tuple[tuple[int, int], ...]  # (block index, runs)


def simulate_blocks(scenario: Scenario, team: Team, blocks: tuple[tuple[int, int], ...],
                    stream: tuple[int, ...]) -> list[BlockResult]:
    """The work of one task: ``run_block`` for each ``(block, runs)``. Pure: its result depends
    on its arguments only, so rerunning it (a retry, a second client) is harmless."""
    return [run_block(scenario, team, block, runs, stream) for block, runs in blocks]


def _simulate_on_process(point: int, team: Team, blocks: tuple[tuple[int, int], ...],
                         stream: tuple[int, ...]) -> list[BlockResult]:
    """:func:`simulate_blocks` in a local worker process, on the point's scenario the process
    was started with."""
    return simulate_blocks(worker_scenario(point), team, blocks, stream)


def simulate_blocks_on_dask_worker(scenario: Scenario, team: Team,
                                   blocks: tuple[tuple[int, int], ...],
                                   stream: tuple[int, ...]) -> list[BlockResult]:
    """:func:`simulate_blocks` as a Dask task: the same result, with the worker's allocator
    first set up for the engine (:func:`keep_large_arrays_on_the_heap`)."""
    keep_large_arrays_on_the_heap()
    return simulate_blocks(scenario, team, blocks, stream)


def _the_scenario(scenario: Scenario) -> Scenario:
    """A scenario as a Dask task's result (what the tasks of its point depend on)."""
    return scenario


def keep_large_arrays_on_the_heap() -> None:
    """Let glibc reuse freed memory for large arrays in this process (Linux only; a no-op
    elsewhere, and idempotent).

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536`` so that they hand freed
    memory back to the OS. Setting it also switches off glibc's adaptive mmap threshold, so
    every numpy temporary above 128 kB becomes a fresh ``mmap`` whose pages fault in one by
    one, and the heap is trimmed after almost every free: a block of the engine ran about 2x
    slower in a Dask worker than in a plain process. Raising the mmap threshold to 64 MB and
    the trim threshold to 128 MB gives the plain process's speed back; a worker then keeps up
    to 128 MB of freed memory for reuse instead of returning it at once.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:  # not glibc (musl, ...): nothing to tune
        return
    m_trim_threshold, m_mmap_threshold = -1, -3  # from glibc's malloc.h
    libc.mallopt(m_mmap_threshold, 64 << 20)
    libc.mallopt(m_trim_threshold, 128 << 20)


def run_study(
    study: Study,
    out: str | Path | None = None,
    workers: int = 1,
    scheduler: str | Client | None = None,
    progress: bool = True,
    blocks_per_task: int = 1,
    retries: int = DEFAULT_RETRIES,
    on_block: Callable[[int, str, int], None] | None = None,
    limits: Limits = DEFAULT_LIMITS,
    connect_timeout: float = 30.0,
) -> StudyResult:
    """Simulate every point of ``study`` (``[run] runs`` searches per point and team).

    Parameters
    ----------
    study
        A validated study (:func:`~rocsafe_dbn.study.load_study`).
    out
        Root of the result store (see the module docstring), or ``None`` to keep nothing.
        Blocks already there are loaded, not simulated.
    workers
        1: simulate in this process. ``N > 1``: on ``N`` local worker processes
        (``concurrent.futures``; nothing to start). A block ran about 1.7x slower inside a Dask
        worker process than in a plain one on these machines (measured; not the profiler, the
        GC hooks or threading), so Dask is used where it is needed: for a ``scheduler``.
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``) or a connected ``Client``;
        excludes ``workers > 1``.
    blocks_per_task
        Blocks of one team simulated per task (fewer, larger tasks for tiny blocks). It never
        changes the results.
    retries
        How often Dask reruns a task that raised; a task lost with its worker is rescheduled
        by the scheduler (up to ``distributed.scheduler.allowed-failures`` times).
    on_block
        Called in this process after each block is stored, with (point index, team, block).
    limits
        Every point's size is checked against them before the store is created.
    connect_timeout
        Seconds to wait for a ``scheduler`` given by address; it is reached (or the study is
        refused) before anything is written.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    if scheduler is not None and workers > 1:
        raise ValueError("give either workers > 1 (local processes) or a scheduler, not both")
    if blocks_per_task < 1:
        raise ValueError(f"blocks_per_task must be >= 1, got {blocks_per_task!r}")

    # Everything is checked before anything is written: sizes, then the scheduler.
    for point in study.points:
        check_size(point.config, limits, workers, where=f"[sweep] point {point.index + 1} "
                   f"({point.label()})")
    records_bytes = sum(estimated_memory(p.config).records for p in study.points)
    if records_bytes > limits.max_memory_gib * GIB:
        raise SizeLimitError(f"the study's records need about {records_bytes / GIB:.3g} GiB of "
                             f"memory, above the limit of {limits.max_memory_gib:g} GiB; sweep "
                             f"fewer points or runs, or raise the limit with --max-memory GIB")
    scenarios = {p.index: _built(p) for p in study.points}
    owned = None
    if isinstance(scheduler, str):
        owned = scheduler = connect(scheduler, connect_timeout)
    try:
        root = Path(out) if out is not None else None
        stores: dict[int, ResultStore] = {}
        if root is not None:
            root.mkdir(parents=True, exist_ok=True)
            for point in study.points:
                stores[point.index] = ResultStore(_point_root(root, point),
                                                  scenarios[point.index].fingerprint,
                                                  scenarios[point.index].settings)
            _write_index(root, study)

        point_teams = {p.index: scenarios[p.index].teams for p in study.points}
        done: dict[tuple[int, str], dict[int, BlockResult]] = {}
        tasks: list[_Task] = []
        for point in study.points:
            store = stores.get(point.index)
            sizes = block_sizes(scenarios[point.index].run.runs, scenarios[point.index].run.block_size)
            for team in point_teams[point.index]:
                have = done.setdefault((point.index, team.label), {})
                missing = []
                for block, runs in enumerate(sizes):
                    stored = store.load(team.label, block, runs) if store else None
                    if stored is not None:
                        have[block] = stored
                    else:
                        missing.append((block, runs))
                for start in range(0, len(missing), blocks_per_task):
                    tasks.append(_Task(point.index, team, tuple(missing[start:start + blocks_per_task])))
        loaded = sum(len(v) for v in done.values())
        simulated = sum(len(t.blocks) for t in tasks)

        bar = tqdm(total=simulated, desc="study", unit="block", file=sys.stderr,
                   disable=not progress or not tasks)

        def finish(task: _Task, results: list[BlockResult]) -> None:
            for result in results:
                if task.point in stores:
                    stores[task.point].save(task.team.label, result)
                done[(task.point, task.team.label)][result.block] = result
                bar.update(1)
                if on_block is not None:
                    on_block(task.point, task.team.label, result.block)

        try:
            if scheduler is None and workers == 1:
                for task in tasks:
                    finish(task, simulate_blocks(scenarios[task.point], task.team, task.blocks,
                                                 (task.point,)))
            elif tasks and scheduler is None:
                for task, results in _run_on_processes(tasks, scenarios, workers):
                    finish(task, results)
            elif tasks and scheduler is not None:
                for task, results in _run_on_dask(tasks, scenarios, scheduler, retries):
                    finish(task, results)
        finally:
            bar.close()

        points = []
        for point in study.points:
            scenario = scenarios[point.index]
            records = tuple(Records.from_blocks(t.label, done[(point.index, t.label)].values())
                            for t in point_teams[point.index])
            summaries = tuple(summarise(r, scenario.target_limit, scenario.survey_time_s)
                              for r in records)
            sizes = block_sizes(scenario.run.runs, scenario.run.block_size)
            n_blocks = len(sizes) * len(records)
            point_simulated = sum(len(t.blocks) for t in tasks if t.point == point.index)
            points.append(PointResult(point, ExperimentResult(
                scenario, records, summaries, point_simulated, n_blocks - point_simulated)))
        return StudyResult(study, tuple(points), simulated, loaded)
    finally:
        if owned is not None:
            owned.close()


def connect(address: str, timeout: float = 30.0) -> Client:
    """A client of the Dask scheduler at ``address``; ``ValueError`` if nothing answers."""
    from distributed import Client

    try:
        return Client(address, set_as_default=False, timeout=timeout)
    except (OSError, TimeoutError) as error:
        raise ValueError(f"cannot reach the Dask scheduler at {address} ({error}); start one "
                         f"(`dask scheduler`) and give its address, or drop --scheduler to run "
                         f"locally") from None


def _run_on_processes(tasks: list[_Task], scenarios: dict[int, Scenario],
                      workers: int) -> Iterator[tuple[_Task, list[BlockResult]]]:
    """Run every task on local worker processes (each started with every point's scenario);
    yield ``(task, results)`` as they finish."""
    from concurrent.futures import as_completed

    from rocsafe_dbn.simulation.runner import worker_pool

    # Point indices are 0 .. len - 1, so a point's index is its scenario's place.
    ordered = tuple(scenarios[i] for i in range(len(scenarios)))
    with worker_pool(workers, ordered) as pool:
        futures = {pool.submit(_simulate_on_process, t.point, t.team, t.blocks, (t.point,)): t
                   for t in tasks}
        for future in as_completed(futures):
            yield futures[future], future.result()


def _run_on_dask(tasks: list[_Task], scenarios: dict[int, Scenario],
                 scheduler: str | Client,
                 retries: int) -> Iterator[tuple[_Task, list[BlockResult]]]:
    """Submit every task and yield ``(task, results)`` as they finish, in any order."""
    from dask.base import tokenize
    from distributed import Client, as_completed

    if isinstance(scheduler, Client):
        client, owned = scheduler, False
    else:
        client, owned = Client(scheduler, set_as_default=False), True
    try:
        _check_versions(client)
        # Each point's scenario crosses to the cluster once, as a task of its own that its
        # blocks' tasks depend on: unlike scattered data, the scheduler can recompute it when
        # the worker holding it dies.
        shipped = {
            i: client.submit(_the_scenario, scenarios[i], pure=True,
                             key=f"scenario-{tokenize(scenarios[i].fingerprint, i)}")
            for i in sorted({t.point for t in tasks})
        }
        futures = {}
        for task in tasks:
            scenario = scenarios[task.point]
            # The key names everything the result depends on: a resubmitted or retried task is
            # recognised as the same computation.
            token = tokenize(scenario.fingerprint, task.point, task.team.label, task.blocks)
            future = client.submit(simulate_blocks_on_dask_worker, shipped[task.point], task.team,
                                   task.blocks,
                                   (task.point,), key=f"simulate_blocks-{token}", pure=True,
                                   retries=retries)
            futures[future] = task
        # as_completed must watch on this client's event loop: by default it takes the default
        # client's, and a future whose result had to be recomputed (its worker died) then
        # fails with "bound to a different event loop".
        for future in as_completed(list(futures), loop=client.loop):
            task = futures.pop(future)
            results = future.result()
            future.release()  # the client has it now: free the worker's memory
            yield task, results
    finally:
        if owned:
            client.close()


def _versions() -> dict[str, str]:
    import numpy

    import rocsafe_dbn

    return {"numpy": numpy.__version__, "rocsafe_dbn": getattr(rocsafe_dbn, "__version__", "?")}


def _check_versions(client: Client) -> None:
    """Refuse workers whose numpy or rocsafe_dbn differ from this process's: their blocks would
    not be bit-identical to a local run (checked for the workers present at submission)."""
    here = _versions()
    for worker, there in sorted(client.run(_versions).items()):
        for package, version in here.items():
            if there.get(package) != version:
                raise ValueError(f"worker {worker} has {package} {there.get(package)} but this "
                                 f"process has {version}; install the same versions everywhere")


def _point_root(root: Path, point: StudyPoint) -> Path:
    return root / f"point_{point.index:04d}"


def _write_index(root: Path, study: Study) -> None:
    index = {
        "study": study.to_dict(),
        "points": [{"index": p.index, "values": p.values,
                    "directory": str(_point_root(root, p).relative_to(root) / p.config.fingerprint())}
                   for p in study.points],
    }
    atomic_write_text(root / "study.json", strict_json.dumps(index, indent=2, default=str))


def _built(point: StudyPoint) -> Scenario:
    """The scenario of ``point``; a refusal names the point."""
    try:
        return build_scenario(point.config)
    except ValueError as error:
        raise ValueError(f"[sweep] point {point.index + 1} ({point.label()}): {error}") from None
