"""Declared discrete 2-time-slice DBNs: variables, CPDs, and builders of the search models."""

from rocsafe_dbn.models.builders import (
    ABSENT,
    PriorShape,
    RandomWalk,
    battery_search_model,
    cell_prior,
    grid_search_model,
    joint_targets_model,
    noisy_position_model,
    occupancy_model,
    search_model,
    world_model,
)
from rocsafe_dbn.models.cpds import (
    CPD,
    BinarySensorCPD,
    DeterministicCPD,
    DistinctCellCPD,
    OccupancySensorCPD,
    StaticCPD,
    SwitchCPD,
    SwitchedSensorCPD,
    TabularCPD,
    TransitionCPD,
    cpd_from_dict,
)
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import Hypothesis, SearchLayout, TwoTBN
from rocsafe_dbn.models.sensors import BinarySensor
from rocsafe_dbn.models.variables import Role, Variable, previous

__all__ = [
    "ABSENT",
    "CPD",
    "BinarySensor",
    "BinarySensorCPD",
    "DeterministicCPD",
    "DistinctCellCPD",
    "Grid",
    "Hypothesis",
    "OccupancySensorCPD",
    "PriorShape",
    "RandomWalk",
    "Role",
    "SearchLayout",
    "StaticCPD",
    "SwitchCPD",
    "SwitchedSensorCPD",
    "TabularCPD",
    "TransitionCPD",
    "TwoTBN",
    "Variable",
    "battery_search_model",
    "cell_prior",
    "cpd_from_dict",
    "grid_search_model",
    "joint_targets_model",
    "noisy_position_model",
    "occupancy_model",
    "previous",
    "search_model",
    "world_model",
]
