"""Export of a declared 2-TBN to pgmpy, as a 2-slice DBN or unrolled over ``T`` slices.

pgmpy is the reference in tests, never the engine: it is imported lazily, only here, and the
export builds dense tables, so it is for small models only (every table is sized before any is
built, and a model whose tables exceed ``max_entries`` is refused with the CPD named).

Conventions of :func:`to_pgmpy_dbn` (pgmpy's ``DynamicBayesianNetwork`` differs from our
:class:`~rocsafe_dbn.models.network.TwoTBN` in three ways, each handled explicitly):

* **One intra-slice graph.** pgmpy copies every intra-slice edge into both slices, whereas our
  B0 and B-> each have their own. The exported intra-slice edges are the union of both; a CPD
  that gains a parent this way is constant along it (the table is broadcast), so the
  distribution is unchanged. A union with a cycle cannot be exported (a clear error says so).
* **Every node needs a CPD in both slices.** Hidden variables take B0 in slice 0 and B-> in
  slice 1. Controls are set, not modelled: they get a uniform CPD in both slices (conditioning on
  them is then the same as setting them). Evidence variables have no CPD in B0 (slice-0 readings
  are never observed in our filters); in slice 0 they get their B-> CPD evaluated on the same-slice
  parents, with any previous-slice parent averaged out uniformly. That CPD is a placeholder that
  only makes the slice complete: it never touches a filtered quantity, since an unobserved leaf
  sums out.
* **Layout of tables.** Our dense tables have axis 0 the variable and axes ``1..`` the parents
  in order; pgmpy's ``TabularCPD`` wants ``values`` of shape ``(card, prod(parent cards))`` with
  the *last* evidence variable varying fastest, which is exactly a C-order reshape of our table
  with ``evidence`` in parent order. States keep our names (``state_names``).

Nodes of the DBN are pgmpy's ``(name, slice)`` pairs. :func:`unroll_to_bayesian_network` builds
the plain ``DiscreteBayesianNetwork`` over slices ``0..steps`` (nodes ``"X_0"``, ``"X_1"``, ...)
directly from our CPDs, the reference for exact inference in tests (pgmpy's ``DBNInference``
is not used: it mishandles several query slices and underflows on long sequences).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np

from rocsafe_dbn.models.cpds import CPD
from rocsafe_dbn.models.network import TwoTBN
from rocsafe_dbn.models.variables import Role, split_reference

MAX_ENTRIES = 5_000_000


@dataclass(frozen=True)
class _Table:
    """A dense CPD ready for pgmpy: ``values[x, p1, p2, ...]`` over ``parents`` (pgmpy nodes)."""

    node: Any
    parents: tuple[Any, ...]
    values: np.ndarray


def unrolled_name(name: str, t: int) -> str:
    """Node name of variable ``name`` in slice ``t`` of an unrolled network: ``"X_3"``."""
    return f"{name}_{t}"


def to_pgmpy_dbn(model: TwoTBN, max_entries: int = MAX_ENTRIES) -> Any:
    """The 2-TBN as a pgmpy ``DynamicBayesianNetwork`` with explicit slice-0 and slice-1 CPDs.

    See the module docstring for how B0, controls and slice-0 evidence are represented.
    ``check_model()`` passes on the result, and every node of both slices has a CPD.

    Raises
    ------
    ValueError
        If a table would exceed ``max_entries`` entries (the CPD and its size are named), or if
        the union of the intra-slice edges of B0 and B-> has a cycle.
    """
    cards = model.cardinalities
    intra = _union_intra_edges(model)
    _check_sizes(model, cards, max_entries, intra)
    tables = [*_slice0_tables(model, cards, intra), *_slice1_tables(model, cards, intra)]

    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DynamicBayesianNetwork
    from pgmpy.models.DynamicBayesianNetwork import DynamicNode

    dbn = DynamicBayesianNetwork()
    # pgmpy's add_node only adds slice 0 (slice 1 appears with edges); a variable without any
    # edge (a control nothing depends on, say) still needs its slice-1 node, added on the graph.
    for variable in model.variables:
        for t in (0, 1):
            super(DynamicBayesianNetwork, dbn).add_node(DynamicNode(variable.name, t))
    for parent, child in sorted(intra):
        dbn.add_edge((parent, 0), (child, 0))
    for cpd in model.transition:
        for reference in cpd.parents:
            name, lag = split_reference(reference)
            if lag == 1:
                dbn.add_edge((name, 0), (cpd.variable, 1))
    states = {v.name: list(v.states) for v in model.variables}
    dbn.add_cpds(*(_pgmpy_cpd(TabularCPD, t, cards, states, key=lambda node: node[0]) for t in tables))
    return dbn


def unroll_to_bayesian_network(
    model: TwoTBN,
    steps: int,
    initial_values: Mapping[str, int | str] | None = None,
    max_entries: int = MAX_ENTRIES,
) -> Any:
    """The model unrolled over slices ``0..steps`` as a pgmpy ``DiscreteBayesianNetwork``.

    Slice 0 holds the hidden variables with their B0 CPDs (B0 has no controls or evidence);
    slices ``1..steps`` hold every variable with its B-> CPD, controls with a uniform CPD. Node
    ``"X_t"`` is variable ``X`` in slice ``t``, with our state names.

    ``initial_values`` sets slice-0 variables to a state (index or name) by giving them a point
    mass. Only roots of B0 may be set this way, because for them setting and conditioning agree;
    to condition on another slice-0 variable, pass it as evidence to the inference instead.
    """
    if not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
    cards = model.cardinalities
    initial_values = dict(initial_values or {})
    point_masses: dict[str, int] = {}
    for name, state in initial_values.items():
        variable = model.variable(name)
        if variable.role is not Role.HIDDEN:
            raise ValueError(f"initial value of {name!r}: slice 0 holds hidden variables only")
        if model.initial_cpd(name).parents:
            raise ValueError(
                f"initial value of {name!r}: it has parents in B0 "
                f"({', '.join(model.initial_cpd(name).parents)}); only roots of B0 can be set, "
                "pass it as evidence on slice 0 to condition on it"
            )
        point_masses[name] = variable.state_index(state)
    for cpd in (*model.initial, *model.transition):
        size = _dense_size(cpd, cards)
        if size > max_entries:
            raise ValueError(_too_large(cpd, size, max_entries))
    controls = model.names(Role.CONTROL)
    for name in controls:
        if cards[name] > max_entries:
            raise ValueError(f"control {name!r} has {cards[name]} states, more than {max_entries}")

    tables: list[_Table] = []
    for cpd in model.initial:
        if cpd.variable in point_masses:
            values = np.eye(cards[cpd.variable])[point_masses[cpd.variable]]
            tables.append(_Table(unrolled_name(cpd.variable, 0), (), values))
        else:
            parents = tuple(unrolled_name(p, 0) for p in cpd.parents)
            tables.append(_Table(unrolled_name(cpd.variable, 0), parents, cpd.table(_cpd_cards(cpd, cards))))
    for t in range(1, steps + 1):
        for name in controls:
            tables.append(_Table(unrolled_name(name, t), (), np.full(cards[name], 1.0 / cards[name])))
        for cpd in model.transition:
            nodes = tuple(unrolled_name(split_reference(r)[0], t - split_reference(r)[1])
                          for r in cpd.parents)
            tables.append(_Table(unrolled_name(cpd.variable, t), nodes, cpd.table(_cpd_cards(cpd, cards))))

    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    network = DiscreteBayesianNetwork()
    network.add_nodes_from([t.node for t in tables])
    network.add_edges_from([(parent, t.node) for t in tables for parent in t.parents])
    states = {v.name: list(v.states) for v in model.variables}
    base = {unrolled_name(v.name, t): v.name for v in model.variables for t in range(steps + 1)}
    network.add_cpds(*(_pgmpy_cpd(TabularCPD, t, cards, states, key=base.__getitem__) for t in tables))
    return network


# ---- building the tables -------------------------------------------------------------------


def _cpd_cards(cpd: CPD, cards: Mapping[str, int]) -> dict[str, int]:
    """Cardinalities keyed the way ``CPD.table`` expects (the variable and its references)."""
    out = {cpd.variable: cards[cpd.variable]}
    for reference in cpd.parents:
        out[reference] = cards[split_reference(reference)[0]]
    return out


def _dense_size(cpd: CPD, cards: Mapping[str, int]) -> int:
    size = cards[cpd.variable]
    for reference in cpd.parents:
        size *= cards[split_reference(reference)[0]]
    return int(size)


def _too_large(cpd: CPD, size: int, max_entries: int) -> str:
    return (
        f"cannot export densely: the table of {cpd.variable!r} given "
        f"({', '.join(cpd.parents) or 'no parents'}) has {size:,} entries, more than "
        f"max_entries={max_entries:,}; pgmpy export is for small models"
    )


def _union_intra_edges(model: TwoTBN) -> set[tuple[str, str]]:
    """Same-slice edges of B0 and B-> together, checked acyclic (pgmpy has one intra graph)."""
    edges = set()
    for cpd in (*model.initial, *model.transition):
        for reference in cpd.parents:
            name, lag = split_reference(reference)
            if lag == 0:
                edges.add((name, cpd.variable))
    graph = nx.DiGraph(list(edges))
    try:
        cycle = nx.find_cycle(graph)
    except nx.NetworkXNoCycle:
        return edges
    raise ValueError(
        "cannot export to a pgmpy DynamicBayesianNetwork: pgmpy uses one intra-slice graph for "
        "both slices, and the union of the B0 and B-> intra-slice edges has the cycle "
        + " -> ".join(edge[0] for edge in cycle)
    )


def _intra_parents(name: str, intra: set[tuple[str, str]]) -> list[str]:
    return sorted(parent for parent, child in intra if child == name)


def _check_sizes(model: TwoTBN, cards: Mapping[str, int], max_entries: int,
                 intra: set[tuple[str, str]]) -> None:
    """Refuse before building anything if one dense table (ours or exported) is too large."""
    for cpd in (*model.initial, *model.transition):
        size = _dense_size(cpd, cards)
        if size > max_entries:
            raise ValueError(_too_large(cpd, size, max_entries))
    for variable in model.variables:
        extra = int(np.prod([cards[p] for p in _intra_parents(variable.name, intra)], dtype=float))
        lagged = 1
        if variable.role is not Role.CONTROL:
            lagged = int(np.prod([cards[split_reference(r)[0]]
                                  for r in model.transition_cpd(variable.name).parents
                                  if split_reference(r)[1] == 1], dtype=float))
        size = variable.cardinality * extra * lagged
        if size > max_entries:
            raise ValueError(
                f"cannot export densely: the exported slice-1 table of {variable.name!r} has "
                f"{size:,} entries, more than max_entries={max_entries:,}"
            )


def _embed(table: np.ndarray, own: tuple[Any, ...], target: tuple[Any, ...],
           cards: Mapping[Any, int]) -> np.ndarray:
    """``table`` over parents ``own`` re-expressed over parents ``target`` (a superset).

    The result is constant along parents in ``target`` but not in ``own``; axis order follows
    ``target``.
    """
    missing = [p for p in target if p not in own]
    expanded = table.reshape(table.shape + (1,) * len(missing))
    order = list(own) + missing
    axes = [0] + [1 + order.index(p) for p in target]
    moved = np.transpose(expanded, axes)
    return np.broadcast_to(moved, (table.shape[0], *(cards[p] for p in target))).copy()


def _slice0_tables(model: TwoTBN, cards: Mapping[str, int],
                   intra: set[tuple[str, str]]) -> list[_Table]:
    node_cards = {(name, t): card for name, card in cards.items() for t in (0, 1)}
    tables = []
    for variable in model.variables:
        name = variable.name
        target = tuple((p, 0) for p in _intra_parents(name, intra))
        node = (name, 0)
        if variable.role is Role.CONTROL:
            tables.append(_Table(node, (), np.full(cards[name], 1.0 / cards[name])))
            continue
        if variable.role is Role.HIDDEN:
            cpd = model.initial_cpd(name)
            own = tuple((p, 0) for p in cpd.parents)
            values = cpd.table(_cpd_cards(cpd, cards))
        else:
            # Slice-0 evidence is never observed: B-> on same-slice parents, lagged parents
            # averaged out uniformly (any choice would do; this one keeps columns stochastic).
            cpd = model.transition_cpd(name)
            values = cpd.table(_cpd_cards(cpd, cards))
            lagged_axes = tuple(1 + i for i, r in enumerate(cpd.parents) if split_reference(r)[1] == 1)
            values = values.mean(axis=lagged_axes) if lagged_axes else values
            own = tuple((p, 0) for p in cpd.parents if split_reference(p)[1] == 0)
        tables.append(_Table(node, target, _embed(values, own, target, node_cards)))
    return tables


def _slice1_tables(model: TwoTBN, cards: Mapping[str, int],
                   intra: set[tuple[str, str]]) -> list[_Table]:
    node_cards = {(name, t): card for name, card in cards.items() for t in (0, 1)}
    tables = []
    for variable in model.variables:
        name = variable.name
        node = (name, 1)
        if variable.role is Role.CONTROL:
            tables.append(_Table(node, (), np.full(cards[name], 1.0 / cards[name])))
            continue
        cpd = model.transition_cpd(name)
        own = tuple((split_reference(r)[0], 1 - split_reference(r)[1]) for r in cpd.parents)
        extra = tuple((p, 1) for p in _intra_parents(name, intra) if (p, 1) not in own)
        target = own + extra
        tables.append(_Table(node, target, _embed(cpd.table(_cpd_cards(cpd, cards)), own, target,
                                                  node_cards)))
    return tables


def _pgmpy_cpd(tabular_cpd: Any, table: _Table, cards: Mapping[str, int],
               states: Mapping[str, list[str]], key: Any) -> Any:
    """A pgmpy ``TabularCPD``: C-order reshape, so the last evidence variable varies fastest."""
    card = table.values.shape[0]
    evidence = list(table.parents)
    return tabular_cpd(
        table.node,
        card,
        table.values.reshape(card, -1),
        evidence=evidence or None,
        evidence_card=[cards[key(p)] for p in evidence] or None,
        state_names={node: list(states[key(node)]) for node in (table.node, *evidence)},
    )
