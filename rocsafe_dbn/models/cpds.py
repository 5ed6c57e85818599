"""Conditional probability distributions of a declared 2-TBN.

Every CPD names its ``variable`` and its ``parents``. A parent is a reference: ``"X"`` is
``X`` in the same slice, ``"X[t-1]"`` (see :func:`~rocsafe_dbn.models.variables.previous`)
is ``X`` in the previous slice. Structured CPDs (deterministic rules, static variables,
binary sensors) never need a dense table; every CPD can still produce one with
:meth:`table` for export and brute-force checks on small models.

Axis convention of every dense table: axis 0 is the variable, axes ``1..`` are the
parents in the order of ``parents``; ``table[:, j1, j2, ...]`` sums to 1.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rocsafe_dbn._text import shown

if TYPE_CHECKING:
    import scipy.sparse

SUM_TOLERANCE = 1e-9


def _sparse() -> ModuleType:
    """``scipy.sparse``, imported on first use: only moving targets need it, and it costs
    a noticeable part of the package's start-up."""
    import scipy.sparse

    return scipy.sparse


def _check_rate(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, (int, float, np.floating)) and 0.0 <= float(value) <= 1.0):
        raise ValueError(f"{owner}: {name} must be a probability in [0, 1], got {shown(value)}")


def _freeze_rates(cpd: Any) -> None:
    """Validate a sensor CPD's ``fpr``/``fnr`` and store them as floats."""
    for name in ("fpr", "fnr"):
        _check_rate(f"sensor CPD of {cpd.variable!r}", name, getattr(cpd, name))
        object.__setattr__(cpd, name, float(getattr(cpd, name)))


def binary_rates(fpr: float, fnr: float, reading: int) -> tuple[float, float]:
    """``(P(reading | target in the sampled cell), P(reading | no target there))``."""
    if reading == 1:
        return 1.0 - fnr, fpr
    if reading == 0:
        return fnr, 1.0 - fpr
    raise ValueError(f"a binary reading is 0 or 1, got {reading!r}")


def _cached(cpd: Any, name: str, build: Any) -> Any:
    """A value derived from a CPD's (immutable) data, computed once per CPD."""
    value = cpd.__dict__.get(name)
    if value is None:
        value = build()
        object.__setattr__(cpd, name, value)
    return value


def _inverse_cdf(cumulative: np.ndarray, u: np.ndarray) -> np.ndarray:
    """State ``i`` with ``cumulative[i-1] <= u < cumulative[i]`` along axis 0 (rounding clipped)."""
    state = (cumulative <= u).sum(axis=0)
    return np.minimum(state, cumulative.shape[0] - 1).astype(np.int64)


def _frozen_array(values: Any, dtype: Any) -> np.ndarray:
    array = np.array(values, dtype=dtype)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class CPD(abc.ABC):
    """Base of all CPDs: the variable, its parents, and the shared validation."""

    variable: str
    parents: tuple[str, ...]

    kind: ClassVar[str] = ""
    deterministic: ClassVar[bool] = False

    def validate(self, cards: Mapping[str, int]) -> None:
        """Check shapes against ``cards`` (cardinality of the variable and of every parent)."""

    @abc.abstractmethod
    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        """Dense table, shape ``(card(variable), *card(parents))``."""

    def evaluate(self, parent_states: Sequence[int]) -> int:
        """The child state of a deterministic CPD for the given parent states."""
        raise TypeError(f"CPD of {self.variable!r} ({self.kind}) is not deterministic")

    @abc.abstractmethod
    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        """One draw of the variable per row, given its parents' states.

        ``parents`` holds one ``(R,)`` int array per parent, in the order of :attr:`parents`
        (``R = size``); the result is an ``(R,)`` int64 array. A stochastic CPD draws exactly ``R`` uniforms
        (one per row, inverse-CDF), a deterministic one none, so the number of variates a
        sampler takes depends on the array shapes only.
        """

    def parameters(self) -> dict[str, Any]:
        """The CPD's data beyond variable and parents, as plain JSON-ready values."""
        return {}

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "variable": self.variable, "parents": list(self.parents),
                **self.parameters()}


