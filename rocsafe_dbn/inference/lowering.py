"""Lower a declared 2-TBN to arrays: the only link from a model to inference (the model-to-inference seam).

(The word "compiled" is kept for the numba kernels of the simulator; this module was
``rocsafe_dbn.inference.compiled`` and its class ``CompiledModel``, which still work for one
release with a DeprecationWarning.)

With the controls observed, a hidden variable whose CPDs are deterministic in known
variables (``AgentLoc``, ``SearchStatus`` of the search model) is *known* at every step
and is propagated by evaluating its rule; only the remaining *tracked* hidden variables
carry a belief. Per step the lowered model yields

- the known values of the slice (:meth:`LoweredModel.advance_known`),
- a :class:`TransitionOperator` over the tracked variables, with static variables handled
  as a shared einsum index (no identity matrix) and single-variable sparse transitions
  applied as sparse products, and
- the likelihood of the evidence as an array broadcastable to the tracked joint.

So the search model on a 30 x 30 grid never builds an ``n^2`` or ``n^3`` table.
"""

from __future__ import annotations

import string
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rocsafe_dbn.models.cpds import (
    CPD,
    BinarySensorCPD,
    OccupancySensorCPD,
    StaticCPD,
    TabularCPD,
    TransitionCPD,
)
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role, split_reference

if TYPE_CHECKING:
    import scipy.sparse

_LETTERS = string.ascii_letters

#: Most floats the exact filter's joints may hold (tracked states x runs): 256 MiB.
MAX_EXACT_ENTRIES = 2**25


def check_exact_size(lowered: LoweredModel, runs: int = 1) -> None:
    """Refuse a tracked joint too large for exact filtering, naming its size."""
    states = int(np.prod(lowered.shape, dtype=np.int64))
    if states * runs > MAX_EXACT_ENTRIES:
        raise ValueError(
            f"model {lowered.model.name!r}: the exact joint over {list(lowered.tracked)} has "
            f"{states} states{f' x {runs} runs' if runs > 1 else ''}, more than "
            f"{MAX_EXACT_ENTRIES} floats: too large for exact filtering; use the particle filter "
            "(ParticleFilter / BatchParticleFilter, or [model] filter = \"particle\" in a simulation)")


def apply_along_axis(matrix: scipy.sparse.csr_array, array: np.ndarray, axis: int) -> np.ndarray:
    """``result[..., i, ...] = sum_j matrix[i, j] * array[..., j, ...]`` along ``axis``."""
    moved = np.moveaxis(array, axis, 0)
    flat = moved.reshape(moved.shape[0], -1)
    return np.moveaxis((matrix @ flat).reshape(moved.shape), 0, axis)


@dataclass(frozen=True)
class TransitionOperator:
    """``P(X_t | X_{t-1}, known)`` over the tracked variables, applied without a dense matrix.

    ``forward(b)[x_t] = sum_{x_{t-1}} P(x_t | x_{t-1}) b(x_{t-1})`` and
    ``backward(m)[x_{t-1}] = sum_{x_t} P(x_t | x_{t-1}) m(x_t)``; axes in tracked order.
    """

    forward_spec: str
    backward_spec: str
    factors: tuple[np.ndarray, ...]
    sparse: tuple[tuple[int, scipy.sparse.csr_array], ...]

    def forward(self, belief: np.ndarray) -> np.ndarray:
        for axis, matrix in self.sparse:
            belief = apply_along_axis(matrix, belief, axis)
        if self.factors:
            belief = np.einsum(self.forward_spec, belief, *self.factors, optimize=True)
        return belief

    def forward_batch(self, beliefs: np.ndarray) -> np.ndarray:
        """:meth:`forward` of many beliefs at once: axis 0 indexes them, ``(R, *shape)``."""
        for axis, matrix in self.sparse:
            beliefs = apply_along_axis(matrix, beliefs, axis + 1)
        if self.factors:
            inputs, output = self.forward_spec.split("->")
            first, *rest = inputs.split(",")
            spec = ",".join(["..." + first, *rest]) + "->..." + output
            beliefs = np.einsum(spec, beliefs, *self.factors, optimize=True)
        return beliefs

    def backward(self, message: np.ndarray) -> np.ndarray:
        if self.factors:
            message = np.einsum(self.backward_spec, message, *self.factors, optimize=True)
        for axis, matrix in self.sparse:
            message = apply_along_axis(matrix.T.tocsr(), message, axis)
        return message


