"""Declared discrete 2-time-slice DBNs: variables, CPDs, and builders of the search models.

A model is ``TwoTBN(variables, initial, transition, hypothesis=None, layout=None)``:

- ``Variable(name, states, role)`` with ``Role.HIDDEN``, ``CONTROL`` or ``EVIDENCE``;
- ``initial`` (B0) and ``transition`` (B->) are tuples of CPDs; a parent ``"X"`` is ``X`` in the
  same slice and ``previous("X")`` (``"X[t-1]"``) is ``X`` in the slice before;
- every dense table has the variable on axis 0 and the parents on axes 1.. in the order of
  ``parents``, and ``table[:, j1, j2, ...]`` sums to 1 (``TabularCPD(variable, parents, values)``);
  structured CPDs (``StaticCPD``, ``TransitionCPD``, ``DeterministicCPD``, ``SwitchCPD``,
  ``BinarySensorCPD``, ``SwitchedSensorCPD``, ``DistinctCellCPD``, ``OccupancySensorCPD``) need no
  dense table;
- ``Hypothesis(variables, absent)``: the presence question (H0: every named variable ``absent``);
- ``SearchLayout(grid, actions, locations, readings)``: each agent's control, location and
  reading variables (action state ``i < n`` is ``move_cell_i``).

The project's ``docs/models.md`` gives every CPD's constructor and a variant declared and
searched end to end.

>>> from rocsafe_dbn.models import TabularCPD, previous
>>> TabularCPD("X", (previous("X"),), [[0.9, 0.2], [0.1, 0.8]]).values[:, 1].tolist()
[0.2, 0.8]
"""

from rocsafe_dbn.models.battery import (
    ChargeCPD,
    Drain,
    battery_charge_model,
    charge_after,
    fits_with_return,
    flight_seconds,
    next_leg,
)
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
    "ChargeCPD",
    "DeterministicCPD",
    "DistinctCellCPD",
    "Drain",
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
    "battery_charge_model",
    "battery_search_model",
    "cell_prior",
    "charge_after",
    "cpd_from_dict",
    "fits_with_return",
    "flight_seconds",
    "grid_search_model",
    "joint_targets_model",
    "next_leg",
    "noisy_position_model",
    "occupancy_model",
    "previous",
    "search_model",
    "world_model",
]
