"""Import of a pgmpy ``DynamicBayesianNetwork`` with tabular CPDs as a declared 2-TBN.

The inverse of :func:`~rocsafe_dbn.models.pgmpy_export.to_pgmpy_dbn`. pgmpy has no notion of
controls or evidence, so the caller names them (``roles``); every other variable is hidden.

- A hidden variable takes its slice-0 CPD as B0 and its slice-1 CPD as B->; an evidence
  variable only its slice-1 CPD (the export's slice-0 placeholder is dropped); a control none
  (the export's uniform CPDs are dropped: controls are set, not modelled).
- A slice-1 parent ``(X, 0)`` becomes ``X[t-1]``; ``(X, 1)`` becomes ``X``.
- pgmpy copies every intra-slice edge into both slices; a parent along which a table is
  constant (to 1e-12) is dropped, so an exported model comes back with its own parents.
- Tables: pgmpy's ``values`` are ``(card, prod(parent cards))`` with the last parent varying
  fastest, a C-order reshape of our ``(card, *parent cards)``. State names are kept.
- Structured CPDs are restored from their tables where the table is exactly theirs (checked by
  rebuilding it, to 1e-12), so that an imported search model gets the filters, the fast path
  and the sampler of the original: a copy of the previous slice is a :class:`StaticCPD`, a
  matrix on the previous slice alone a :class:`TransitionCPD`, a table whose every column is
  one-hot a :class:`SwitchCPD` (a rule switched by the first parent) or else a
  :class:`DeterministicCPD`, and a two-state reading that is ``1 - fnr`` where a target is in
  the location's cell and ``fpr`` elsewhere a :class:`BinarySensorCPD`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rocsafe_dbn.models.cpds import (
    CPD,
    BinarySensorCPD,
    DeterministicCPD,
    StaticCPD,
    SwitchCPD,
    TabularCPD,
    TransitionCPD,
)
from rocsafe_dbn.models.network import Hypothesis, SearchLayout, TwoTBN
from rocsafe_dbn.models.variables import Role, Variable, previous

CONSTANT_TOLERANCE = 1e-12


def from_pgmpy_dbn(dbn: Any, roles: Mapping[str, Role | str] | None = None,
                   hypothesis: Hypothesis | None = None, layout: SearchLayout | None = None,
                   name: str = "pgmpy") -> TwoTBN:
    """A :class:`TwoTBN` from a pgmpy ``DynamicBayesianNetwork`` whose CPDs are all tabular.

    Parameters
    ----------
    dbn:
        The pgmpy network (nodes ``(name, 0)`` and ``(name, 1)``), with CPDs for both slices.
    roles:
        ``{name: Role}`` (or role values) for the control and evidence variables.
    hypothesis, layout, name:
        As for :class:`TwoTBN` (pgmpy holds none of them).
    """
    given = {n: Role(r) for n, r in (roles or {}).items()}
    order: list[str] = []
    for node in dbn.nodes():
        if node[0] not in order:
            order.append(node[0])
    for n in given:
        if n not in order:
            raise ValueError(f"roles name {n!r}, which is not a variable of the pgmpy network; "
                             f"variables: {order}")
    cpds = {}
    for cpd in dbn.get_cpds():
        if type(cpd).__name__ != "TabularCPD":
            raise ValueError(f"the CPD of {cpd.variable!r} is a {type(cpd).__name__}; only "
                             "tabular CPDs can be imported")
        cpds[tuple(cpd.variable)] = cpd
    states: dict[str, tuple[str, ...]] = {}
    for variable in order:
        source = cpds.get((variable, 1)) or cpds.get((variable, 0))
        if source is None:
            raise ValueError(f"the pgmpy network has no CPD of {variable!r}")
        names = source.state_names.get((variable, 1)) or source.state_names.get((variable, 0))
        states[variable] = tuple(str(s) for s in names)
    variables = tuple(Variable(v, states[v], given.get(v, Role.HIDDEN)) for v in order)
    initial: list[CPD] = []
    transition: list[CPD] = []
    for declared in variables:
        if declared.role is Role.CONTROL:
            continue
        for t, network in ((0, initial), (1, transition)):
            if t == 0 and declared.role is Role.EVIDENCE:
                continue
            cpd = cpds.get((declared.name, t))
            if cpd is None:
                raise ValueError(f"the pgmpy network has no CPD of {declared.name!r} in slice {t}")
            network.append(_convert(cpd, t, states))
    return TwoTBN(variables, tuple(initial), tuple(transition), hypothesis=hypothesis,
                  layout=layout, name=name)


def _convert(cpd: Any, t: int, states: Mapping[str, tuple[str, ...]]) -> CPD:
    node, *parents = [tuple(v) for v in cpd.variables]
    cards = [len(states[node[0]])] + [len(states[p[0]]) for p in parents]
    values = np.asarray(cpd.get_values(), dtype=float).reshape(cards)
    # Reorder each axis into our state order (pgmpy keeps its own per-CPD state names).
    for axis, member in enumerate((node, *parents)):
        names = [str(s) for s in cpd.state_names[member]]
        values = np.take(values, [names.index(s) for s in states[member[0]]], axis=axis)
    references = []
    for parent in parents:
        if t == 1 and parent[1] == 0:
            references.append(previous(parent[0]))
        else:
            references.append(parent[0])
    keep = []
    for axis in range(1, values.ndim):
        first = np.take(values, [0], axis=axis)
        if values.shape[axis] > 1 and np.abs(values - first).max() > CONSTANT_TOLERANCE:
            keep.append(axis)
    drop = tuple(a for a in range(1, values.ndim) if a not in keep)
    reduced = np.take(values, [0], axis=drop[0]) if drop else values
    for axis in drop[1:]:
        reduced = np.take(reduced, [0], axis=axis)
    reduced = reduced.reshape([values.shape[0]] + [values.shape[a] for a in keep])
    return restore(TabularCPD(node[0], tuple(references[a - 1] for a in keep), reduced))


def restore(cpd: TabularCPD) -> CPD:
    """The structured CPD whose table ``cpd`` is, if one fits exactly; else ``cpd`` itself."""
    values, name, parents = cpd.values, cpd.variable, cpd.parents
    cards = {name: values.shape[0], **dict(zip(parents, values.shape[1:]))}
    candidates: list[CPD] = []
    one_hot = bool(parents) and np.all(np.isclose(values.max(axis=0), 1.0, rtol=0,
                                                  atol=CONSTANT_TOLERANCE))
    if parents == (previous(name),):
        if one_hot and np.array_equal(np.argmax(values, axis=0), np.arange(values.shape[0])):
            candidates.append(StaticCPD(name, parents))
        elif not one_hot and values.shape[0] == values.shape[1]:
            candidates.append(TransitionCPD(name, parents, matrix=values))
    if one_hot:
        function = np.argmax(values, axis=0)
        switch = _switch(name, parents, function, values.shape[0])
        if switch is not None:
            candidates.append(switch)
        candidates.append(DeterministicCPD(name, parents, function=function))
    if values.shape[0] == 2 and len(parents) >= 2:
        sensor = _binary_sensor(name, parents, values)
        if sensor is not None:
            candidates.append(sensor)
    for candidate in candidates:
        try:
            candidate.validate(cards)
            table = np.asarray(candidate.table(cards), dtype=float)
        except ValueError:
            continue
        if table.shape == values.shape and np.abs(table - values).max() <= CONSTANT_TOLERANCE:
            return candidate
    return cpd


def _switch(name: str, parents: tuple[str, ...], function: np.ndarray, card: int) -> SwitchCPD | None:
    """``function`` (over the parents' states) as a rule switched by the first parent: per
    selector state, a constant or a (shared, per parent) map of one other parent."""
    sources: list[int] = []
    constants: list[int] = []
    maps: list[np.ndarray | None] = [None] * len(parents)
    for case in function:
        flat = np.asarray(case)
        if flat.size == 0 or (flat == flat.flat[0]).all():
            sources.append(-1)
            constants.append(int(flat.flat[0]) if flat.size else 0)
            continue
        found = None
        for j in range(1, len(parents)):
            first = np.moveaxis(flat, j - 1, 0).reshape(flat.shape[j - 1], -1)
            if (first == first[:, :1]).all():  # varies along parent j only
                mapping = first[:, 0]
                known = maps[j]
                if known is not None and not np.array_equal(known, mapping):
                    return None
                maps[j] = mapping
                found = j
                break
        if found is None:
            return None
        sources.append(found)
        constants.append(0)
    encoded: list[tuple[int, ...]] = []
    for given in maps:
        if given is None or (len(given) == card and np.array_equal(given, np.arange(card))):
            encoded.append(())
        else:
            encoded.append(tuple(int(v) for v in given))
    try:
        return SwitchCPD(name, parents, sources=tuple(sources), constants=tuple(constants),
                         maps=tuple(encoded))
    except ValueError:
        return None


def _binary_sensor(name: str, parents: tuple[str, ...], values: np.ndarray) -> BinarySensorCPD | None:
    """The binary detector whose table ``values`` (``(2, location, targets...)``) is, if any."""
    on = values[1]
    levels = np.unique(on)
    if len(levels) != 2 or len({*values.shape[2:]}) != 1:
        return None
    for hit, miss in ((levels[1], levels[0]), (levels[0], levels[1])):
        hits = np.isclose(on, hit, rtol=0, atol=CONSTANT_TOLERANCE)
        match = []
        for location in range(on.shape[0]):
            # The target-1 state that is a hit whatever the other targets: the location's cell.
            sure = hits[location].reshape(on.shape[1], -1).all(axis=1)
            if sure.sum() != 1:
                break
            match.append(int(np.argmax(sure)))
        else:
            try:
                return BinarySensorCPD(name, parents, fpr=_nice(float(miss)),
                                       fnr=_nice(1.0 - float(hit), complement=float(hit)),
                                       match=tuple(match))
            except ValueError:
                return None
    return None


def _nice(rate: float, complement: float | None = None) -> float:
    """The shortest decimal that gives the same table entry (``1 - fnr`` is stored, so
    ``0.15`` comes back as ``1 - 0.85 = 0.15000000000000002`` unless written back as ``0.15``)."""
    short = float(f"{rate:.15g}")
    if complement is None:
        return short if short == rate else rate
    return short if 1.0 - short == complement else rate
