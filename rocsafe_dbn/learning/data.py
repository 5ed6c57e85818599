"""Data for learning: trajectories (variable values per slice) and logged searches as CSV.

A :class:`Trajectory` holds, per variable, one state per slice ``0..T``; ``-1`` marks a value
that was not observed (controls and evidence have none in slice 0). A variable missing from
the mapping is unobserved throughout (the hidden target of a logged search). Many of them are
held as a :class:`TrajectoryTable` (narrow columns, a few bytes a slice).

A logged search is a CSV file with the header ``run,step,cell,reading`` and optionally
``agent`` and further observed variables by name (``GPSReading``, ...). Row ``(r, t, c, v)``
says: in run ``r`` at step ``t >= 1`` agent 0 (or ``agent``) was sent to cell ``c`` (its action
state ``c``) and its detector read ``v``. Steps of a run are ``1..T`` with none left out.
"""

from __future__ import annotations

import array as pyarray
import csv
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, overload

import numpy as np
from tqdm import tqdm

from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role

LOG_COLUMNS = ("run", "step", "cell", "reading")


@dataclass(frozen=True)
class Trajectory:
    """Observed values of one sequence.

    Attributes
    ----------
    values:
        ``{name: (T + 1,) int64 array}``, state indices per slice, ``-1`` where not observed.
    """

    values: Mapping[str, np.ndarray]

    def __post_init__(self) -> None:
        arrays = {n: np.asarray(v, dtype=np.int64) for n, v in self.values.items()}
        lengths = {len(v) for v in arrays.values()}
        if len(lengths) > 1:
            raise ValueError(f"trajectory columns differ in length: "
                             f"{ {n: len(v) for n, v in arrays.items()} }")
        for array in arrays.values():
            array.setflags(write=False)
        object.__setattr__(self, "values", arrays)

    @property
    def steps(self) -> int:
        """``T``, the number of slices after slice 0."""
        return len(next(iter(self.values.values()))) - 1 if self.values else 0

    def controls(self, model: TwoTBN, t: int) -> dict[str, int]:
        return {u: int(self.values[u][t]) for u in model.names(Role.CONTROL)}

    def evidence(self, model: TwoTBN, t: int) -> dict[str, int]:
        return {e: int(self.values[e][t]) for e in model.names(Role.EVIDENCE)
                if e in self.values and self.values[e][t] >= 0}

    def check(self, model: TwoTBN) -> None:
        """Raise a ValueError naming the first value out of range or the missing control."""
        cards = model.cardinalities
        for name, array in self.values.items():
            if name not in cards:
                raise ValueError(f"trajectory names {name!r}, which is not a variable of model "
                                 f"{model.name!r}")
            bad = (array < -1) | (array >= cards[name])
            if bad.any():
                t = int(np.argmax(bad))
                raise ValueError(f"{name!r} at slice {t} is {int(array[t])}, outside "
                                 f"0..{cards[name] - 1}")
        for u in model.names(Role.CONTROL):
            if u not in self.values or (self.values[u][1:] < 0).any():
                raise ValueError(f"control {u!r} must be given at every slice 1..T")


#: Rows of a logged search parsed at a time (a chunk holds them as NumPy columns).
CHUNK_ROWS = 65_536


@dataclass(frozen=True)
class LogChunk:
    """Consecutive rows of a logged search, parsed and checked, as ``(rows,)`` int64 columns.

    Attributes
    ----------
    run, step, agent, cell, reading:
        The row's fields (``agent`` 0 when the file has no agent column).
    others:
        ``{variable: (rows,)}`` state indices of the further observed columns, ``-1`` where
        a row leaves the field empty (not observed).
    bytes_read:
        How far into the file the reader is after this chunk (for a progress bar).
    """

    run: np.ndarray
    step: np.ndarray
    agent: np.ndarray
    cell: np.ndarray
    reading: np.ndarray
    others: Mapping[str, np.ndarray]
    bytes_read: int

    def __len__(self) -> int:
        return len(self.run)