class LoweredModel:
    """A :class:`TwoTBN` lowered to arrays for filtering with observed controls.

    Parameters
    ----------
    model:
        The declared model.
    initial:
        Optional slice-0 states ``{name: state}`` that override B0 (e.g. the agent's start);
        a variable given here is known.
    """

    def __init__(self, model: TwoTBN, initial: Mapping[str, int | str] | None = None) -> None:
        self.model = model
        self.cards = model.cardinalities
        by_name = model.by_name
        initial = dict(initial or {})
        for name in initial:
            if by_name.get(name) is None or by_name[name].role is not Role.HIDDEN:
                raise ValueError(f"initial state given for {name!r}, which is not a hidden variable")
        self.initial_overrides = {n: by_name[n].state_index(s) for n, s in initial.items()}
        self.controls = model.names(Role.CONTROL)
        self.evidence = model.names(Role.EVIDENCE)
        self.known = self._find_known()
        self.tracked = tuple(n for n in model.names(Role.HIDDEN) if n not in self.known)
        self._fixed = set(self.known) | set(self.controls)
        self.shape = tuple(self.cards[n] for n in self.tracked)
        self._axis = {n: i for i, n in enumerate(self.tracked)}
        self._transition_order = [n for n in model.slice_order("transition") if n in self.known]
        self._dense_tables: dict[int, np.ndarray] = {}  # by id() of the CPD
        self._operator_cache: dict[tuple, TransitionOperator] = {}
        self._static_letters = self._plan_letters()

    # ---- structure ----------------------------------------------------------------------

    def _find_known(self) -> tuple[str, ...]:
        """Hidden variables determined by the controls at every step.

        The greatest set whose members have a deterministic transition CPD with parents
        among controls and members (either slice), and a slice-0 state fixed by B0 (a point
        mass, an override, or a deterministic rule of members); by induction over time
        their states are then known exactly.
        """
        model = self.model
        candidates = set(model.names(Role.HIDDEN))
        changed = True
        while changed:
            changed = False
            for name in sorted(candidates):
                cpd = model.transition_cpd(name)
                first = model.initial_cpd(name)
                allowed = candidates | set(self.controls)
                fixed_at_start = (
                    name in self.initial_overrides
                    or (isinstance(first, TabularCPD) and first.point_mass is not None)
                    or (first.deterministic and all(p in candidates for p in first.parents))
                )
                if not (cpd.deterministic and fixed_at_start
                        and all(split_reference(p)[0] in allowed for p in cpd.parents)):
                    candidates.discard(name)
                    changed = True
        return tuple(n for n in model.names(Role.HIDDEN) if n in candidates)

    def _plan_letters(self) -> dict[str, tuple[str, str]]:
        """Einsum letters ``(previous, now)`` per tracked variable; equal for static ones."""
        if 2 * len(self.tracked) > len(_LETTERS):
            raise ValueError(f"too many tracked variables ({len(self.tracked)}) for exact filtering")
        letters: dict[str, tuple[str, str]] = {}
        for i, name in enumerate(self.tracked):
            cpd = self.model.transition_cpd(name)
            prev, now = _LETTERS[2 * i], _LETTERS[2 * i + 1]
            letters[name] = (prev, prev) if isinstance(cpd, StaticCPD) else (prev, now)
        return letters

    def _referenced_elsewhere(self, name: str) -> bool:
        for cpd in self.model.transition:
            if cpd.variable == name or cpd.variable not in self.tracked:
                continue
            if any(split_reference(p)[0] == name for p in cpd.parents):
                return True
        return False

    # ---- slice 0 ------------------------------------------------------------------------

    def initial_known(self) -> dict[str, int]:
        """States of the known hidden variables in slice 0."""
        values: dict[str, int] = {}
        for name in self.model.slice_order("initial"):
            if name not in self.known:
                continue
            if name in self.initial_overrides:
                values[name] = self.initial_overrides[name]
                continue
            cpd = self.model.initial_cpd(name)
            if isinstance(cpd, TabularCPD) and cpd.point_mass is not None:
                values[name] = cpd.point_mass
            else:
                values[name] = cpd.evaluate([values[p] for p in cpd.parents])
        return values

    def prior(self) -> np.ndarray:
        """``P(X_0)`` over the tracked variables (shape :attr:`shape`), normalised."""
        known = self.initial_known()
        operands: list = []
        for name in self.tracked:
            if name in self.initial_overrides:
                operands += [np.eye(self.cards[name])[self.initial_overrides[name]], [self._axis[name]]]
                continue
            cpd = self.model.initial_cpd(name)
            factor, axes = self._restrict(cpd, {p: known[p] for p in cpd.parents if p in known},
                                          lag_of=lambda p: 0)
            operands += [factor, [self._axis[a] for a in axes]]
        if not self.tracked:
            return np.ones(())
        joint = np.einsum(*operands, list(range(len(self.tracked))), optimize=True)
        total = joint.sum()
        if not total > 0:
            raise ValueError("the initial network gives the tracked variables zero total probability")
        return joint / total

    # ---- one step -----------------------------------------------------------------------

    def controls_index(self, controls: Mapping[str, int | str]) -> dict[str, int]:
        by_name = self.model.by_name
        unknown = set(controls) - set(self.controls)
        if unknown:
            raise ValueError(f"{sorted(unknown)} are not control variables; controls: {list(self.controls)}")
        missing = set(self.controls) - set(controls)
        if missing:
            raise ValueError(f"no value given for the control variable(s) {sorted(missing)}")
        return {n: by_name[n].state_index(s) for n, s in controls.items()}

    def evidence_index(self, evidence: Mapping[str, int | str]) -> dict[str, int]:
        by_name = self.model.by_name
        unknown = set(evidence) - set(self.evidence)
        if unknown:
            raise ValueError(f"{sorted(unknown)} are not evidence variables; evidence: {list(self.evidence)}")
        return {n: by_name[n].state_index(s) for n, s in evidence.items()}

    def advance_known(self, previous_known: Mapping[str, int], controls: Mapping[str, int]) -> dict[str, int]:
        """States of the known variables of slice ``t`` from slice ``t-1`` and the controls."""
        now: dict[str, int] = dict(controls)
        for name in self._transition_order:
            cpd = self.model.transition_cpd(name)
            states = []
            for parent in cpd.parents:
                base, lag = split_reference(parent)
                states.append(previous_known[base] if lag else now[base])
            now[name] = cpd.evaluate(states)
        return now

    def transition(self, previous_known: Mapping[str, int], now_known: Mapping[str, int]) -> TransitionOperator:
        """The transition operator of one step, given the known values of both slices."""
        key_parts = []
        for name in self.tracked:
            for parent in self.model.transition_cpd(name).parents:
                base, lag = split_reference(parent)
                if base in self._fixed:
                    key_parts.append((previous_known if lag else now_known)[base])
        key = tuple(key_parts)
        cached = self._operator_cache.get(key)
        if cached is not None:
            return cached
        operator = self._build_transition(previous_known, now_known)
        if len(self._operator_cache) < 4096:
            self._operator_cache[key] = operator
        return operator

    def _build_transition(self, previous_known: Mapping[str, int], now_known: Mapping[str, int]) -> TransitionOperator:
        letters = dict(self._static_letters)
        factors: list[np.ndarray] = []
        factor_specs: list[str] = []
        sparse: list[tuple[int, scipy.sparse.csr_array]] = []
        for name in self.tracked:
            cpd = self.model.transition_cpd(name)
            if isinstance(cpd, StaticCPD):
                continue
            if isinstance(cpd, TransitionCPD) and not self._referenced_elsewhere(name):
                sparse.append((self._axis[name], cpd.matrix))
                letters[name] = (letters[name][0], letters[name][0])
                continue
            fixed = {}
            for parent in cpd.parents:
                base, lag = split_reference(parent)
                if base in self._fixed:
                    fixed[parent] = (previous_known if lag else now_known)[base]
            factor, axes_refs = self._restrict(cpd, fixed, lag_of=lambda p: split_reference(p)[1])
            spec = ""
            for ref in axes_refs:
                base, lag = split_reference(ref) if ref != name else (name, 0)
                spec += letters[base][0] if lag else letters[base][1]
            factors.append(factor)
            factor_specs.append(spec)
        before = "".join(letters[n][0] for n in self.tracked)
        after = "".join(letters[n][1] for n in self.tracked)
        for name in self.tracked:
            # A previous-slice variable that no factor reads: backward needs its axis anyway
            # (the message is constant along it); a ones factor supplies it.
            letter = letters[name][0]
            if factors and letter not in after and not any(letter in spec for spec in factor_specs):
                factors.append(np.ones(self.cards[name]))
                factor_specs.append(letter)
        forward_spec = ",".join([before, *factor_specs]) + "->" + after
        backward_spec = ",".join([after, *factor_specs]) + "->" + before
        return TransitionOperator(forward_spec, backward_spec, tuple(factors), tuple(sparse))

    def _restrict(self, cpd: CPD, fixed: Mapping[str, int], lag_of) -> tuple[np.ndarray, list[str]]:
        """The CPD's dense table with the ``fixed`` parents indexed out.

        Returns the factor and the references of its remaining axes (the variable first).
        """
        table = self._dense_tables.get(id(cpd))
        if table is None:
            cards = {cpd.variable: self.cards[cpd.variable]}
            cards.update({p: self.cards[split_reference(p)[0]] for p in cpd.parents})
            table = cpd.table(cards)
            self._dense_tables[id(cpd)] = table
        index: list = [slice(None)]
        axes = [cpd.variable]
        for parent in cpd.parents:
            if parent in fixed:
                index.append(fixed[parent])
            else:
                index.append(slice(None))
                axes.append(parent)
        return table[tuple(index)], axes

    def likelihood(self, now_known: Mapping[str, int], evidence: Mapping[str, int]) -> np.ndarray | None:
        """``P(e_t | X_t, known)`` broadcastable to :attr:`shape`, or None without evidence."""
        result: np.ndarray | None = None
        for name, value in evidence.items():
            factor = self._evidence_factor(self.model.transition_cpd(name), value, now_known)
            result = factor if result is None else result * factor
        return result

    def _evidence_factor(self, cpd: CPD, value: int, known: Mapping[str, int]) -> np.ndarray:
        ndim = len(self.tracked)
        if isinstance(cpd, BinarySensorCPD) and cpd.location in known and all(
            t in self._axis for t in cpd.targets
        ):
            card = self.cards[cpd.targets[0]]
            factor = cpd.likelihood(value, known[cpd.location], card)
            return self._place(factor, list(cpd.targets), ndim)
        if isinstance(cpd, OccupancySensorCPD) and cpd.location in known:
            occupied = cpd.parents[1 + cpd.cells[known[cpd.location]]]
            hit, miss = cpd.rates(value)
            if occupied in self._axis:
                return self._place(np.array([miss, hit]), [occupied], ndim)
            return np.full((1,) * ndim, hit if known[occupied] == 1 else miss)
        fixed = {p: known[p] for p in cpd.parents if p in known}
        factor, axes = self._restrict(cpd, fixed, lag_of=lambda p: 0)
        return self._place(factor[value], axes[1:], ndim)

    def _place(self, factor: np.ndarray, names: list[str], ndim: int) -> np.ndarray:
        """Reorder and reshape ``factor`` (axes ``names``) to broadcast over the tracked joint."""
        axes = [self._axis[n] for n in names]
        order = np.argsort(axes)
        factor = np.transpose(factor, order)
        shape = [1] * ndim
        for axis in sorted(axes):
            shape[axis] = self.shape[axis]
        return factor.reshape(shape)

    # ---- hypothesis ---------------------------------------------------------------------

    def absent_mask(self) -> np.ndarray:
        """Boolean mask over the tracked joint of the states where no target is present."""
        hypothesis = self.model.hypothesis
        if hypothesis is None:
            raise ValueError(f"model {self.model.name!r} declares no hypothesis (target present/absent)")
        mask = np.ones(self.shape, dtype=bool)
        for name in hypothesis.variables:
            if name not in self._axis:
                raise ValueError(f"hypothesis variable {name!r} is known, not inferred")
            axis_mask = np.arange(self.cards[name]) == hypothesis.absent
            shape = [1] * len(self.shape)
            shape[self._axis[name]] = self.cards[name]
            mask = mask & axis_mask.reshape(shape)
        return mask

    def axis(self, name: str) -> int:
        try:
            return self._axis[name]
        except KeyError:
            raise ValueError(f"{name!r} is not a tracked hidden variable; tracked: {list(self.tracked)}") from None
