"""Maximum-likelihood and pseudo-count estimates of CPDs from (expected) family counts.

The *family counts* of a transition CPD are an array shaped like its dense table,
``counts[x, p1, p2, ...]`` = the (expected) number of slices ``t >= 1`` in which the variable
was ``x`` and its parents ``(p1, p2, ...)``. Complete data gives integer counts; the E step of
EM gives expected ones. Each CPD type is re-estimated keeping its structure:

- :class:`~rocsafe_dbn.models.TabularCPD`: ``(counts + c) / column sums`` per parent
  configuration; a configuration never seen (and ``c = 0``) keeps the model's column;
- :class:`~rocsafe_dbn.models.BinarySensorCPD`: ``fnr = (#0 readings where a target is in the
  sampled cell + c) / (#such slices + 2c)``, ``fpr = (#1 readings elsewhere + c) / (#such + 2c)``;
- :class:`~rocsafe_dbn.models.TransitionCPD` (a lazy random walk): one tied stay probability,
  ``stay = (#stays + c) / (#slices from a state that can move + 2c)``, over the states whose
  column has mass off the diagonal; where it moves is kept (the off-diagonal pattern).

``c`` is the pseudo-count of a symmetric Dirichlet (Beta) prior: ``c = 0`` is the MLE,
``c = 1`` Laplace smoothing. The toolkit's own code: the estimators are closed forms.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import scipy.sparse

from rocsafe_dbn.inference.lowering import LoweredModel
from rocsafe_dbn.learning.data import Trajectory
from rocsafe_dbn.models.cpds import CPD, BinarySensorCPD, TabularCPD, TransitionCPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import split_reference

LEARNABLE = (TabularCPD, BinarySensorCPD, TransitionCPD)

#: Largest family (dense table entries) whose counts are accumulated.
MAX_FAMILY_ENTRIES = 2**24


def family_cards(model: TwoTBN, cpd: CPD) -> dict[str, int]:
    cards = model.cardinalities
    out = {cpd.variable: cards[cpd.variable]}
    out.update({p: cards[split_reference(p)[0]] for p in cpd.parents})
    return out


def family_shape(model: TwoTBN, cpd: CPD) -> tuple[int, ...]:
    cards = model.cardinalities
    shape = (cards[cpd.variable], *(cards[split_reference(p)[0]] for p in cpd.parents))
    size = int(np.prod(shape, dtype=np.int64))
    if size > MAX_FAMILY_ENTRIES:
        raise ValueError(f"the family of {cpd.variable!r} has {size} configurations, more than "
                         f"{MAX_FAMILY_ENTRIES}: its counts are too large to accumulate")
    return shape


def learnable_cpds(model: TwoTBN, learn: Sequence[str]) -> list[CPD]:
    """The transition CPDs of ``learn``, checked: known names, learnable kinds."""
    if not learn:
        raise ValueError("name at least one variable whose CPD to learn")
    cpds: list[CPD] = []
    for name in learn:
        model.variable(name)  # names the model's variables when unknown
        try:
            cpd = model.transition_cpd(name)
        except KeyError:
            raise ValueError(f"{name!r} has no transition CPD (a control is set, not learned)") from None
        if not isinstance(cpd, LEARNABLE):
            raise ValueError(f"the CPD of {name!r} is a {cpd.kind} CPD; learnable kinds are "
                             f"{', '.join(c.kind for c in LEARNABLE)}")
        cpds.append(cpd)
    return cpds


def complete_counts(model: TwoTBN, cpd: CPD, trajectories: Sequence[Trajectory]) -> np.ndarray:
    """Family counts of ``cpd`` from fully observed trajectories (every family member given at
    a slice; slices where one is ``-1`` are skipped)."""
    counts = np.zeros(family_shape(model, cpd))
    for trajectory in trajectories:
        columns = []
        for reference in (cpd.variable, *cpd.parents):
            base, lag = split_reference(reference)
            if base not in trajectory.values:
                raise ValueError(f"complete data needs {base!r} (a parent of {cpd.variable!r}) in "
                                 "every trajectory; use EM when it is hidden")
            array = trajectory.values[base]
            columns.append(array[1 - lag: len(array) - lag])
        index = np.stack(columns)
        seen = (index >= 0).all(axis=0)
        np.add.at(counts, tuple(index[:, seen]), 1.0)
    return counts


def estimate(cpd: CPD, counts: np.ndarray, pseudo_count: float, cards: Mapping[str, int]) -> CPD:
    """The re-estimated CPD (same type, variable and parents) from family counts."""
    c = float(pseudo_count)
    if not c >= 0:
        raise ValueError(f"pseudo_count must be >= 0, got {pseudo_count!r}")
    if isinstance(cpd, TabularCPD):
        smoothed = counts + c
        totals = smoothed.sum(axis=0, keepdims=True)
        values = np.where(totals > 0, smoothed / np.where(totals > 0, totals, 1.0), cpd.values)
        return TabularCPD(cpd.variable, cpd.parents, values)
    if isinstance(cpd, BinarySensorCPD):
        hit = hit_mask(cpd, cards)
        hits, misses = counts[:, hit].sum(axis=1), counts[:, ~hit].sum(axis=1)  # by reading
        fnr = _ratio(hits[0] + c, hits.sum() + 2 * c, cpd.fnr)
        fpr = _ratio(misses[1] + c, misses.sum() + 2 * c, cpd.fpr)
        return BinarySensorCPD(cpd.variable, cpd.parents, fpr=fpr, fnr=fnr, match=cpd.match)
    if isinstance(cpd, TransitionCPD):
        return _estimate_walk(cpd, counts, c)
    raise ValueError(f"the CPD of {cpd.variable!r} is a {cpd.kind} CPD, which is not learnable")


def hit_mask(cpd: BinarySensorCPD, cards: Mapping[str, int]) -> np.ndarray:
    """Boolean ``(location, target_1, ...)``: some target is in the sampled cell."""
    card = cards[cpd.targets[0]]
    k = len(cpd.targets)
    match = np.asarray(cpd.match)
    grids = np.indices((len(match),) + (card,) * k, sparse=True)
    hit = np.zeros((len(match),) + (card,) * k, dtype=bool)
    for axis in grids[1:]:
        hit = hit | (axis == match[grids[0]])
    return hit


def _ratio(numerator: float, denominator: float, fallback: float) -> float:
    return float(numerator / denominator) if denominator > 0 else float(fallback)


def _estimate_walk(cpd: TransitionCPD, counts: np.ndarray, c: float) -> TransitionCPD:
    matrix = cpd.matrix.toarray()
    diagonal = np.diag(matrix).copy()
    movable = diagonal < 1.0 - 1e-12  # columns with somewhere else to go
    stays = float(np.trace(counts[np.ix_(movable, movable)]))
    total = float(counts[:, movable].sum())
    # Columns differ in their stay probability only if the model says so; the tied
    # estimate keeps that pattern's off-diagonal shape and replaces its stay mass.
    stay = _ratio(stays + c, total + 2 * c, float(diagonal[movable].mean()) if movable.any() else 1.0)
    off = matrix.copy()
    np.fill_diagonal(off, 0.0)
    mass = off.sum(axis=0)
    new = matrix.copy()
    columns = np.flatnonzero(movable)
    new[:, columns] = off[:, columns] / mass[columns] * (1.0 - stay)
    new[columns, columns] = stay
    return TransitionCPD(cpd.variable, cpd.parents, matrix=scipy.sparse.csr_array(new))


def with_known(model: TwoTBN, trajectory: Trajectory) -> Trajectory:
    """``trajectory`` with the known hidden variables (deterministic given the controls, such as
    the search model's ``AgentLoc``) filled in by propagating their rules."""
    compiled = LoweredModel(model)
    missing = [n for n in compiled.known if n not in trajectory.values]
    if not missing:
        return trajectory
    known = compiled.initial_known()
    columns = {n: [known[n]] for n in missing}
    for t in range(1, trajectory.steps + 1):
        known = compiled.advance_known(known, trajectory.controls(model, t))
        for n in missing:
            columns[n].append(known[n])
    return Trajectory({**trajectory.values, **{n: np.array(v) for n, v in columns.items()}})


def fit_complete(model: TwoTBN, trajectories: Sequence[Trajectory], learn: Sequence[str],
                 pseudo_count: float = 0.0) -> TwoTBN:
    """``model`` with the transition CPDs of ``learn`` estimated from complete data.

    Parameters
    ----------
    model:
        The declared model (its other CPDs are kept).
    trajectories:
        Fully observed sequences: every member of each learned CPD's family is given, except
        known variables (deterministic given the controls), which are filled in.
    learn:
        Variables whose transition CPD is estimated.
    pseudo_count:
        ``0`` for maximum likelihood, ``c > 0`` for a symmetric Dirichlet(``c + 1``) MAP estimate.
    """
    for trajectory in trajectories:
        trajectory.check(model)
    cpds = learnable_cpds(model, learn)
    counts = [np.zeros(family_shape(model, cpd)) for cpd in cpds]
    # One sequence at a time (the counts are integers, so their sum is exact in any order):
    # a TrajectoryTable is never held as trajectory objects.
    for trajectory in trajectories:
        trajectory = with_known(model, trajectory)
        for cpd, count in zip(cpds, counts, strict=True):
            count += complete_counts(model, cpd, [trajectory])
    for cpd, count in zip(cpds, counts, strict=True):
        model = model.with_cpd(estimate(cpd, count, pseudo_count, family_cards(model, cpd)))
    return model