def _lines(handle: BinaryIO, counter: list[int]) -> Iterator[str]:
    """The file's lines as text, counting the bytes taken (a text file cannot tell its
    position while it is iterated)."""
    for raw in handle:
        counter[0] += len(raw)
        yield raw.decode("utf-8")


def read_log_chunks(path: str | Path, model: TwoTBN, chunk_rows: int = CHUNK_ROWS
                    ) -> Iterator[LogChunk]:
    """The rows of the logged search ``path``, ``chunk_rows`` at a time, checked against
    ``model``'s layout; the file is read as the chunks are taken, never whole.

    Raises
    ------
    ValueError
        Naming the file and the line of the first bad row: a row with more or fewer fields
        than the header, an empty required field, a value that is not an integer or out of
        range.
    """
    if not (isinstance(chunk_rows, int) and chunk_rows >= 1):
        raise ValueError(f"chunk_rows must be a positive integer, got {chunk_rows!r}")
    layout = model.layout
    if layout is None:
        raise ValueError(f"model {model.name!r} is not a search model (no layout): it cannot "
                         "read logged searches")
    path = Path(path)
    counter = [0]
    with path.open("rb") as handle:
        reader = csv.reader(_lines(handle, counter))
        header = next(reader, [])
        missing = [c for c in LOG_COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path}: missing column(s) {missing}; a logged search has "
                             f"{', '.join(LOG_COLUMNS)}[, agent, other observed variables]")
        extra = [c for c in header if c not in (*LOG_COLUMNS, "agent")]
        by_name = model.by_name
        for name in extra:
            if name not in by_name or by_name[name].role is Role.CONTROL:
                raise ValueError(f"{path}: column {name!r} is not an observed variable of model "
                                 f"{model.name!r}")
        required = [*LOG_COLUMNS, *(["agent"] if "agent" in header else [])]
        where = {name: header.index(name) for name in (*required, *extra)}
        n_agents, n_cells = len(layout.actions), layout.grid.n_cells
        width, columns = len(header), [where[name] for name in required]

        def parse_row(record: list[str], line: int) -> list[int]:
            """One row's values, or a ValueError naming its line (the reference for a chunk)."""
            try:
                values = []
                for name in required:
                    text = record[where[name]]
                    if text.strip() == "":
                        raise ValueError(f"the {name!r} field is empty")
                    values.append(int(text))
                for name in extra:
                    text = record[where[name]]
                    values.append(-1 if text == "" else
                                  by_name[name].state_index(text)
                                  if not text.lstrip("-").isdigit() else int(text))
            except ValueError as error:
                raise ValueError(f"{path}, line {line}: {error}") from None
            run, step, cell, reading = values[:4]
            agent = values[4] if "agent" in header else 0
            if not 0 <= agent < n_agents:
                raise ValueError(f"{path}, line {line}: agent {agent} out of range "
                                 f"0..{n_agents - 1}")
            if not 0 <= cell < n_cells:
                raise ValueError(f"{path}, line {line}: cell {cell} out of range "
                                 f"0..{n_cells - 1}")
            if reading not in (0, 1):
                raise ValueError(f"{path}, line {line}: a binary reading is 0 or 1, got "
                                 f"{reading}")
            if not all(_INT64_MIN <= v <= _INT64_MAX for v in values):
                raise ValueError(f"{path}, line {line}: a value is too large for an index")
            return [run, step, agent, cell, reading, *values[len(required):]]

        while True:
            records: list[list[str]] = []
            lines: list[int] = []
            for record in reader:
                if not record:  # a blank line
                    continue
                if len(record) != width:
                    raise ValueError(
                        f"{path}, line {reader.line_num}: {len(record)} field(s), but the header "
                        f"names {width} ({', '.join(header)})")
                records.append(record)
                lines.append(reader.line_num)
                if len(records) == chunk_rows:
                    break
            if not records:
                return
            table = _fast_columns(records, columns, n_agents, n_cells) if not extra else None
            if table is None:  # a bad row (found and named by the reference) or extra columns
                table = np.array([parse_row(r, line) for r, line in zip(records, lines)],
                                 dtype=np.int64).reshape(len(records), 5 + len(extra))
            yield LogChunk(run=table[:, 0], step=table[:, 1], agent=table[:, 2],
                           cell=table[:, 3], reading=table[:, 4],
                           others={n: table[:, 5 + i] for i, n in enumerate(extra)},
                           bytes_read=counter[0])
            if len(records) < chunk_rows:
                return