@dataclass(frozen=True, eq=False)
class TabularCPD(CPD):
    """A dense table ``values[x, p1, p2, ...] = P(variable = x | parents = (p1, p2, ...))``."""

    values: np.ndarray = field(default_factory=lambda: np.ones(1))
    kind: ClassVar[str] = "tabular"

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=float)
        if values.ndim != 1 + len(self.parents):
            raise ValueError(
                f"CPD of {self.variable!r}: table has {values.ndim} axes, expected "
                f"{1 + len(self.parents)} (the variable and {len(self.parents)} parent(s))"
            )
        if not np.isfinite(values).all() or (values < 0).any():
            bad = values[~np.isfinite(values) | (values < 0)].flat[0]
            raise ValueError(f"CPD of {self.variable!r}: probabilities must be >= 0, got {shown(bad)}")
        sums = values.sum(axis=0)
        worst = np.unravel_index(np.argmax(np.abs(sums - 1.0)), sums.shape)
        if abs(sums[worst] - 1.0) > SUM_TOLERANCE:
            raise ValueError(
                f"CPD of {self.variable!r}: the column for parent states {tuple(int(i) for i in worst)} "
                f"sums to {shown(sums[worst])}, not 1 (tolerance {SUM_TOLERANCE})"
            )
        object.__setattr__(self, "values", _frozen_array(values, float))

    def validate(self, cards: Mapping[str, int]) -> None:
        expected = (cards[self.variable], *(cards[p] for p in self.parents))
        if self.values.shape != expected:
            raise ValueError(
                f"CPD of {self.variable!r}: table shape {self.values.shape} does not match the "
                f"cardinalities {expected} of ({', '.join((self.variable, *self.parents))})"
            )

    @property
    def point_mass(self) -> int | None:
        """The state that has probability 1 when the CPD has no parents and is one-hot."""
        if self.parents or not np.isclose(self.values.max(), 1.0, rtol=0, atol=SUM_TOLERANCE):
            return None
        return int(np.argmax(self.values))

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        return self.values

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        cumulative = _cached(self, "_cumulative", lambda: np.cumsum(self.values, axis=0))
        if parents:
            columns = cumulative[(slice(None), *parents)]  # (card, R)
        else:
            columns = np.broadcast_to(cumulative[:, None], (len(cumulative), size))
        return _inverse_cdf(columns, rng.random(size))

    def parameters(self) -> dict[str, Any]:
        return {"values": self.values.tolist()}


@dataclass(frozen=True, eq=False)
class StaticCPD(CPD):
    """``variable_t = variable_{t-1}`` with probability 1 (a static target). One parent, ``X[t-1]``."""

    kind: ClassVar[str] = "static"
    deterministic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        from rocsafe_dbn.models.variables import previous

        if self.parents != (previous(self.variable),):
            raise ValueError(
                f"static CPD of {self.variable!r} must have the single parent "
                f"{previous(self.variable)!r}, got {self.parents!r}"
            )

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        return np.eye(cards[self.variable])

    def evaluate(self, parent_states: Sequence[int]) -> int:
        return int(parent_states[0])

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        return np.asarray(parents[0], dtype=np.int64).copy()


