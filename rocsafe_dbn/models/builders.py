"""Builders of the source's search world model and of its declared variants (SPEC sections 2, 7).

Every builder returns a :class:`~rocsafe_dbn.models.network.TwoTBN` made only of the generic
CPD types, so the inference code never special-cases a variant.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from rocsafe_dbn.models.cpds import (
    CPD,
    BinarySensorCPD,
    OccupancySensorCPD,
    StaticCPD,
    SwitchCPD,
    TabularCPD,
    TransitionCPD,
)
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import Hypothesis, SearchLayout, TwoTBN
from rocsafe_dbn.models.variables import Role, Variable, previous

ABSENT = "absent"
ONGOING = "ongoing"


class PriorShape(enum.Enum):
    """Spatial shape of the prior over the target's cell (SPEC section 2)."""

    UNIFORM = "uniform"
    GAUSSIAN = "gaussian"


@dataclass(frozen=True)
class BinarySensor:
    """A binary detector's rates: ``fpr = P(1 | no target in the cell)``, ``fnr = P(0 | target)``."""

    fpr: float
    fnr: float

    def __post_init__(self) -> None:
        for name in ("fpr", "fnr"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.floating)) and 0.0 <= float(value) <= 1.0):
                raise ValueError(f"sensor {name} must be a probability in [0, 1], got {value!r}")
        if self.fpr + self.fnr >= 1.0:
            # Then a reading of 1 is no evidence for the target (or evidence against it).
            raise ValueError(
                f"sensor with fpr={self.fpr} and fnr={self.fnr} is uninformative or inverted: "
                "fpr + fnr must be < 1"
            )


@dataclass(frozen=True)
class RandomWalk:
    """A lazy random walk of the target: stay with probability ``stay``, else move to a
    uniformly chosen 4- or 8-neighbour. An absent target stays absent."""

    stay: float = 0.5
    connectivity: int = 4

    def __post_init__(self) -> None:
        if not 0.0 <= self.stay <= 1.0:
            raise ValueError(f"random walk: stay must be in [0, 1], got {self.stay!r}")
        if self.connectivity not in (4, 8):
            raise ValueError(f"random walk: connectivity must be 4 or 8, got {self.connectivity!r}")

    def matrix(self, grid: Grid) -> scipy.sparse.csr_array:
        """``(n+1, n+1)`` column-stochastic matrix; column ``j`` is the law of the next state."""
        n = grid.n_cells
        rows, cols, data = [n], [n], [1.0]
        for j in range(n):
            neighbours = grid.neighbours(j, self.connectivity)
            stay = self.stay if len(neighbours) else 1.0
            rows.append(j)
            cols.append(j)
            data.append(stay)
            for i in neighbours:
                rows.append(int(i))
                cols.append(j)
                data.append((1.0 - stay) / len(neighbours))
        return scipy.sparse.coo_array((data, (rows, cols)), shape=(n + 1, n + 1)).tocsr()


def cell_prior(
    grid: Grid,
    shape: PriorShape | str = PriorShape.UNIFORM,
    mean: tuple[float, float] | None = None,
    variance: float = 3.0,
) -> np.ndarray:
    """Spatial shape of the prior: a probability vector over the ``n`` cells.

    ``gaussian`` is the isotropic Gaussian density with covariance ``variance * I`` (cell
    units) evaluated at the cell coordinates and normalised over the grid's cells.
    """
    if _as_enum(PriorShape, shape, "prior") is PriorShape.UNIFORM:
        return np.full(grid.n_cells, 1.0 / grid.n_cells)
    if mean is None:
        raise ValueError("a gaussian prior needs a mean (row, col)")
    return gaussian_cell_priors(grid, np.asarray(mean, dtype=float)[None, :], variance)[0]


def gaussian_cell_priors(grid: Grid, means: np.ndarray, variance: float) -> np.ndarray:
    """Discretised isotropic Gaussians, one per row of ``means`` ``(R, 2)`` (row, col in cell
    units), with covariance ``variance * I``: an ``(R, n)`` array of probability vectors."""
    if not (np.isfinite(variance) and variance > 0):
        raise ValueError(f"prior variance must be positive, got {variance!r}")
    squared = ((grid.coordinates[None, :, :] - means[:, None, :]) ** 2).sum(axis=2)
    log_density = -squared / (2.0 * variance)
    weights = np.exp(log_density - log_density.max(axis=1, keepdims=True))
    return weights / weights.sum(axis=1, keepdims=True)


def search_model(
    rows: int,
    cols: int,
    fpr: float,
    fnr: float,
    p_present: float = 0.5,
    prior: PriorShape | str = PriorShape.UNIFORM,
    *,
    prior_mean: tuple[float, float] | None = None,
    prior_variance: float = 3.0,
    start: int = 0,
    motion: RandomWalk | None = None,
) -> TwoTBN:
    """The source's single-agent world model on a ``rows x cols`` lattice (SPEC section 2).

    Variables: ``AgentLoc``, ``TargetLoc`` (cells then ``absent``), ``SearchStatus``,
    ``Action`` (control) and ``SensorReading`` (evidence). ``motion=None`` is the static
    target; a :class:`RandomWalk` makes it move.

    >>> model = search_model(3, 3, fpr=0.2, fnr=0.15)
    >>> model.variable("TargetLoc").cardinality
    10
    """
    return grid_search_model(
        Grid.lattice(rows, cols), [BinarySensor(fpr, fnr)], p_present, prior,
        prior_mean=prior_mean, prior_variance=prior_variance, starts=[start], motion=motion,
    )