def _fast_columns(records: list[list[str]], columns: list[int], n_agents: int,
                  n_cells: int) -> np.ndarray | None:
    """``(rows, 5)`` int64 run, step, agent, cell, reading of rows whose every value is good,
    converted by NumPy (its text-to-integer cast is Python's ``int``); None if any is not."""
    try:
        values = np.array(records, dtype=str)[:, columns].astype(np.int64)
    except (ValueError, OverflowError):
        return None
    agent = values[:, 4] if values.shape[1] > 4 else np.zeros(len(values), dtype=np.int64)
    cell, reading = values[:, 2], values[:, 3]
    if ((agent < 0) | (agent >= n_agents) | (cell < 0) | (cell >= n_cells)
            | ((reading != 0) & (reading != 1))).any():
        return None
    return np.column_stack([values[:, 0], values[:, 1], agent, cell, reading])


_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


class TrajectoryTable(Sequence[Trajectory]):
    """Many trajectories held compactly: a sequence of :class:`Trajectory` whose values live
    in one narrow integer column per variable (concatenated over the sequences), not in one
    array per sequence.

    A variable of ``c`` states takes one byte a slice up to 127 states, two up to 32,767;
    item ``i`` is a :class:`Trajectory` (int64 values) built when it is asked for, so a log of
    any length costs a few bytes per reading held and one trajectory at a time in use.

    Parameters
    ----------
    columns:
        ``{name: (sum of T_i + 1,)}`` state indices, ``-1`` where not observed.
    offsets:
        ``(n + 1,)`` where each sequence starts in the columns (``offsets[-1]`` their length).
    present:
        ``{name: (n,) bool}``, whether sequence ``i`` names the variable at all (a variable
        missing from a trajectory is unobserved throughout); a name not here is in every one.
    """

    def __init__(self, columns: Mapping[str, np.ndarray], offsets: np.ndarray,
                 present: Mapping[str, np.ndarray] | None = None) -> None:
        self._offsets = np.asarray(offsets, dtype=np.int64)
        self._columns = dict(columns)
        self._present = dict(present or {})
        for array in (self._offsets, *self._columns.values(), *self._present.values()):
            array.setflags(write=False)

    @classmethod
    def from_trajectories(cls, trajectories: Iterable[Trajectory],
                          cardinalities: Mapping[str, int]) -> TrajectoryTable:
        """The table of ``trajectories`` (each variable narrowed to fit ``cardinalities``)."""
        builder = _TableBuilder(cardinalities)
        for trajectory in trajectories:
            builder.add(trajectory)
        return builder.finish()

    def __len__(self) -> int:
        return len(self._offsets) - 1

    @overload
    def __getitem__(self, index: int) -> Trajectory: ...

    @overload
    def __getitem__(self, index: slice) -> list[Trajectory]: ...

    def __getitem__(self, index: int | slice) -> Trajectory | list[Trajectory]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        n = len(self)
        if not -n <= index < n:
            raise IndexError(f"sequence {index} of {n}")
        index %= n
        a, b = self._offsets[index], self._offsets[index + 1]
        return Trajectory({name: column[a:b] for name, column in self._columns.items()
                           if name not in self._present or self._present[name][index]})

    @property
    def steps(self) -> np.ndarray:
        """``(n,)`` the number of slices after slice 0 of each sequence."""
        return np.diff(self._offsets) - 1

    @property
    def nbytes(self) -> int:
        """Bytes held by the table's arrays."""
        return sum(a.nbytes for a in (self._offsets, *self._columns.values(),
                                      *self._present.values()))