@dataclass(frozen=True, eq=False)
class DeterministicCPD(CPD):
    """``variable = function[p1, p2, ...]``: a deterministic function given as an integer table."""

    function: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))
    kind: ClassVar[str] = "deterministic"
    deterministic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        function = np.asarray(self.function)
        if function.ndim != len(self.parents):
            raise ValueError(
                f"deterministic CPD of {self.variable!r}: function has {function.ndim} axes, "
                f"expected one per parent ({len(self.parents)})"
            )
        object.__setattr__(self, "function", _frozen_array(function, np.int64))

    def validate(self, cards: Mapping[str, int]) -> None:
        expected = tuple(cards[p] for p in self.parents)
        if self.function.shape != expected:
            raise ValueError(
                f"deterministic CPD of {self.variable!r}: function shape {self.function.shape} "
                f"does not match the parent cardinalities {expected}"
            )
        card = cards[self.variable]
        if self.function.size and (self.function.min() < 0 or self.function.max() >= card):
            raise ValueError(
                f"deterministic CPD of {self.variable!r}: values must lie in 0..{card - 1}, "
                f"got {int(self.function.min())}..{int(self.function.max())}"
            )

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        card = cards[self.variable]
        return np.moveaxis(np.eye(card)[self.function], -1, 0)

    def evaluate(self, parent_states: Sequence[int]) -> int:
        return int(self.function[tuple(parent_states)])

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        return self.function[tuple(parents)].astype(np.int64)

    def parameters(self) -> dict[str, Any]:
        return {"function": self.function.tolist()}


@dataclass(frozen=True, eq=False)
class SwitchCPD(CPD):
    """A deterministic rule switched by the first parent, in O(cardinality) storage.

    For selector state ``s = parent_0``: if ``sources[s] == -1`` the child is the constant
    ``constants[s]``; otherwise it is ``maps[j][parent_j]`` with ``j = sources[s]`` (``maps[j]``
    empty means the identity, for a parent with the child's states).

    Examples: the agent ``AgentLoc_t`` given ``(Action_t, AgentLoc_{t-1})`` is the constant
    ``cell_i`` after ``move_cell_i`` and a copy of ``AgentLoc_{t-1}`` after a ``terminate_*``;
    ``SearchStatus_t`` given ``(SearchStatus_{t-1}, Action_t)`` copies a terminated status and
    otherwise maps the action to ``ongoing`` / ``terminated_*``.
    """

    sources: tuple[int, ...] = ()
    constants: tuple[int, ...] = ()
    maps: tuple[tuple[int, ...], ...] = ()
    kind: ClassVar[str] = "switch"
    deterministic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "sources", tuple(int(s) for s in self.sources))
        object.__setattr__(self, "constants", tuple(int(c) for c in self.constants))
        maps = tuple(tuple(int(v) for v in m) for m in self.maps) or tuple(() for _ in self.parents)
        object.__setattr__(self, "maps", maps)
        if not self.parents:
            raise ValueError(f"switch CPD of {self.variable!r} needs a selector parent")
        if len(self.maps) != len(self.parents):
            raise ValueError(f"switch CPD of {self.variable!r}: give one map per parent")
        if len(self.sources) != len(self.constants):
            raise ValueError(f"switch CPD of {self.variable!r}: sources and constants differ in length")
        for s in self.sources:
            if not -1 <= s < len(self.parents):
                raise ValueError(f"switch CPD of {self.variable!r}: source {s} names no parent")

    def validate(self, cards: Mapping[str, int]) -> None:
        card = cards[self.variable]
        selector_card = cards[self.parents[0]]
        if len(self.sources) != selector_card:
            raise ValueError(
                f"switch CPD of {self.variable!r}: {len(self.sources)} cases for the "
                f"{selector_card} states of selector {self.parents[0]!r}"
            )
        for s, c in zip(self.sources, self.constants):
            if s == -1 and not 0 <= c < card:
                raise ValueError(f"switch CPD of {self.variable!r}: constant {c} outside 0..{card - 1}")
        for j, (parent, mapping) in enumerate(zip(self.parents, self.maps)):
            if j not in self.sources:
                continue
            if not mapping and cards[parent] != card:
                raise ValueError(
                    f"switch CPD of {self.variable!r}: parent {parent!r} is copied without a map "
                    f"but has {cards[parent]} states, the variable {card}"
                )
            if mapping and (len(mapping) != cards[parent] or min(mapping) < 0 or max(mapping) >= card):
                raise ValueError(f"switch CPD of {self.variable!r}: bad map for parent {parent!r}")

    def evaluate(self, parent_states: Sequence[int]) -> int:
        case = int(parent_states[0])
        source = self.sources[case]
        if source == -1:
            return self.constants[case]
        value = int(parent_states[source])
        mapping = self.maps[source]
        return mapping[value] if mapping else value

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        case = np.asarray(parents[0], dtype=np.int64)
        sources = np.asarray(self.sources, dtype=np.int64)[case]
        result = np.asarray(self.constants, dtype=np.int64)[case]
        for j, mapping in enumerate(self.maps):
            rows = sources == j
            if rows.any():
                values = np.asarray(parents[j], dtype=np.int64)[rows]
                result[rows] = np.asarray(mapping, dtype=np.int64)[values] if mapping else values
        return result

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        parent_cards = tuple(cards[p] for p in self.parents)
        function = np.zeros(parent_cards, dtype=np.int64)
        for states in np.ndindex(*parent_cards):
            function[states] = self.evaluate(states)
        return np.moveaxis(np.eye(cards[self.variable])[function], -1, 0)

    def parameters(self) -> dict[str, Any]:
        return {"sources": list(self.sources), "constants": list(self.constants),
                "maps": [list(m) for m in self.maps]}