def grid_search_model(
    grid: Grid,
    sensors: Sequence[BinarySensor],
    p_present: float = 0.5,
    prior: PriorShape | str = PriorShape.UNIFORM,
    *,
    prior_mean: tuple[float, float] | None = None,
    prior_variance: float = 3.0,
    starts: Sequence[int] | None = None,
    motion: RandomWalk | None = None,
) -> TwoTBN:
    """The search model on any grid, with one agent per sensor (agents may differ).

    With several agents the per-agent variables are suffixed ``_1 .. _A``
    (``AgentLoc_1``, ``Action_1``, ``SensorReading_1``, ``SearchStatus_1``, ...); all read
    the one ``TargetLoc``.
    """
    _check_probability("p_present", p_present)
    n = grid.n_cells
    shape = cell_prior(grid, prior, prior_mean, prior_variance)
    target_prior = np.append(p_present * shape, 1.0 - p_present)
    target_states = tuple(grid.cell_label(i) for i in range(n)) + (ABSENT,)
    target = Variable("TargetLoc", target_states)
    initial: list[CPD] = [TabularCPD("TargetLoc", (), target_prior)]
    if motion is None:
        transition: list[CPD] = [StaticCPD("TargetLoc", (previous("TargetLoc"),))]
    else:
        transition = [TransitionCPD("TargetLoc", (previous("TargetLoc"),), matrix=motion.matrix(grid))]
    agent_variables, agent_initial, agent_transition, layout = _agents(
        grid, sensors, starts, targets=("TargetLoc",), target_card=n + 1
    )
    return TwoTBN(
        variables=(target, *agent_variables),
        initial=(*initial, *agent_initial),
        transition=(*transition, *agent_transition),
        hypothesis=Hypothesis(("TargetLoc",), absent=n),
        layout=layout,
        name="search" if motion is None else "search-moving-target",
    )


def joint_targets_model(
    grid: Grid,
    k: int,
    sensor: BinarySensor,
    p_present: float = 0.5,
    start: int = 0,
) -> TwoTBN:
    """The exact joint model of ``k`` static targets (SPEC section 7, the "naive" model).

    ``Target_1 .. Target_k`` each take a cell or ``absent``. The prior draws them in turn:
    target ``j`` is absent with probability ``1 - p_present``, else in a cell chosen uniformly
    among those not taken by targets ``1..j-1`` (so two targets never share a cell). A reading
    is positive with probability ``1 - fnr`` when any target is in the sampled cell. The
    state space is ``(n+1)^k``: tiny grids only.
    """
    if not isinstance(k, int) or k < 1:
        raise ValueError(f"number of targets must be a positive integer, got {k!r}")
    _check_probability("p_present", p_present)
    n = grid.n_cells
    if k > n:
        raise ValueError(f"{k} targets cannot occupy distinct cells of a {n}-cell grid")
    states = tuple(grid.cell_label(i) for i in range(n)) + (ABSENT,)
    names = tuple(f"Target_{j + 1}" for j in range(k))
    variables = [Variable(name, states) for name in names]
    initial: list[CPD] = []
    for j, name in enumerate(names):
        parents = names[:j]
        table = np.zeros((n + 1,) + (n + 1,) * j)
        for earlier in np.ndindex(*((n + 1,) * j)):
            taken = {s for s in earlier if s != n}
            free = [c for c in range(n) if c not in taken]
            column = np.zeros(n + 1)
            if free:
                column[free] = p_present / len(free)
                column[n] = 1.0 - p_present
            else:
                column[n] = 1.0
            table[(slice(None),) + earlier] = column
        initial.append(TabularCPD(name, parents, table))
    transition: list[CPD] = [StaticCPD(name, (previous(name),)) for name in names]
    agent_variables, agent_initial, agent_transition, layout = _agents(
        grid, [sensor], [start], targets=names, target_card=n + 1
    )
    return TwoTBN(
        variables=(*variables, *agent_variables),
        initial=(*initial, *agent_initial),
        transition=(*transition, *agent_transition),
        hypothesis=Hypothesis(names, absent=n),
        layout=layout,
        name=f"joint-{k}-targets",
    )