def _narrow_dtype(cardinality: int) -> type[np.signedinteger]:
    """The narrowest signed integer holding ``-1 .. cardinality - 1``."""
    for dtype in (np.int8, np.int16, np.int32):
        if cardinality - 1 <= np.iinfo(dtype).max:
            return dtype
    return np.int64


class _TableBuilder:
    """Collects trajectories into a :class:`TrajectoryTable`, merging the per-sequence pieces
    into blocks as it goes (so the pieces' own overhead stays bounded)."""

    BLOCK_SLICES = 1 << 20

    def __init__(self, cardinalities: Mapping[str, int]) -> None:
        self._cards = cardinalities
        self._parts: dict[str, list[np.ndarray]] = {}
        self._blocks: dict[str, list[np.ndarray]] = {}
        # Per sequence, as machine integers (a Python list costs ~36 bytes an entry).
        self._present: dict[str, pyarray.array] = {}
        self._lengths = pyarray.array("q")
        self._in_parts = 0

    def add(self, trajectory: Trajectory) -> None:
        length = trajectory.steps + 1
        for name in [*trajectory.values, *(n for n in self._parts if n not in trajectory.values)]:
            if name not in self._parts:  # first seen now: absent from every earlier sequence
                dtype = _narrow_dtype(self._cards[name])
                done = sum(self._lengths)
                self._parts[name] = [np.full(done, -1, dtype=dtype)] if done else []
                self._blocks[name] = []
                self._present[name] = pyarray.array("b", bytes(len(self._lengths)))
            column = trajectory.values.get(name)
            dtype = _narrow_dtype(self._cards[name])
            self._parts[name].append(np.full(length, -1, dtype=dtype) if column is None
                                     else column.astype(dtype))
            self._present[name].append(column is not None)
        self._lengths.append(length)
        self._in_parts += length
        if self._in_parts >= self.BLOCK_SLICES:
            self._merge()

    def _merge(self) -> None:
        for name, parts in self._parts.items():
            if parts:
                self._blocks[name].append(np.concatenate(parts))
                parts.clear()
        self._in_parts = 0

    def finish(self) -> TrajectoryTable:
        self._merge()
        columns = {}
        for name in list(self._blocks):
            blocks = self._blocks.pop(name)
            columns[name] = np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.int8)
        offsets = np.zeros(len(self._lengths) + 1, dtype=np.int64)
        np.cumsum(np.frombuffer(self._lengths, dtype=np.int64), out=offsets[1:])
        present = {name: np.frombuffer(flags, dtype=np.int8).astype(bool)
                   for name, flags in self._present.items() if not all(flags)}
        return TrajectoryTable(columns, offsets, present)


def read_search_log(path: str | Path, model: TwoTBN, *, progress: bool = False,
                    chunk_rows: int = CHUNK_ROWS) -> TrajectoryTable:
    """The logged searches of ``path`` as trajectories of ``model`` (a search model), by run.

    Every agent in ``model.layout`` other than the one of a row stays where it is (its action
    repeats its last cell, from its start for the first step).

    The file is read in chunks of ``chunk_rows`` rows (:func:`read_log_chunks`) and the runs
    are kept in a :class:`TrajectoryTable` (a few bytes per reading). A file whose ``run``
    column never decreases (as ``simulate --log-readings`` writes it; steps may come in any
    order within a run) is turned into trajectories run by run as it is read, holding only the
    run being read besides the table; any other file is read again holding its rows (about 30
    bytes each with the sort's index) to sort them by run. ``progress`` shows a bar of the
    bytes read on stderr.
    """
    path = Path(path)
    with tqdm(total=path.stat().st_size, unit="B", unit_scale=True, file=sys.stderr,
              desc=f"reading {path.name}", disable=not progress, leave=False) as bar:
        table = _read_in_run_order(path, model, chunk_rows, bar)
        if table is None:
            bar.reset()
            table = _read_and_sort(path, model, chunk_rows, bar)
    return table