@dataclass(frozen=True, eq=False)
class TransitionCPD(CPD):
    """``P(X_t = i | X_{t-1} = j) = matrix[i, j]``, stored sparse (a moving target).

    One parent, ``X[t-1]``; columns sum to 1.
    """

    matrix: scipy.sparse.csr_array = field(default_factory=lambda: _sparse().csr_array((1, 1)))
    kind: ClassVar[str] = "transition"

    def __post_init__(self) -> None:
        from rocsafe_dbn.models.variables import previous

        if self.parents != (previous(self.variable),):
            raise ValueError(
                f"transition CPD of {self.variable!r} must have the single parent "
                f"{previous(self.variable)!r}, got {self.parents!r}"
            )
        matrix = _sparse().csr_array(self.matrix, dtype=float)
        if matrix.shape[0] != matrix.shape[1]:
            raise ValueError(f"transition CPD of {self.variable!r}: matrix must be square, got {matrix.shape}")
        if matrix.nnz and (matrix.data.min() < 0 or not np.isfinite(matrix.data).all()):
            raise ValueError(f"transition CPD of {self.variable!r}: probabilities must be >= 0")
        sums = np.asarray(matrix.sum(axis=0)).ravel()
        worst = int(np.argmax(np.abs(sums - 1.0)))
        if abs(sums[worst] - 1.0) > SUM_TOLERANCE:
            raise ValueError(
                f"transition CPD of {self.variable!r}: column {worst} sums to {shown(sums[worst])}, not 1"
            )
        object.__setattr__(self, "matrix", matrix)

    def validate(self, cards: Mapping[str, int]) -> None:
        if self.matrix.shape[0] != cards[self.variable]:
            raise ValueError(
                f"transition CPD of {self.variable!r}: matrix is {self.matrix.shape}, the variable "
                f"has {cards[self.variable]} states"
            )

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        return self.matrix.toarray()

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        indptr, indices, offsets = _cached(self, "_columns", self._column_cdfs)
        previous_state = np.asarray(parents[0], dtype=np.int64)
        u = rng.random(previous_state.shape)
        # Column j's cumulative sums are stored shifted by j, so one sorted array serves all
        # columns: the draw is the first entry of column j whose shifted sum exceeds j + u.
        position = np.searchsorted(offsets, previous_state + u, side="right")
        position = np.clip(position, indptr[previous_state], indptr[previous_state + 1] - 1)
        return indices[position].astype(np.int64)

    def _column_cdfs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        csc = _sparse().csc_array(self.matrix)
        csc.sort_indices()
        keep = csc.data > 0
        column = np.repeat(np.arange(csc.shape[1]), np.diff(csc.indptr))[keep]
        indices, data = csc.indices[keep], csc.data[keep]
        indptr = np.concatenate([[0], np.cumsum(np.bincount(column, minlength=csc.shape[1]))])
        within = np.cumsum(data) - np.repeat(np.concatenate([[0.0], np.cumsum(data)])[indptr[:-1]],
                                             np.diff(indptr))
        return indptr, indices, within + column

    def parameters(self) -> dict[str, Any]:
        coo = self.matrix.tocoo()
        return {"shape": list(coo.shape), "rows": coo.row.tolist(), "cols": coo.col.tolist(),
                "data": coo.data.tolist()}


