"""Data for learning: trajectories (variable values per slice) and logged searches as CSV.

A :class:`Trajectory` holds, per variable, one state per slice ``0..T``; ``-1`` marks a value
that was not observed (controls and evidence have none in slice 0). A variable missing from
the mapping is unobserved throughout (the hidden target of a logged search).

A logged search is a CSV file with the header ``run,step,cell,reading`` and optionally
``agent`` and further observed variables by name (``GPSReading``, ...). Row ``(r, t, c, v)``
says: in run ``r`` at step ``t >= 1`` agent 0 (or ``agent``) was sent to cell ``c`` (its action
state ``c``) and its detector read ``v``. Steps of a run are ``1..T`` with none left out.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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


def read_search_log(path: str | Path, model: TwoTBN) -> list[Trajectory]:
    """The logged searches of ``path`` as trajectories of ``model`` (a search model), by run.

    Every agent in ``model.layout`` other than the one of a row stays where it is (its action
    repeats its last cell, from its start for the first step).
    """
    layout = model.layout
    if layout is None:
        raise ValueError(f"model {model.name!r} is not a search model (no layout): it cannot "
                         "read logged searches")
    path = Path(path)
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = reader.fieldnames or []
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
        rows: dict[int, list[tuple[int, int, int, int, dict[str, int]]]] = {}
        for line, record in enumerate(reader, start=2):
            try:
                run, step, cell = int(record["run"]), int(record["step"]), int(record["cell"])
                reading = int(record["reading"])
                agent = int(record.get("agent") or 0)
                others = {n: by_name[n].state_index(record[n]) if not record[n].lstrip("-").isdigit()
                          else int(record[n]) for n in extra if record[n] != ""}
            except (TypeError, ValueError) as error:
                raise ValueError(f"{path}, line {line}: {error}") from None
            if not 0 <= agent < len(layout.actions):
                raise ValueError(f"{path}, line {line}: agent {agent} out of range "
                                 f"0..{len(layout.actions) - 1}")
            if not 0 <= cell < layout.grid.n_cells:
                raise ValueError(f"{path}, line {line}: cell {cell} out of range "
                                 f"0..{layout.grid.n_cells - 1}")
            if reading not in (0, 1):
                raise ValueError(f"{path}, line {line}: a binary reading is 0 or 1, got {reading}")
            rows.setdefault(run, []).append((step, agent, cell, reading, others))
    if not rows:
        raise ValueError(f"{path}: no logged readings")
    return [_trajectory(model, rows[run], f"{path}, run {run}") for run in sorted(rows)]


def _trajectory(model: TwoTBN, rows: list[tuple[int, int, int, int, dict[str, int]]],
                where: str) -> Trajectory:
    layout = model.layout
    assert layout is not None
    rows = sorted(rows, key=lambda r: r[0])
    steps = [r[0] for r in rows]
    if steps != list(range(1, len(rows) + 1)):
        raise ValueError(f"{where}: steps must be 1..T, each once (one reading per step); got "
                         f"{steps[:10]}{'...' if len(steps) > 10 else ''}")
    T = len(rows)
    values: dict[str, np.ndarray] = {}
    for j, action in enumerate(layout.actions):
        start = model.initial_cpd(layout.locations[j])
        first = getattr(start, "point_mass", None)
        values[action] = np.full(T + 1, -1 if first is None else int(first), dtype=np.int64)
    for name in (*layout.readings, *(n for r in rows for n in r[4])):
        values.setdefault(name, np.full(T + 1, -1, dtype=np.int64))
    for step, agent, cell, reading, others in rows:
        for j, action in enumerate(layout.actions):
            values[action][step] = cell if j == agent else values[action][step - 1]
        values[layout.readings[agent]][step] = reading
        for name, state in others.items():
            values[name][step] = state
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
