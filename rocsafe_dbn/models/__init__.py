"""Declared discrete 2-time-slice DBNs: variables, CPDs, and builders of the search models."""

from rocsafe_dbn.models.builders import (
    ABSENT,
    BinarySensor,
    PriorShape,
    RandomWalk,
    cell_prior,
    grid_search_model,
    joint_targets_model,
    occupancy_model,
    search_model,
)
from rocsafe_dbn.models.cpds import (
    CPD,
    BinarySensorCPD,
    DeterministicCPD,
    OccupancySensorCPD,
    StaticCPD,
    SwitchCPD,
    TabularCPD,
    TransitionCPD,
    cpd_from_dict,
)
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import Hypothesis, SearchLayout, TwoTBN
from rocsafe_dbn.models.variables import Role, Variable, previous

__all__ = [
    "ABSENT",
    "CPD",
    "BinarySensor",
    "BinarySensorCPD",
    "DeterministicCPD",
    "Grid",
    "Hypothesis",
    "OccupancySensorCPD",
    "PriorShape",
    "RandomWalk",
    "Role",
    "SearchLayout",
    "StaticCPD",
    "SwitchCPD",
    "TabularCPD",
    "TransitionCPD",
    "TwoTBN",
    "Variable",
    "cell_prior",
    "cpd_from_dict",
    "grid_search_model",
    "joint_targets_model",
    "occupancy_model",
    "previous",
    "search_model",
]