@dataclass(frozen=True, eq=False)
class BinarySensorCPD(CPD):
    """The binary detector of the world model (docs/concepts/world-model.md), for one or several targets.

    Parents: ``(location, target_1, ..., target_K)``. ``match[a]`` is the state of a target
    variable that means "in the cell sampled from location state ``a``". Then

        P(reading = 1 | location = a, targets) = 1 - fnr  if any target == match[a]
                                                 fpr      otherwise.

    States of the reading: ``0`` then ``1``.
    """

    fpr: float = 0.0
    fnr: float = 0.0
    match: tuple[int, ...] = ()
    kind: ClassVar[str] = "binary_sensor"

    def __post_init__(self) -> None:
        _freeze_rates(self)
        object.__setattr__(self, "match", tuple(int(m) for m in self.match))
        if len(self.parents) < 2:
            raise ValueError(
                f"sensor CPD of {self.variable!r} needs a location parent and at least one target parent"
            )

    @property
    def location(self) -> str:
        return self.parents[0]

    @property
    def targets(self) -> tuple[str, ...]:
        return self.parents[1:]

    def validate(self, cards: Mapping[str, int]) -> None:
        owner = f"sensor CPD of {self.variable!r}"
        if cards[self.variable] != 2:
            raise ValueError(f"{owner}: a binary reading has 2 states, the variable has {cards[self.variable]}")
        if len(self.match) != cards[self.location]:
            raise ValueError(
                f"{owner}: match has {len(self.match)} entries, location {self.location!r} has "
                f"{cards[self.location]} states"
            )
        target_cards = {cards[t] for t in self.targets}
        if len(target_cards) != 1:
            raise ValueError(f"{owner}: all target parents must have the same states")
        (card,) = target_cards
        if self.match and (min(self.match) < 0 or max(self.match) >= card):
            raise ValueError(f"{owner}: match values must lie in 0..{card - 1}")

    def rates(self, reading: int) -> tuple[float, float]:
        """``(P(reading | target in sampled cell), P(reading | not))``."""
        return binary_rates(self.fpr, self.fnr, reading)

    def likelihood(self, reading: int, location: int, target_card: int) -> np.ndarray:
        """``P(reading | location, targets)`` over the target axes, shape ``(target_card,) * K``."""
        hit, miss = self.rates(reading)
        k = len(self.targets)
        cell = self.match[location]
        grids = np.indices((target_card,) * k, sparse=True)
        any_hit = np.zeros((target_card,) * k, dtype=bool)
        for axis_index in grids:
            any_hit = any_hit | (axis_index == cell)
        return np.where(any_hit, hit, miss)

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        target_card = cards[self.targets[0]]
        on = np.stack([self.likelihood(1, a, target_card) for a in range(cards[self.location])])
        return np.stack([1.0 - on, on])  # (2, location, targets...)

    def p_one(self, parents: Sequence[np.ndarray]) -> np.ndarray:
        """``P(reading = 1)`` per row given ``(location, targets...)`` states."""
        cell = np.asarray(self.match, dtype=np.int64)[np.asarray(parents[0], dtype=np.int64)]
        hit = np.zeros(cell.shape, dtype=bool)
        for target in parents[1:]:
            hit |= np.asarray(target) == cell
        return np.where(hit, 1.0 - self.fnr, self.fpr)

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        p = self.p_one(parents)
        return (rng.random(p.shape) < p).astype(np.int64)

    def parameters(self) -> dict[str, Any]:
        return {"fpr": self.fpr, "fnr": self.fnr, "match": list(self.match)}