def occupancy_model(
    grid: Grid,
    sensor: BinarySensor,
    p_occupied: float | Sequence[float],
    start: int = 0,
) -> TwoTBN:
    """The independent-cell occupancy map (SPEC section 7): a binary ``Occupied_i`` per cell.

    Each cell is occupied independently with prior ``p_occupied`` (one value or one per cell)
    and stays so; a reading depends only on the sampled cell's variable. The joint state
    space is ``2^n``: the generic filter handles tiny grids, the occupancy fast path any grid.
    """
    n = grid.n_cells
    p = np.broadcast_to(np.asarray(p_occupied, dtype=float), (n,))
    for value in p:
        _check_probability("p_occupied", float(value))
    names = tuple(f"Occupied_{i}" for i in range(n))
    variables = [Variable(name, ("free", "occupied")) for name in names]
    initial: list[CPD] = [TabularCPD(name, (), np.array([1.0 - p[i], p[i]]))
                          for i, name in enumerate(names)]
    transition: list[CPD] = [StaticCPD(name, (previous(name),)) for name in names]
    agent_variables, agent_initial, agent_transition, layout = _agents(
        grid, [sensor], [start], targets=names, target_card=2, occupancy=True
    )
    return TwoTBN(
        variables=(*variables, *agent_variables),
        initial=(*initial, *agent_initial),
        transition=(*transition, *agent_transition),
        hypothesis=None,
        layout=layout,
        name="occupancy-map",
    )


def _agents(
    grid: Grid,
    sensors: Sequence[BinarySensor],
    starts: Sequence[int] | None,
    targets: tuple[str, ...],
    target_card: int,
    occupancy: bool = False,
) -> tuple[list[Variable], list[CPD], list[CPD], SearchLayout]:
    """Per-agent variables and CPDs: location, search status, action and reading."""
    if len(sensors) == 0:
        raise ValueError("a search model needs at least one agent (sensor)")
    starts = list(starts) if starts is not None else [0] * len(sensors)
    if len(starts) != len(sensors):
        raise ValueError(f"{len(starts)} start cells for {len(sensors)} agents")
    n = grid.n_cells
    cells = tuple(grid.cell_label(i) for i in range(n))
    status_states = (ONGOING,) + tuple(f"terminated_{c}" for c in cells) + (f"terminated_{ABSENT}",)
    action_states = tuple(f"move_{c}" for c in cells) + tuple(f"terminate_{c}" for c in cells) + (
        f"terminate_{ABSENT}",
    )
    # AgentLoc_t given (Action_t, AgentLoc_{t-1}): move_i -> cell i, terminate_* -> stay.
    loc_sources = [-1] * n + [1] * (n + 1)
    loc_constants = list(range(n)) + [0] * (n + 1)
    # SearchStatus_t given (SearchStatus_{t-1}, Action_t): terminated stays, else from action.
    status_sources = [1] + [0] * (n + 1)
    action_to_status = [0] * n + list(range(1, n + 2))
    variables: list[Variable] = []
    initial: list[CPD] = []
    transition: list[CPD] = []
    suffix = [""] if len(sensors) == 1 else [f"_{j + 1}" for j in range(len(sensors))]
    for j, (sensor, start) in enumerate(zip(sensors, starts)):
        start = grid.index(start)
        loc, status, action, reading = (f"{base}{suffix[j]}" for base in
                                        ("AgentLoc", "SearchStatus", "Action", "SensorReading"))
        variables += [
            Variable(loc, cells),
            Variable(status, status_states),
            Variable(action, action_states, Role.CONTROL),
            Variable(reading, ("0", "1"), Role.EVIDENCE),
        ]
        initial += [
            TabularCPD(loc, (), _one_hot(n, start)),
            TabularCPD(status, (), _one_hot(len(status_states), 0)),
        ]
        transition += [
            SwitchCPD(loc, (action, previous(loc)), sources=tuple(loc_sources),
                      constants=tuple(loc_constants), maps=((), ())),
            SwitchCPD(status, (previous(status), action), sources=tuple(status_sources),
                      constants=(0,) * (n + 2), maps=((), tuple(action_to_status))),
        ]
        if occupancy:
            transition.append(OccupancySensorCPD(reading, (loc, *targets), fpr=sensor.fpr,
                                                 fnr=sensor.fnr, cells=tuple(range(n))))
        else:
            transition.append(BinarySensorCPD(reading, (loc, *targets), fpr=sensor.fpr,
                                              fnr=sensor.fnr, match=tuple(range(n))))
    layout = SearchLayout(
        grid=grid,
        actions=tuple(v.name for v in variables if v.role is Role.CONTROL),
        locations=tuple(v.name for v in variables if v.name.startswith("AgentLoc")),
        readings=tuple(v.name for v in variables if v.role is Role.EVIDENCE),
    )
    return variables, initial, transition, layout


def _one_hot(size: int, index: int) -> np.ndarray:
    """Point mass on ``index``, built in O(size) (``np.eye(size)[index]`` needs size^2 memory)."""
    vector = np.zeros(size)
    vector[index] = 1.0
    return vector


def _check_probability(name: str, value: float) -> None:
    if not (isinstance(value, (int, float, np.floating)) and 0.0 <= float(value) <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


def _as_enum(enum_type: type[enum.Enum], value: object, what: str) -> enum.Enum:
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(value)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in enum_type)
        raise ValueError(f"{what} must be one of {allowed}, got {value!r}") from None
