"""The study specification: a base experiment configuration and a ``[sweep]`` of dotted configuration paths.

A study file is a ``simulate`` configuration (the same sections and keys, see
:class:`~rocsafe_dbn.spec.ExperimentSpec`) plus one table::

    [sweep]
    "model.p_present" = [0.25, 0.5, 0.75]
    "search.agents" = [1, 2, 3]

Its keys are ``section.key`` paths of the configuration (quoted, or written as TOML dotted keys
``model.p_present = [...]``, which TOML reads as a nested table: both mean the same) and its values
are non-empty lists. The study is the Cartesian product of the lists, in the order the keys are
written with the last key varying fastest (like nested loops), so the example has 9 points:
``(0.25, 1), (0.25, 2), (0.25, 3), (0.5, 1), ...``. A point's index in that order is part of the
seed of its random streams (see :mod:`rocsafe_dbn.study.runner`).

Every point is validated by building its configuration with
:meth:`~rocsafe_dbn.spec.ExperimentSpec.from_dict`; an error names the point and the key.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

from rocsafe_dbn.spec.errors import load_toml
from rocsafe_dbn.spec.experiment import SECTIONS, ExperimentSpec

PROGRESS_FROM = 500  # points; fewer are checked in about a tenth of a second

__all__ = ["Study", "StudyPoint"]


@dataclass(frozen=True)
class StudyPoint:
    """One point of a study.

    ``index`` is the position in the Cartesian product order; ``values`` maps each swept dotted
    path to this point's value (as written in the study file); ``config`` is the validated
    configuration of the point.
    """

    index: int
    values: dict[str, Any]
    config: ExperimentSpec

    def label(self) -> str:
        """``model.p_present=0.25, search.agents=2``."""
        return ", ".join(f"{key}={value!r}" for key, value in self.values.items())


@dataclass(frozen=True)
class Study:
    """A validated study: the base configuration (plain nested dictionaries, as TOML reads it),
    the swept paths with their values, and every point in Cartesian product order."""

    base: dict[str, Any]
    sweep: tuple[tuple[str, tuple[Any, ...]], ...]
    points: tuple[StudyPoint, ...]

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(key for key, _ in self.sweep)

    KIND: ClassVar[str] = "study"

    def to_dict(self) -> dict[str, Any]:
        """The study as a TOML/JSON-ready dictionary (base sections plus ``sweep``)."""
        return {**copy.deepcopy(self.base), "sweep": {key: list(values) for key, values in self.sweep}}

    @classmethod
    def load(cls, path: str | Path, max_points: int | None = None, progress: bool = False) -> Self:
        """Read and validate a study file (TOML); see :meth:`from_dict`."""
        path = Path(path)
        data = load_toml(path, cls.KIND)
        try:
            return cls.from_dict(data, max_points=max_points, progress=progress)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], max_points: int | None = None,
                  progress: bool = False, base: str | Path | None = None) -> Self:
        """Validate a study given as nested dictionaries (as TOML reads it).

        The number of points (the product of the list lengths) is checked against ``max_points``
        before any is built; the points are then enumerated one at a time and each validated,
        with a progress bar on stderr when ``progress`` is true and there are many.

        ``max_points`` defaults to the toolkit's limit
        (:data:`rocsafe_dbn.simulation.limits.DEFAULT_LIMITS`); ``base`` is the folder relative
        model ``file`` paths are taken from (default: the working directory).

        Raises
        ------
        ValueError
            No ``[sweep]`` table; a swept path that is not ``section.key`` of the configuration; a
            value that is not a non-empty list, or repeats an entry; more points than
            ``max_points`` (the message names the option that raises it); or a point whose
            configuration is invalid (the message names the point and the key).
        """
        folder, tables = base, copy.deepcopy(dict(data))  # the model files' folder; the base
        if "sweep" not in tables:
            raise ValueError("a study needs a [sweep] table of dotted configuration paths and lists, "
                             "e.g. \"model.p_present\" = [0.25, 0.5]; for one configuration use "
                             "`rocsafe-dbn simulate`")
        raw = tables.pop("sweep")
        if not isinstance(raw, dict):
            raise ValueError(f"[sweep] must be a table, got {raw!r}")
        sweep = tuple((key, _check_values(key, values)) for key, values in _flatten(raw))
        if not sweep:
            raise ValueError("[sweep] is empty; give at least one dotted path and its list of values")
        for key, _ in sweep:
            _check_path(key)

        total = math.prod(len(values) for _, values in sweep)
        if max_points is None:
            from rocsafe_dbn.simulation.limits import DEFAULT_LIMITS  # (imports the spec)

            max_points = DEFAULT_LIMITS.max_points
        if total > max_points:
            sizes = " x ".join(f"{len(values)} ({key})" for key, values in sweep)
            raise ValueError(f"[sweep] has {sizes} = {total} points, above the limit of {max_points}; "
                             f"sweep fewer values, or raise the limit with --max-points N")
        points = []
        combinations = itertools.product(*(values for _, values in sweep))  # lazily: one at a time
        from tqdm import tqdm

        bar = tqdm(combinations, total=total, desc="checking points", unit="point", file=sys.stderr,
                   disable=not progress or total < PROGRESS_FROM, leave=False)
        for index, combination in enumerate(bar):
            values = dict(zip((key for key, _ in sweep), combination))
            point_data = copy.deepcopy(tables)
            for key, value in values.items():
                section, name = key.split(".")
                table = point_data.setdefault(section, {})
                if not isinstance(table, dict):
                    raise ValueError(f"[{section}] must be a table, got {table!r}")
                table[name] = copy.deepcopy(value)
            where = (f"[sweep] point {index + 1} of {total} ("
                     + ", ".join(f"{k} = {v!r}" for k, v in values.items()) + ")")
            points.append(StudyPoint(index, values, _build(point_data, where, folder)))
        return cls(base=tables, sweep=sweep, points=tuple(points))


def _flatten(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{"model": {"p_present": [...]}}`` (TOML dotted keys) -> ``[("model.p_present", [...])]``."""
    items: list[tuple[str, Any]] = []
    for key, value in table.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            items.extend(_flatten(value, path + "."))
        else:
            items.append((path, value))
    return items


def _check_path(key: str) -> None:
    parts = key.split(".")
    sections = ", ".join(sorted(SECTIONS))
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"[sweep] {key!r} is not a configuration path 'section.key' "
                         f"(sections: {sections})")
    section, name = parts
    if section == "agent":
        raise ValueError(f"[sweep] {key!r}: [[agent]] tables cannot be swept; sweep the shared "
                         f"sections instead (sections: {sections})")
    if section not in SECTIONS:
        raise ValueError(f"[sweep] {key!r}: unknown section [{section}]; sections: {sections}")
    fields = [f.name for f in dataclasses.fields(SECTIONS[section])]
    if name not in fields:
        raise ValueError(f"[sweep] {key!r}: unknown key {name!r} in [{section}]; keys of "
                         f"[{section}]: {', '.join(fields)}")


def _check_values(key: str, values: Any) -> tuple[Any, ...]:
    if not isinstance(values, list):
        raise ValueError(f"[sweep] {key!r} must be a list of values, got {values!r}")
    if not values:
        raise ValueError(f"[sweep] {key!r} is an empty list; give at least one value")
    for i, value in enumerate(values):
        if value in values[:i]:
            raise ValueError(f"[sweep] {key!r} lists {value!r} twice")
    return tuple(values)


def _build(data: Mapping[str, Any], where: str, folder: str | Path | None) -> ExperimentSpec:
    try:
        return ExperimentSpec.from_dict(data, base=folder)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