@dataclass(frozen=True, eq=False)
class OccupancySensorCPD(CPD):
    """The binary detector over an independent-cell occupancy map (docs/concepts/several.md).

    Parents: ``(location, occupied_0, ..., occupied_{n-1})``, each ``occupied_i`` binary
    (``0`` free, ``1`` occupied); location state ``a`` samples cell ``cells[a]``:

        P(reading = 1 | location = a, occupied) = 1 - fnr if occupied_{cells[a]} else fpr.
    """

    fpr: float = 0.0
    fnr: float = 0.0
    cells: tuple[int, ...] = ()
    kind: ClassVar[str] = "occupancy_sensor"

    def __post_init__(self) -> None:
        _freeze_rates(self)
        object.__setattr__(self, "cells", tuple(int(c) for c in self.cells))

    @property
    def location(self) -> str:
        return self.parents[0]

    def validate(self, cards: Mapping[str, int]) -> None:
        owner = f"sensor CPD of {self.variable!r}"
        if len(self.cells) != cards[self.location]:
            raise ValueError(f"{owner}: cells must give one occupancy parent per location state")
        if any(not 0 <= c < len(self.parents) - 1 for c in self.cells):
            raise ValueError(f"{owner}: cells must index the occupancy parents")
        if any(cards[p] != 2 for p in self.parents[1:]) or cards[self.variable] != 2:
            raise ValueError(f"{owner}: occupancy parents and the reading must be binary")

    def rates(self, reading: int) -> tuple[float, float]:
        """``(P(reading | sampled cell occupied), P(reading | free))``."""
        return binary_rates(self.fpr, self.fnr, reading)

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        n_occ = len(self.parents) - 1
        shape = (cards[self.location],) + (2,) * n_occ
        on = np.empty(shape)
        for a in range(cards[self.location]):
            occupied = np.indices((2,) * n_occ)[self.cells[a]] == 1
            on[a] = np.where(occupied, 1.0 - self.fnr, self.fpr)
        return np.stack([1.0 - on, on])

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        occupancy = np.stack([np.asarray(p) for p in parents[1:]])  # (cells, R)
        parent = np.asarray(self.cells, dtype=np.int64)[np.asarray(parents[0], dtype=np.int64)]
        occupied = occupancy[parent, np.arange(occupancy.shape[1])] == 1
        p = np.where(occupied, 1.0 - self.fnr, self.fpr)
        return (rng.random(p.shape) < p).astype(np.int64)

    def parameters(self) -> dict[str, Any]:
        return {"fpr": self.fpr, "fnr": self.fnr, "cells": list(self.cells)}


