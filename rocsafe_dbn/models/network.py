"""A declared discrete 2-time-slice DBN: variables, the initial network B0 and the transition B->.

The model holds structure and parameters as immutable data; inference compiles it to arrays
(:mod:`rocsafe_dbn.inference`). Changing a parameter (say a sensor rate) is
:meth:`TwoTBN.with_cpd`, which swaps one CPD and re-validates; the graph is not rebuilt.
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn._atomic import atomic_write_text
from rocsafe_dbn.models.cpds import CPD, cpd_from_dict
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.variables import Role, Variable, split_reference

FORMAT_VERSION = 1
MODEL_FORMAT = "rocsafe-dbn/2tbn"


class DeclarationError(ValueError):
    """A bad value of a declared model, with the JSON path of the value in a model file.

    ``path`` is relative to the file's top level (``"transition[3]"``, ``"layout.cells"``);
    ``str(error)`` is the message without it, as a model built in code reports it.
    """

    def __init__(self, path: str, message: str) -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class Hypothesis:
    """What "target present" means: H0 is every ``variables`` in state ``absent``."""

    variables: tuple[str, ...]
    absent: int


@dataclass(frozen=True)
class SearchLayout:
    """How a search model's agents map onto its variables (one entry per agent).

    ``actions[j]``, ``locations[j]`` and ``readings[j]`` are agent ``j``'s control, location and
    reading variables; action state ``i`` (for ``i < n``) is ``move_cell_i``, and location state
    ``i`` is cell ``i`` of ``grid``.
    """

    grid: Grid = field(compare=False)
    actions: tuple[str, ...]
    locations: tuple[str, ...]
    readings: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class TwoTBN:
    """A discrete 2-TBN.

    Parameters
    ----------
    variables:
        Every variable, once. Hidden variables have a CPD in both networks, evidence
        variables only in ``transition``; controls have none (they are set, not modelled).
    initial:
        B0: one CPD per hidden variable of slice 0; parents are hidden slice-0 variables.
    transition:
        B->: one CPD per hidden and evidence variable of slice ``t``; parents are any
        non-evidence variable of slice ``t`` or hidden variables of slice ``t-1`` (``"X[t-1]"``).
    hypothesis:
        Optional meaning of "target present" for the SPRT.
    layout:
        Optional agent layout of a search model (used by ``update(cell, reading)``).
    """

    variables: tuple[Variable, ...]
    initial: tuple[CPD, ...]
    transition: tuple[CPD, ...]
    hypothesis: Hypothesis | None = None
    layout: SearchLayout | None = None
    name: str = "model"

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        object.__setattr__(self, "initial", tuple(self.initial))
        object.__setattr__(self, "transition", tuple(self.transition))
        self._validate()

    # ---- lookup -------------------------------------------------------------------------

    @property
    def by_name(self) -> dict[str, Variable]:
        return {v.name: v for v in self.variables}

    def variable(self, name: str) -> Variable:
        try:
            return self.by_name[name]
        except KeyError:
            raise ValueError(
                f"no variable {name!r} in model {self.name!r}; variables: "
                + ", ".join(v.name for v in self.variables)
            ) from None

    @property
    def cardinalities(self) -> dict[str, int]:
        return {v.name: v.cardinality for v in self.variables}

    def names(self, role: Role) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables if v.role is role)

    def initial_cpd(self, name: str) -> CPD:
        return {c.variable: c for c in self.initial}[name]

    def transition_cpd(self, name: str) -> CPD:
        return {c.variable: c for c in self.transition}[name]

    def slice_order(self, network: str) -> list[str]:
        """Variables with a CPD in ``network`` (``"initial"`` or ``"transition"``), parents first."""
        cpds = self.initial if network == "initial" else self.transition
        order = _parents_first(cpds)
        if len(order) != len(cpds):
            raise ValueError(f"the {network} network has a cycle through {self._find_cycle(cpds)}")
        return order

    def with_cpd(self, cpd: CPD, network: str = "transition") -> TwoTBN:
        """A copy with ``cpd`` replacing the CPD of the same variable in ``network``."""
        if network not in ("initial", "transition"):
            raise ValueError(f"network must be 'initial' or 'transition', got {network!r}")
        cpds = self.initial if network == "initial" else self.transition
        if cpd.variable not in {c.variable for c in cpds}:
            raise ValueError(f"{network} network has no CPD of {cpd.variable!r} to replace")
        new = tuple(cpd if c.variable == cpd.variable else c for c in cpds)
        return replace(self, initial=new) if network == "initial" else replace(self, transition=new)

    # ---- validation ---------------------------------------------------------------------

    def _validate(self) -> None:
        """Check the declaration; a bad value raises a :class:`DeclarationError` whose ``path``
        names it as a model file's JSON path (``transition[3]``, ``layout.cells``)."""
        names = [v.name for v in self.variables]
        duplicated = {n for n in names if names.count(n) > 1}
        if duplicated:
            second = next(i for i, n in enumerate(names) if n in duplicated and n in names[:i])
            raise DeclarationError(f"variables[{second}].name", f"model {self.name!r}: variables "
                                   f"declared twice: {sorted(duplicated)}")
        by_name = self.by_name
        hidden = set(self.names(Role.HIDDEN))
        evidence = set(self.names(Role.EVIDENCE))
        for network, cpds, needs in (
            ("initial", self.initial, hidden),
            ("transition", self.transition, hidden | evidence),
        ):
            declared = [c.variable for c in cpds]
            for i, name in enumerate(declared):
                where = f"{network}[{i}].variable"
                if name not in by_name:
                    raise DeclarationError(where, f"{network} network: CPD of unknown variable {name!r}")
                if name in declared[:i]:
                    raise DeclarationError(where, f"{network} network: two CPDs of {name!r}")
                if name not in needs:
                    raise DeclarationError(
                        where, f"{network} network: {name!r} is a {by_name[name].role.value} "
                               f"variable and takes no CPD there"
                    )
            missing = needs - set(declared)
            if missing:
                raise DeclarationError(network, f"{network} network: no CPD for {sorted(missing)}")
            for i, cpd in enumerate(cpds):
                try:
                    self._validate_parents(network, cpd, by_name, hidden, evidence)
                except DeclarationError:
                    raise
                except ValueError as error:
                    raise DeclarationError(f"{network}[{i}]", str(error)) from None
            cycle = self._find_cycle(cpds)
            if cycle:
                raise DeclarationError(
                    network, f"{network} network has a cycle within the slice: {' -> '.join(cycle)}")
        if self.hypothesis is not None:
            for i, name in enumerate(self.hypothesis.variables):
                if name not in hidden:
                    raise DeclarationError(f"hypothesis.variables[{i}]",
                                           f"hypothesis variable {name!r} is not a hidden variable")
                if not 0 <= self.hypothesis.absent < by_name[name].cardinality:
                    raise DeclarationError("hypothesis.absent", f"hypothesis: absent state "
                                           f"{self.hypothesis.absent} out of range")
        if self.layout is not None:
            self._validate_layout(self.layout, by_name)

    @staticmethod
    def _validate_layout(layout: SearchLayout, by_name: Mapping[str, Variable]) -> None:
        """The layout against the variables: agent ``j`` is ``(actions[j], locations[j],
        readings[j])``, a location has one state per cell, an action one ``move_cell_i`` per cell
        first, a reading is evidence."""
        n = layout.grid.n_cells
        counts = {key: len(getattr(layout, key)) for key in ("actions", "locations", "readings")}
        if len(set(counts.values())) != 1:
            raise DeclarationError("layout", "the layout's actions, locations and readings give "
                                   f"one variable per agent each, got {counts}")
        for key, role in (("actions", Role.CONTROL), ("locations", Role.HIDDEN),
                          ("readings", Role.EVIDENCE)):
            for j, name in enumerate(getattr(layout, key)):
                variable = by_name.get(name)
                where = f"layout.{key}[{j}]"
                if variable is None:
                    raise DeclarationError(where, f"the layout's {key} name {name!r}, which is not "
                                           "a variable of the model")
                if variable.role is not role:
                    raise DeclarationError(where, f"the layout's {key} name {name!r}, a "
                                           f"{variable.role.value} variable; they must be "
                                           f"{role.value}")
                if key == "locations" and variable.cardinality != n:
                    raise DeclarationError(
                        "layout.cells", f"{n} cells in the layout, but the location variable {name!r} "
                                        f"has {variable.cardinality} states (one per cell)")
                if key == "actions" and variable.cardinality < n:
                    raise DeclarationError(
                        "layout.cells", f"{n} cells in the layout, but the action variable {name!r} has "
                                        f"{variable.cardinality} states (a move_cell_i per cell)")

    @staticmethod
    def _validate_parents(network: str, cpd: CPD, by_name: Mapping[str, Variable],
                          hidden: set[str], evidence: set[str]) -> None:
        cards = {cpd.variable: by_name[cpd.variable].cardinality}
        for parent in cpd.parents:
            name, lag = split_reference(parent)
            if name not in by_name:
                raise ValueError(f"{network} CPD of {cpd.variable!r}: parent {parent!r} does not exist")
            if name in evidence:
                raise ValueError(
                    f"{network} CPD of {cpd.variable!r}: parent {parent!r} is evidence; evidence "
                    "variables are leaves"
                )
            if network == "initial" and (lag == 1 or name not in hidden):
                raise ValueError(
                    f"initial CPD of {cpd.variable!r}: parent {parent!r} must be a hidden variable "
                    "of slice 0"
                )
            if lag == 1 and cpd.variable in evidence:
                raise ValueError(
                    f"transition CPD of evidence {cpd.variable!r}: parent {parent!r} is in the "
                    "previous slice; a reading depends on its own slice only"
                )
            if lag == 1 and name not in hidden:
                raise ValueError(
                    f"transition CPD of {cpd.variable!r}: previous-slice parent {parent!r} must be hidden"
                )
            cards[parent] = by_name[name].cardinality
        cpd.validate(cards)

    @staticmethod
    def _find_cycle(cpds: tuple[CPD, ...]) -> list[str]:
        if len(_parents_first(cpds)) == len(cpds):
            return []
        import networkx as nx  # only to name the cycle, on the error path

        graph = nx.DiGraph()
        for cpd in cpds:
            graph.add_node(cpd.variable)
            for parent in cpd.parents:
                name, lag = split_reference(parent)
                if lag == 0:
                    graph.add_edge(name, cpd.variable)
        try:
            return [edge[0] for edge in nx.find_cycle(graph)]
        except nx.NetworkXNoCycle:
            return []

    # ---- files --------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "format": MODEL_FORMAT,
            "version": FORMAT_VERSION,
            "name": self.name,
            "variables": [
                {"name": v.name, "role": v.role.value, "states": list(v.states)} for v in self.variables
            ],
            "initial": [c.to_dict() for c in self.initial],
            "transition": [c.to_dict() for c in self.transition],
        }
        if self.hypothesis is not None:
            data["hypothesis"] = {"variables": list(self.hypothesis.variables),
                                  "absent": self.hypothesis.absent}
        if self.layout is not None:
            data["layout"] = {
                "cells": self.layout.grid.coordinates.astype(int).tolist(),
                "actions": list(self.layout.actions),
                "locations": list(self.layout.locations),
                "readings": list(self.layout.readings),
            }
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, world: bool = False) -> TwoTBN:
        """The model of a file's JSON object (the inverse of :meth:`to_dict`).

        Parameters
        ----------
        data:
            The parsed JSON.
        world:
            ``False`` (an agent's model): every binary detector needs rates an agent can search
            with, ``0 < fpr, fnr < 1`` and ``fpr + fnr < 1``, as the configuration's ``[model]``
            keys. ``True`` (a simulated world, the truth): any probabilities.

        Raises
        ------
        ValueError
            Naming the JSON path of the first bad value (``variables[2].states``,
            ``transition[3].values``, ``layout.cells``) and what is allowed.
        """
        # pydantic (the file's schema) is imported only when a file is read.
        from rocsafe_dbn.models.file_format import (
            check_agent_rates,
            check_numbers,
            parse_model_file,
        )

        if not isinstance(data, Mapping) or data.get("format") != MODEL_FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else None
            if isinstance(data, Mapping):
                raise ValueError(f"not a rocsafe-dbn model file (format {got!r})")
            parse_model_file(data)  # names what the top level is
        if data.get("version") != FORMAT_VERSION:
            raise ValueError(f"model file version {data.get('version')!r}; this toolkit reads {FORMAT_VERSION}")
        shape = parse_model_file(data)
        roles = {r.value: r for r in Role}
        variables = []
        for i, v in enumerate(shape.variables):
            try:
                variables.append(Variable(v.name, tuple(v.states), roles[v.role]))
            except ValueError as error:
                raise ValueError(f"variables[{i}]: {error}") from None
        cpds: dict[str, list[CPD]] = {"initial": [], "transition": []}
        for network in cpds:
            for i, (entry, raw) in enumerate(zip(getattr(shape, network), data[network])):
                where = f"{network}[{i}]"
                parameters = {k: v for k, v in raw.items() if k not in ("kind", "variable", "parents")}
                for key, value in parameters.items():
                    if not (entry.kind == "radiation_sensor" and key == "sensor"):
                        check_numbers(value, f"{where}.{key}")
                if not world and network == "transition":
                    check_agent_rates(entry.kind, parameters, where)
                try:
                    cpds[network].append(cpd_from_dict(raw))
                except (ValueError, TypeError, KeyError, IndexError) as error:
                    raise ValueError(f"{where}: {error}") from None
        hypothesis = None
        if shape.hypothesis is not None:
            hypothesis = Hypothesis(tuple(shape.hypothesis.variables), shape.hypothesis.absent)
        layout = None
        if shape.layout is not None:
            lay = shape.layout
            try:
                grid = Grid.from_cells([(row, col) for row, col in lay.cells])
            except ValueError as error:
                raise ValueError(f"layout.cells: {error}") from None
            layout = SearchLayout(grid=grid, actions=tuple(lay.actions),
                                  locations=tuple(lay.locations), readings=tuple(lay.readings))
        try:
            return cls(
                variables=tuple(variables),
                initial=tuple(cpds["initial"]),
                transition=tuple(cpds["transition"]),
                hypothesis=hypothesis,
                layout=layout,
                name=shape.name,
            )
        except DeclarationError as error:
            raise ValueError(f"{error.path}: {error}") from None

    def save(self, path: str | Path) -> None:
        """Write the model as JSON (written whole, then renamed, so no half file is left)."""
        path = Path(path)
        atomic_write_text(path, strict_json.dumps(self.to_dict()))

    @classmethod
    def load(cls, path: str | Path, *, world: bool = False) -> TwoTBN:
        """The model saved in ``path`` (:meth:`save`); ``world`` as in :meth:`from_dict`.

        Raises
        ------
        ValueError
            ``"<path>: <JSON path>: <what is wrong>"`` for a file that is not a valid model.
        """
        try:
            text = Path(path).read_text()
        except UnicodeDecodeError as error:
            raise ValueError(f"{path}: not a text file ({error.reason})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ValueError(f"{path}: not valid JSON ({error})") from None
        except RecursionError:
            raise ValueError(f"{path}: its JSON is nested too deeply to read") from None
        try:
            return cls.from_dict(data, world=world)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None

    # ---- export -------------------------------------------------------------------------

    @classmethod
    def from_pgmpy(cls, dbn: Any, roles: Mapping[str, Role | str] | None = None,
                   hypothesis: Hypothesis | None = None, layout: SearchLayout | None = None,
                   name: str = "pgmpy") -> TwoTBN:
        """Import a pgmpy ``DynamicBayesianNetwork`` with tabular CPDs (the inverse of
        :meth:`to_pgmpy`); ``roles`` names the control and evidence variables."""
        from rocsafe_dbn.models.pgmpy_import import from_pgmpy_dbn

        return from_pgmpy_dbn(dbn, roles, hypothesis, layout, name)

    def to_pgmpy(self) -> Any:
        """Export as a pgmpy ``DynamicBayesianNetwork`` (imports pgmpy; small models only)."""
        from rocsafe_dbn.models.pgmpy_export import to_pgmpy_dbn

        return to_pgmpy_dbn(self)


def _parents_first(cpds: tuple[CPD, ...]) -> list[str]:
    """The variables of ``cpds`` with every within-slice parent before its children, the ready
    variable declared first going first (networkx's ``lexicographical_topological_sort`` keyed
    on declaration order; Kahn's algorithm here, so that building a model imports no networkx).
    Shorter than ``cpds`` when the slice has a cycle."""
    index = {c.variable: i for i, c in enumerate(cpds)}
    children: dict[str, set[str]] = {c.variable: set() for c in cpds}
    waiting = dict.fromkeys(index, 0)
    for cpd in cpds:
        for parent in cpd.parents:
            name, lag = split_reference(parent)
            if lag == 0 and name in index and cpd.variable not in children[name]:
                children[name].add(cpd.variable)
                waiting[cpd.variable] += 1
    ready = [i for i, c in enumerate(cpds) if waiting[c.variable] == 0]
    heapq.heapify(ready)
    order: list[str] = []
    while ready:
        name = cpds[heapq.heappop(ready)].variable
        order.append(name)
        for child in children[name]:
            waiting[child] -= 1
            if waiting[child] == 0:
                heapq.heappush(ready, index[child])
    return order
