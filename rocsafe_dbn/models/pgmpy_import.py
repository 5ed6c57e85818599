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
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rocsafe_dbn.models.cpds import CPD, TabularCPD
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


def _convert(cpd: Any, t: int, states: Mapping[str, tuple[str, ...]]) -> TabularCPD:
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
    return TabularCPD(node[0], tuple(references[a - 1] for a in keep), reduced)
