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
from typing import Any, ClassVar

import numpy as np
import scipy.sparse

SUM_TOLERANCE = 1e-9


def _check_rate(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, (int, float, np.floating)) and 0.0 <= float(value) <= 1.0):
        raise ValueError(f"{owner}: {name} must be a probability in [0, 1], got {value!r}")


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
            raise ValueError(f"CPD of {self.variable!r}: probabilities must be >= 0, got {bad!r}")
        sums = values.sum(axis=0)
        worst = np.unravel_index(np.argmax(np.abs(sums - 1.0)), sums.shape)
        if abs(sums[worst] - 1.0) > SUM_TOLERANCE:
            raise ValueError(
                f"CPD of {self.variable!r}: the column for parent states {tuple(int(i) for i in worst)} "
                f"sums to {sums[worst]!r}, not 1 (tolerance {SUM_TOLERANCE})"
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

    matrix: scipy.sparse.csr_array = field(default_factory=lambda: scipy.sparse.csr_array((1, 1)))
    kind: ClassVar[str] = "transition"

    def __post_init__(self) -> None:
        from rocsafe_dbn.models.variables import previous

        if self.parents != (previous(self.variable),):
            raise ValueError(
                f"transition CPD of {self.variable!r} must have the single parent "
                f"{previous(self.variable)!r}, got {self.parents!r}"
            )
        matrix = scipy.sparse.csr_array(self.matrix, dtype=float)
        if matrix.shape[0] != matrix.shape[1]:
            raise ValueError(f"transition CPD of {self.variable!r}: matrix must be square, got {matrix.shape}")
        if matrix.nnz and (matrix.data.min() < 0 or not np.isfinite(matrix.data).all()):
            raise ValueError(f"transition CPD of {self.variable!r}: probabilities must be >= 0")
        sums = np.asarray(matrix.sum(axis=0)).ravel()
        worst = int(np.argmax(np.abs(sums - 1.0)))
        if abs(sums[worst] - 1.0) > SUM_TOLERANCE:
            raise ValueError(
                f"transition CPD of {self.variable!r}: column {worst} sums to {sums[worst]!r}, not 1"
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

    def parameters(self) -> dict[str, Any]:
        coo = self.matrix.tocoo()
        return {"shape": list(coo.shape), "rows": coo.row.tolist(), "cols": coo.col.tolist(),
                "data": coo.data.tolist()}


@dataclass(frozen=True, eq=False)
class BinarySensorCPD(CPD):
    """The binary detector of SPEC section 2, for one or several targets.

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

    def parameters(self) -> dict[str, Any]:
        return {"fpr": self.fpr, "fnr": self.fnr, "match": list(self.match)}


@dataclass(frozen=True, eq=False)
class OccupancySensorCPD(CPD):
    """The binary detector over an independent-cell occupancy map (SPEC section 7).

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

    def parameters(self) -> dict[str, Any]:
        return {"fpr": self.fpr, "fnr": self.fnr, "cells": list(self.cells)}


CPD_KINDS: dict[str, type[CPD]] = {
    cls.kind: cls
    for cls in (TabularCPD, StaticCPD, DeterministicCPD, SwitchCPD, TransitionCPD,
                BinarySensorCPD, OccupancySensorCPD)
}


def cpd_from_dict(data: Mapping[str, Any]) -> CPD:
    """Inverse of :meth:`CPD.to_dict`."""
    data = dict(data)
    kind = data.pop("kind", None)
    if kind not in CPD_KINDS:
        raise ValueError(f"unknown CPD kind {kind!r}; allowed: {', '.join(sorted(CPD_KINDS))}")
    variable = data.pop("variable")
    parents = tuple(data.pop("parents", ()))
    if kind == "transition":
        matrix = scipy.sparse.coo_array(
            (data["data"], (data["rows"], data["cols"])), shape=tuple(data["shape"])
        )
        return TransitionCPD(variable, parents, matrix=matrix.tocsr())
    if kind == "switch":
        data["maps"] = tuple(tuple(m) for m in data.get("maps", ()))
    cls = CPD_KINDS[kind]
    try:
        return cls(variable, parents, **data)
    except TypeError as error:
        raise ValueError(f"CPD of {variable!r} ({kind}): {error}") from None
