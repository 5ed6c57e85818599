"""The slice order of a model (parents first, ties by declaration order) against networkx's
``lexicographical_topological_sort``, the implementation it replaced (the package no longer
imports networkx to build a model)."""

from __future__ import annotations

import networkx as nx
import pytest

from rocsafe_dbn.models import (
    BinarySensor,
    Grid,
    RandomWalk,
    battery_search_model,
    grid_search_model,
    joint_targets_model,
    noisy_position_model,
    world_model,
)
from rocsafe_dbn.models.sensors import SensorRates
from rocsafe_dbn.models.variables import split_reference


def networkx_order(model, network):
    cpds = model.initial if network == "initial" else model.transition
    graph = nx.DiGraph()
    graph.add_nodes_from(c.variable for c in cpds)
    for cpd in cpds:
        for parent in cpd.parents:
            name, lag = split_reference(parent)
            if lag == 0 and name in graph:
                graph.add_edge(name, cpd.variable)
    return list(nx.lexicographical_topological_sort(graph, key=[c.variable for c in cpds].index))


GRID = Grid.lattice(3, 4)
SENSOR = BinarySensor(0.2, 0.15)
MODELS = {
    "grid": grid_search_model(GRID, [SENSOR], 0.5),
    "grid_three_agents": grid_search_model(GRID, [SENSOR, BinarySensor(0.1, 0.3), SENSOR], 0.5),
    "moving": grid_search_model(GRID, [SENSOR], 0.5, motion=RandomWalk(0.6, 8)),
    "world_two_targets_three_agents": world_model(GRID, [SensorRates(0.2, 0.15)] * 3, 2),
    "joint": joint_targets_model(Grid.lattice(2, 2), 2, SENSOR),
    "noisy_position": noisy_position_model(GRID, SENSOR),
    "battery": battery_search_model(GRID, [SENSOR, BinarySensor(0.3, 0.3)]),
}


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("network", ["initial", "transition"])
def test_slice_order_is_networkx_lexicographical_order(name, network):
    model = MODELS[name]
    assert model.slice_order(network) == networkx_order(model, network)