_INT32 = np.iinfo(np.int32)


def _starts(model: TwoTBN) -> list[int]:
    """Each agent's start cell (-1: unknown), the same for every run."""
    assert model.layout is not None
    starts = [getattr(model.initial_cpd(location), "point_mass", None)
              for location in model.layout.locations]
    return [-1 if s is None else int(s) for s in starts]


def _add_runs(builder: _TableBuilder, model: TwoTBN, starts: Sequence[int],
              columns: Mapping[str, np.ndarray], path: Path) -> None:
    """Add the runs of ``columns`` (rows grouped by run, runs in increasing order; each run's
    rows sorted by step here, stably) to ``builder``."""
    run = columns["run"]
    first = np.flatnonzero(np.r_[True, run[1:] != run[:-1]])
    last = np.r_[first[1:], len(run)]
    others = [key for key in columns if key.startswith("others.")]
    for a, b in zip(first.tolist(), last.tolist()):
        step = columns["step"][a:b]
        order = np.argsort(step, kind="stable")
        builder.add(_trajectory(
            model, starts, step[order], columns["agent"][a:b][order],
            columns["cell"][a:b][order], columns["reading"][a:b][order],
            {key[len("others."):]: columns[key][a:b][order] for key in others},
            f"{path}, run {int(run[a])}"))


def _chunk_columns(chunk: LogChunk, n_agents: int, n_cells: int) -> dict[str, np.ndarray]:
    """A chunk's fields, each in the narrowest integer that holds it (a step out of the int32
    range, which no run of a readable size has, stays int64 to be refused by its run)."""
    step = chunk.step
    wide = len(step) and (step.min() < _INT32.min or step.max() > _INT32.max)
    columns = {"run": chunk.run.copy(), "step": step.astype(np.int64 if wide else np.int32),
               "agent": chunk.agent.astype(_narrow_dtype(n_agents)),
               "cell": chunk.cell.astype(_narrow_dtype(n_cells)),
               "reading": chunk.reading.astype(np.int8)}
    columns.update({f"others.{name}": states.copy() for name, states in chunk.others.items()})
    return columns


def _sizes(model: TwoTBN) -> tuple[int, int]:
    assert model.layout is not None
    return len(model.layout.actions), model.layout.grid.n_cells


def _read_in_run_order(path: Path, model: TwoTBN, chunk_rows: int, bar: tqdm
                       ) -> TrajectoryTable | None:
    """One pass that turns each run into a trajectory once the next run begins; None if the
    ``run`` column decreases somewhere (the caller then sorts). A run refused on the way is
    only refused once the whole file is known to be in run order (elsewhere in an unsorted
    file its rows may still come)."""
    builder, starts = _TableBuilder(model.cardinalities), _starts(model)
    pending: dict[str, np.ndarray] | None = None  # the rows of the run being read
    refused: ValueError | None = None
    for chunk in read_log_chunks(path, model, chunk_rows):
        columns = _chunk_columns(chunk, *_sizes(model))
        if pending is not None:
            columns = {key: np.concatenate([pending[key], columns[key]]) for key in columns}
        run = columns["run"]
        if (run[1:] < run[:-1]).any():
            return None
        # Rows before the last run's first row are whole runs: the run column never falls.
        cut = int(np.searchsorted(run, run[-1], side="left"))
        if cut and refused is None:
            try:
                _add_runs(builder, model, starts, {k: v[:cut] for k, v in columns.items()}, path)
            except ValueError as error:
                refused = error
        pending = {key: value[cut:].copy() for key, value in columns.items()}
        bar.update(chunk.bytes_read - bar.n)
    if refused is not None:
        raise refused
    if pending is None:
        raise ValueError(f"{path}: no logged readings")
    _add_runs(builder, model, starts, pending, path)
    return builder.finish()


