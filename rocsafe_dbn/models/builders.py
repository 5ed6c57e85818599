"""Builders of the source's search world model and of its declared variants (docs/concepts/world-model.md).

Every builder returns a :class:`~rocsafe_dbn.models.network.TwoTBN` made only of the generic
CPD types, so the inference code never special-cases a variant.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rocsafe_dbn._text import shown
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
    _sparse,
)
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import Hypothesis, SearchLayout, TwoTBN
from rocsafe_dbn.models.sensors import BinarySensor, SensorRates
from rocsafe_dbn.models.variables import Role, Variable, previous

if TYPE_CHECKING:
    import scipy.sparse

ABSENT = "absent"
ONGOING = "ongoing"


class PriorShape(enum.Enum):
    """Spatial shape of the prior over the target's cell (docs/concepts/world-model.md)."""

    UNIFORM = "uniform"
    GAUSSIAN = "gaussian"


@dataclass(frozen=True)
class RandomWalk:
    """A lazy random walk of the target: stay with probability ``stay``, else move to a
    uniformly chosen 4- or 8-neighbour. An absent target stays absent."""

    stay: float = 0.5
    connectivity: int = 4

    def __post_init__(self) -> None:
        if not 0.0 <= self.stay <= 1.0:
            raise ValueError(f"random walk: stay must be in [0, 1], got {shown(self.stay)}")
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
        return _sparse().coo_array((data, (rows, cols)), shape=(n + 1, n + 1)).tocsr()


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
        raise ValueError(f"prior variance must be positive, got {shown(variance)}")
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
    """The source's single-agent world model on a ``rows x cols`` lattice (docs/concepts/world-model.md).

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
    """The exact joint model of ``k`` static targets (docs/concepts/several.md).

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
    initial: list[CPD] = [DistinctCellCPD(name, names[:j], n_cells=n, p_present=p_present)
                          for j, name in enumerate(names)]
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
    """The independent-cell occupancy map (docs/concepts/several.md): a binary ``Occupied_i`` per cell.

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


def world_model(
    grid: Grid,
    sensors: Sequence[Any],
    targets: int = 1,
    *,
    motion: RandomWalk | None = None,
    starts: Sequence[int] | None = None,
) -> TwoTBN:
    """The truth of a simulated search: ``targets`` targets, every one present, in distinct
    cells drawn uniformly, static or each moving by ``motion``, read by one sensor per agent.

    ``sensors`` are :class:`~rocsafe_dbn.models.sensors.SensorRates` (the true rates) or
    :class:`~rocsafe_dbn.models.radiation.RadiationSensor` (the physics), one per agent. One
    target is the variable ``TargetLoc`` (the agents' models use the same name); several are
    ``Target_1 .. Target_K``. With no target, ``TargetLoc`` is ``absent`` with probability 1.
    The simulator draws each run by forward-sampling this model.

    >>> world = world_model(Grid.lattice(3, 3), [BinarySensor(0.2, 0.15)], targets=2)
    >>> world.hypothesis.variables
    ('Target_1', 'Target_2')
    """
    n = grid.n_cells
    if isinstance(targets, bool) or not isinstance(targets, int) or not 0 <= targets <= n:
        raise ValueError(f"number of targets must be an integer in 0..{n}, got {targets!r}")
    names = ("TargetLoc",) if targets <= 1 else tuple(f"Target_{j + 1}" for j in range(targets))
    states = tuple(grid.cell_label(i) for i in range(n)) + (ABSENT,)
    variables = [Variable(name, states) for name in names]
    initial: list[CPD] = [DistinctCellCPD(name, names[:j], n_cells=n, p_present=float(targets > 0))
                          for j, name in enumerate(names)]
    if motion is None:
        transition: list[CPD] = [StaticCPD(name, (previous(name),)) for name in names]
    else:
        matrix = motion.matrix(grid)
        transition = [TransitionCPD(name, (previous(name),), matrix=matrix) for name in names]

    def sensor_cpd(reading: str, location: str, sensor: Any) -> CPD:
        if isinstance(sensor, SensorRates):
            return binary_sensor_cpd(names, n)(reading, location, sensor)
        from rocsafe_dbn.models.radiation import RadiationSensor, RadiationSensorCPD

        if isinstance(sensor, RadiationSensor):
            return RadiationSensorCPD(reading, (location, *names), sensor=sensor, cells=grid.coordinates)
        raise ValueError(f"a world's sensor is a SensorRates (or BinarySensor) or a RadiationSensor, "
                         f"got {sensor!r}")

    agent_variables, agent_initial, agent_transition, layout = _agents(
        grid, sensors, starts, targets=names, target_card=n + 1, sensor_cpd=sensor_cpd)
    return TwoTBN(
        variables=(*variables, *agent_variables),
        initial=(*initial, *agent_initial),
        transition=(*transition, *agent_transition),
        hypothesis=Hypothesis(names, absent=n),
        layout=layout,
        name="world" if motion is None else "world-moving-target",
    )


def noisy_position_model(
    grid: Grid,
    sensor: BinarySensor,
    *,
    slip: float = 0.2,
    gps_accuracy: float = 0.8,
    connectivity: int = 4,
    p_present: float = 0.5,
    motion: RandomWalk | None = None,
    start: int = 0,
) -> TwoTBN:
    """A search model in which the drone does not know exactly where it is.

    ``Commanded`` (known: the cell of the last ``move_*`` action, the layout's location) is
    where the drone was sent;
    it arrives there with probability ``1 - slip``, else at one of that cell's 4- or
    8-neighbours, uniformly (``AgentLoc``, hidden; drawn afresh every step, so a hovering
    drone drifts too). A ``GPSReading`` of its cell is evidence: the true cell with probability
    ``gps_accuracy``, else a uniform neighbour of it. The target reading is about the cell the
    drone is really over: ``SensorReading`` has parents ``(AgentLoc, TargetLoc)``.

    The filter then tracks ``AgentLoc x TargetLoc``; strategies see the ``TargetLoc`` marginal
    and steer by ``Commanded``.
    """
    _check_probability("slip", slip)
    _check_probability("gps_accuracy", gps_accuracy)
    base = grid_search_model(grid, [sensor], p_present, motion=motion, starts=[start])
    n = grid.n_cells
    cells = tuple(grid.cell_label(i) for i in range(n))
    arrive = _scatter(grid, 1.0 - slip, connectivity)  # (n, n): [arrived, commanded]
    gps = _scatter(grid, gps_accuracy, connectivity)  # [gps, true cell]
    start = grid.index(start)
    # Commanded_t given (Action_t, Commanded_{t-1}): move_i -> cell i, terminate_* -> stays
    # (the rule the known AgentLoc follows in the other search models).
    moved = base.transition_cpd("AgentLoc")
    assert isinstance(moved, SwitchCPD)
    commanded = SwitchCPD("Commanded", ("Action", previous("Commanded")), sources=moved.sources,
                          constants=moved.constants, maps=((), ()))
    transition = [c for c in base.transition if c.variable != "AgentLoc"] + [
        commanded,
        TabularCPD("AgentLoc", ("Commanded",), arrive),
        TabularCPD("GPSReading", ("AgentLoc",), gps),
    ]
    # The drone knows where it starts: AgentLoc_0 is Commanded_0, the start cell.
    initial = [c for c in base.initial if c.variable != "AgentLoc"] + [
        TabularCPD("Commanded", (), _one_hot(n, start)),
        DeterministicCPD("AgentLoc", ("Commanded",), function=np.arange(n)),
    ]
    variables = (*base.variables, Variable("Commanded", cells),
                 Variable("GPSReading", cells, Role.EVIDENCE))
    assert base.layout is not None
    layout = SearchLayout(base.layout.grid, base.layout.actions, ("Commanded",), base.layout.readings)
    return TwoTBN(variables, tuple(initial), tuple(transition), base.hypothesis, layout,
                  name="search-noisy-position")


def _scatter(grid: Grid, p_exact: float, connectivity: int) -> np.ndarray:
    """``(n, n)`` column-stochastic: from cell ``j``, ``j`` itself with ``p_exact``, else a
    uniform neighbour (``j`` itself when it has none)."""
    n = grid.n_cells
    table = np.zeros((n, n))
    for j in range(n):
        neighbours = grid.neighbours(j, connectivity)
        if len(neighbours):
            table[j, j] = p_exact
            table[neighbours, j] = (1.0 - p_exact) / len(neighbours)
        else:
            table[j, j] = 1.0
    return table


def battery_search_model(
    grid: Grid,
    sensors: Sequence[BinarySensor],
    *,
    drain: float = 0.05,
    p_present: float = 0.5,
    motion: RandomWalk | None = None,
    start: int = 0,
) -> TwoTBN:
    """A search model whose detector degrades as its battery runs down.

    ``Battery`` has one state per entry of ``sensors``, from ``level_0`` (empty) to the last
    (full, where every run starts); each step it drops one level with probability ``drain``
    (an empty battery stays empty). The reading's rates are those of the current level
    (:class:`~rocsafe_dbn.models.cpds.SwitchedSensorCPD`), so a weak battery raises ``fnr``
    without a dense table. The battery is hidden: the filter tracks ``Battery x TargetLoc``.
    """
    _check_probability("drain", drain)
    if len(sensors) < 1:
        raise ValueError("a battery model needs the sensor rates of at least one battery level")
    levels = len(sensors)
    base = grid_search_model(grid, [sensors[-1]], p_present, motion=motion, starts=[start])
    n = grid.n_cells
    rows = list(range(levels)) + list(range(levels - 1))
    cols = list(range(levels)) + list(range(1, levels))
    data = [1.0] + [1.0 - drain] * (levels - 1) + [drain] * (levels - 1)
    matrix = _sparse().coo_array((data, (rows, cols)), shape=(levels, levels)).tocsr()
    sensor = SwitchedSensorCPD("SensorReading", ("Battery", "AgentLoc", "TargetLoc"),
                               fpr=tuple(s.fpr for s in sensors), fnr=tuple(s.fnr for s in sensors),
                               match=tuple(range(n)))
    transition = [c for c in base.transition if c.variable != "SensorReading"] + [
        TransitionCPD("Battery", (previous("Battery"),), matrix=matrix), sensor]
    initial = [*base.initial, TabularCPD("Battery", (), _one_hot(levels, levels - 1))]
    variables = (*base.variables, Variable("Battery", tuple(f"level_{i}" for i in range(levels))))
    return TwoTBN(variables, tuple(initial), tuple(transition), base.hypothesis, base.layout,
                  name="search-battery")


SensorFactory = Callable[[str, str, Any], CPD]


def binary_sensor_cpd(targets: tuple[str, ...], n_cells: int) -> SensorFactory:
    """A factory of the binary detector's CPD of ``targets`` (the world model's sensor), for :func:`_agents`."""
    def make(reading: str, location: str, sensor: Any) -> CPD:
        return BinarySensorCPD(reading, (location, *targets), fpr=sensor.fpr, fnr=sensor.fnr,
                               match=tuple(range(n_cells)))
    return make


def _agents(
    grid: Grid,
    sensors: Sequence[Any],
    starts: Sequence[int] | None,
    targets: tuple[str, ...],
    target_card: int,
    occupancy: bool = False,
    sensor_cpd: SensorFactory | None = None,
) -> tuple[list[Variable], list[CPD], list[CPD], SearchLayout]:
    """Per-agent variables and CPDs: location, search status, action and reading.

    ``sensor_cpd(reading, location, sensor)`` makes each agent's reading CPD; by default the
    binary detector of ``targets`` with the sensor's ``fpr``/``fnr``.
    """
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
            make = sensor_cpd or binary_sensor_cpd(targets, n)
            transition.append(make(reading, loc, sensor))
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
        raise ValueError(f"{name} must be a probability in [0, 1], got {shown(value)}")


def _as_enum(enum_type: type[enum.Enum], value: object, what: str) -> enum.Enum:
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(value)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in enum_type)
        raise ValueError(f"{what} must be one of {allowed}, got {value!r}") from None