@dataclass(frozen=True, eq=False)
class DistinctCellCPD(CPD):
    """A target in a uniformly chosen cell that no earlier target holds, or absent.

    States ``0 .. n_cells-1`` are cells and ``n_cells`` is ``absent``. Parents are the earlier
    targets (same states, any number, possibly none). With probability ``1 - p_present`` the
    target is absent; otherwise it is uniform over the cells its parents do not occupy (absent
    if they occupy every cell). With ``p_present = 1`` a chain of these places exactly ``K``
    targets in distinct cells, drawn uniformly without replacement, in O(K) storage.
    """

    n_cells: int = 1
    p_present: float = 1.0
    kind: ClassVar[str] = "distinct_cell"

    def __post_init__(self) -> None:
        if isinstance(self.n_cells, bool) or not isinstance(self.n_cells, (int, np.integer)) \
                or self.n_cells < 1:
            raise ValueError(f"distinct-cell CPD of {self.variable!r}: n_cells must be a positive "
                             f"integer, got {self.n_cells!r}")
        _check_rate(f"distinct-cell CPD of {self.variable!r}", "p_present", self.p_present)
        object.__setattr__(self, "n_cells", int(self.n_cells))
        object.__setattr__(self, "p_present", float(self.p_present))

    def validate(self, cards: Mapping[str, int]) -> None:
        for name in (self.variable, *self.parents):
            if cards[name] != self.n_cells + 1:
                raise ValueError(
                    f"distinct-cell CPD of {self.variable!r}: {name!r} has {cards[name]} states, "
                    f"expected the {self.n_cells} cells and 'absent'"
                )

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        n = self.n_cells
        table = np.zeros((n + 1,) + (n + 1,) * len(self.parents))
        for earlier in np.ndindex(*((n + 1,) * len(self.parents))):
            free = sorted(set(range(n)) - set(earlier))
            if free:
                table[(free, *earlier)] = self.p_present / len(free)
                table[(n, *earlier)] = 1.0 - self.p_present
            else:
                table[(n, *earlier)] = 1.0
        return table

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        n = self.n_cells
        u = rng.random(size)
        taken = (np.sort(np.stack([np.asarray(p) for p in parents]), axis=0) if parents
                 else np.zeros((0, size), dtype=np.int64))
        if len(taken) > 1:  # parents sharing a cell take it once (as in the table)
            taken[1:][taken[1:] == taken[:-1]] = n
        n_free = n - (taken < n).sum(axis=0)
        present = u < self.p_present
        # Reuse the uniform: given presence it is uniform on [0, p_present).
        scaled = np.where(present, u / self.p_present if self.p_present > 0 else 0.0, 0.0)
        rank = np.minimum((scaled * n_free).astype(np.int64), np.maximum(n_free - 1, 0))
        # The rank-th free cell: step over the taken cells in increasing order.
        cell = rank
        for row in taken:
            cell = cell + ((row < n) & (row <= cell))
        return np.where(present & (n_free > 0), cell, n).astype(np.int64)

    def parameters(self) -> dict[str, Any]:
        return {"n_cells": self.n_cells, "p_present": self.p_present}