def _read_and_sort(path: Path, model: TwoTBN, chunk_rows: int, bar: tqdm) -> TrajectoryTable:
    """The rows held (narrowed, per chunk, so the parsed chunk is freed), sorted by run
    (stable: as they came in the file; each run is sorted by step as it is added), then turned
    into trajectories."""
    kept: dict[str, list[np.ndarray]] = {}
    for chunk in read_log_chunks(path, model, chunk_rows):
        for key, column in _chunk_columns(chunk, *_sizes(model)).items():
            kept.setdefault(key, []).append(column)
        bar.update(chunk.bytes_read - bar.n)
    if not kept:
        raise ValueError(f"{path}: no logged readings")
    columns = {}
    for key in list(kept):
        columns[key] = np.concatenate(kept.pop(key))
    order = np.argsort(columns["run"], kind="stable")
    for key in columns:
        columns[key] = columns[key][order]
    del order
    builder = _TableBuilder(model.cardinalities)
    _add_runs(builder, model, _starts(model), columns, path)
    return builder.finish()


def _trajectory(model: TwoTBN, starts: Sequence[int], steps: np.ndarray, agents: np.ndarray,
                cells: np.ndarray, readings: np.ndarray, others: Mapping[str, np.ndarray],
                where: str) -> Trajectory:
    """One run's rows (sorted by step) as a trajectory; ``starts[j]`` is agent ``j``'s start
    cell (``-1``: unknown)."""
    layout = model.layout
    assert layout is not None
    T = len(steps)
    if not np.array_equal(steps, np.arange(1, T + 1)):
        shown = steps[:10].tolist()
        raise ValueError(f"{where}: steps must be 1..T, each once (one reading per step); got "
                         f"{shown}{'...' if T > 10 else ''}")
    values: dict[str, np.ndarray] = {}
    index = np.arange(1, T + 1)
    for j, action in enumerate(layout.actions):
        column = np.full(T + 1, starts[j], dtype=np.int64)
        mine = agents == j
        # Agent j's cell at each step: the cell of its last row up to that step (its start
        # before its first), i.e. a forward fill of the steps it moved at.
        last = np.maximum.accumulate(np.where(mine, index, 0))
        column[1:] = np.where(last > 0, cells[np.maximum(last, 1) - 1], column[0])
        values[action] = column
    for j, name in enumerate(layout.readings):
        column = np.full(T + 1, -1, dtype=np.int64)
        mine = agents == j
        column[1:][mine] = readings[mine]
        values[name] = column
    for name, states in others.items():
        seen = states != -1
        if seen.any() or name in values:  # a column only where the run observes it
            column = values.get(name, np.full(T + 1, -1, dtype=np.int64))
            column[1:][seen] = states[seen]
            values[name] = column
    for action in layout.actions:
        if (values[action][1:] < 0).any():
            raise ValueError(f"{where}: an agent that never moves needs a known start cell")
        values[action][0] = -1
    trajectory = Trajectory(values)
    trajectory.check(model)
    return trajectory


def write_search_log(path: str | Path, rows: Iterable[Sequence[int]],
                     extra: Sequence[str] = ()) -> None:
    """Write ``(run, step, cell, reading[, agent, *extra values])`` rows as a logged search."""
    path = Path(path)
    temporary = path.with_suffix(path.suffix + ".tmp")
    with temporary.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*LOG_COLUMNS, "agent", *extra])
        for row in rows:
            row = [int(v) for v in row]
            writer.writerow(row if len(row) > 4 else [*row, 0])
    temporary.replace(path)