@dataclass(frozen=True, eq=False)
class SwitchedSensorCPD(CPD):
    """A binary detector whose rates are switched by another variable (say a battery level).

    Parents: ``(selector, location, target_1, ..., target_K)``. For selector state ``s``

        P(reading = 1 | s, location = a, targets) = 1 - fnr[s]  if any target == match[a]
                                                    fpr[s]      otherwise,

    so ``S`` pairs of rates replace a dense ``2 x S x L x (n+1)^K`` table.
    """

    fpr: tuple[float, ...] = ()
    fnr: tuple[float, ...] = ()
    match: tuple[int, ...] = ()
    kind: ClassVar[str] = "switched_sensor"

    def __post_init__(self) -> None:
        owner = f"switched sensor CPD of {self.variable!r}"
        object.__setattr__(self, "fpr", tuple(float(v) for v in self.fpr))
        object.__setattr__(self, "fnr", tuple(float(v) for v in self.fnr))
        object.__setattr__(self, "match", tuple(int(m) for m in self.match))
        if len(self.fpr) != len(self.fnr) or not self.fpr:
            raise ValueError(f"{owner}: give one fpr and one fnr per selector state")
        for name in ("fpr", "fnr"):
            for value in getattr(self, name):
                _check_rate(owner, name, value)
        if len(self.parents) < 3:
            raise ValueError(f"{owner}: parents are (selector, location, target, ...)")

    @property
    def selector(self) -> str:
        return self.parents[0]

    @property
    def location(self) -> str:
        return self.parents[1]

    @property
    def targets(self) -> tuple[str, ...]:
        return self.parents[2:]

    def validate(self, cards: Mapping[str, int]) -> None:
        owner = f"switched sensor CPD of {self.variable!r}"
        if cards[self.variable] != 2:
            raise ValueError(f"{owner}: a binary reading has 2 states, the variable has {cards[self.variable]}")
        if len(self.fpr) != cards[self.selector]:
            raise ValueError(f"{owner}: {len(self.fpr)} rate pairs for the {cards[self.selector]} "
                             f"states of selector {self.selector!r}")
        if len(self.match) != cards[self.location]:
            raise ValueError(f"{owner}: match has {len(self.match)} entries, location "
                             f"{self.location!r} has {cards[self.location]} states")
        target_card = cards[self.targets[0]]
        if self.match and (min(self.match) < 0 or max(self.match) >= target_card):
            raise ValueError(f"{owner}: match values must lie in 0..{target_card - 1}")

    def table(self, cards: Mapping[str, int]) -> np.ndarray:
        selector, location = cards[self.selector], cards[self.location]
        target_cards = [cards[t] for t in self.targets]
        grids = np.indices(target_cards, sparse=True)
        on = np.empty((selector, location, *target_cards))
        for a in range(location):
            hit = np.zeros(target_cards, dtype=bool)
            for axis_index in grids:
                hit = hit | (axis_index == self.match[a])
            for s in range(selector):
                on[s, a] = np.where(hit, 1.0 - self.fnr[s], self.fpr[s])
        return np.stack([1.0 - on, on])

    def sample(self, parents: Sequence[np.ndarray], size: int,
               rng: np.random.Generator) -> np.ndarray:
        selector = np.asarray(parents[0], dtype=np.int64)
        cell = np.asarray(self.match, dtype=np.int64)[np.asarray(parents[1], dtype=np.int64)]
        hit = np.zeros(cell.shape, dtype=bool)
        for target in parents[2:]:
            hit |= np.asarray(target) == cell
        p = np.where(hit, 1.0 - np.asarray(self.fnr)[selector], np.asarray(self.fpr)[selector])
        return (rng.random(p.shape) < p).astype(np.int64)

    def parameters(self) -> dict[str, Any]:
        return {"fpr": list(self.fpr), "fnr": list(self.fnr), "match": list(self.match)}


CPD_KINDS: dict[str, type[CPD]] = {
    cls.kind: cls
    for cls in (TabularCPD, StaticCPD, DeterministicCPD, SwitchCPD, TransitionCPD,
                BinarySensorCPD, OccupancySensorCPD, DistinctCellCPD, SwitchedSensorCPD)
}


def cpd_from_dict(data: Mapping[str, Any]) -> CPD:
    """Inverse of :meth:`CPD.to_dict`."""
    data = dict(data)
    kind = data.pop("kind", None)
    if kind == "radiation_sensor" and kind not in CPD_KINDS:
        from rocsafe_dbn.models.radiation import RadiationSensorCPD  # registers itself

        CPD_KINDS[kind] = RadiationSensorCPD
    if kind not in CPD_KINDS:
        raise ValueError(f"unknown CPD kind {kind!r}; allowed: {', '.join(sorted(CPD_KINDS))}")
    variable = data.pop("variable")
    parents = tuple(data.pop("parents", ()))
    if kind == "transition":
        matrix = _sparse().coo_array(
            (data["data"], (data["rows"], data["cols"])), shape=tuple(data["shape"])
        )
        return TransitionCPD(variable, parents, matrix=matrix.tocsr())
    if kind == "switch":
        data["maps"] = tuple(tuple(m) for m in data.get("maps", ()))
    if kind == "radiation_sensor":
        data["cells"] = np.asarray(data.get("cells", ()), dtype=float)
    cls = CPD_KINDS[kind]
    try:
        return cls(variable, parents, **data)
    except TypeError as error:
        raise ValueError(f"CPD of {variable!r} ({kind}): {error}") from None
