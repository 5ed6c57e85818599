"""The survey's readings as the search's prior (docs/howto/survey-prior.md).

A survey reads every waypoint once before the search; for a static target the search then
starts from the posterior of those readings. Two sources of readings:

- **survey first** (``[survey] first = true``): in every simulated run the survey route is
  flown first, each cell read by the drone whose part of the route visits it, the readings
  drawn from the true world's sensor for that run's target (:func:`draw_survey_readings`);
- **a real flight** (``[survey] readings = "file.csv"``): the readings of a CSV file
  (:func:`read_survey_readings`), the same for every run. The file describes one scene, so a
  simulated run's true target is drawn from the world's own posterior given those readings
  (its prior and its true sensor, :func:`world_posterior`): the runs are scenes the file could
  have come from, and the error rates mean what they mean without a survey.

Either way each agent conditions its belief on every survey reading with the filter's own
update (:meth:`~rocsafe_dbn.inference.protocol.BatchFilter.update`, the reader's modelled
rates, :func:`apply_survey`), and the SPRT is tested once on that posterior before the first
search reading (the engine: a run the survey already decides takes no search reading). The
survey's readings are evidence of the test: the likelihood statistic divides by the prior odds
from before the survey.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rocsafe_dbn.models.cpds import BinarySensorCPD, DistinctCellCPD
from rocsafe_dbn.models.grid import Grid
from rocsafe_dbn.models.network import TwoTBN

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rocsafe_dbn.spec.drones import DroneSpec
    from rocsafe_dbn.survey.grid import WaypointGrid
    from rocsafe_dbn.survey.routing import RoutePlan

__all__ = [
    "SurveyPlan",
    "apply_survey",
    "draw_survey_readings",
    "draw_world_targets",
    "planned_survey",
    "read_survey_readings",
    "survey_posterior",
    "survey_rng",
    "survey_route",
    "world_posterior",
    "world_target_prior",
]

# Columns a readings file may have: a cell index, or a position on a surveyed points file.
CELL_COLUMNS = ("cell", "reading")
LATLON_COLUMNS = ("lat", "lon", "reading")


@dataclass(frozen=True, eq=False)
class SurveyPlan:
    """The survey a search starts from. Shapes: ``S`` readings.

    Attributes
    ----------
    cells:
        ``(S,)`` int64, the cell of each reading in the order read.
    readers:
        ``(S,)`` int64, the agent (drone) that takes each reading; -1 where no reader is
        recorded (a file's readings), which each agent then conditions on with its own
        sensor model.
    values:
        ``(S,)`` bool, the readings of a real flight; None when they are drawn in every run
        from the world (the survey flown first).
    source:
        Where the readings come from (a file's path, or ``"survey first"``), for messages.
    time_s:
        The survey's duration in seconds when the fleet's speeds are known, else None.
    """

    cells: np.ndarray
    readers: np.ndarray
    values: np.ndarray | None
    source: str
    time_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("cells", "readers", "values"):
            array = getattr(self, name)
            if array is not None:
                array.setflags(write=False)

    @property
    def n_readings(self) -> int:
        """``S``, the survey's readings (taken before the search, not counted in its TTD)."""
        return len(self.cells)

    @property
    def flown(self) -> bool:
        """Whether the readings are drawn in every run (the survey flown first)."""
        return self.values is None


def survey_route(grid: Grid, agents: int) -> SurveyPlan:
    """The survey flown before the search: every cell once, along the sweep's coverage path
    (:func:`~rocsafe_dbn.survey.coverage.coverage_path`: boustrophedon rows on a full lattice),
    split into ``agents`` contiguous parts, part ``a`` flown by agent ``a`` (as sweeping agents
    share the one path, spaced evenly along it).

    Examples
    --------
    >>> plan = survey_route(Grid.lattice(2, 3), agents=2)
    >>> plan.cells.tolist(), plan.readers.tolist()
    ([0, 1, 2, 5, 4, 3], [0, 0, 0, 1, 1, 1])
    """
    from rocsafe_dbn.survey.coverage import coverage_path

    path = np.asarray(coverage_path(grid.coordinates), dtype=np.int64)
    readers = np.concatenate([np.full(len(part), a, dtype=np.int64)
                              for a, part in enumerate(np.array_split(path, agents))])
    return SurveyPlan(path, readers, None, "survey first")


def planned_survey(grid: Grid, spacing_m: tuple[float, float], drones: Sequence[DroneSpec],
                   depots: Sequence[int]) -> tuple[SurveyPlan, RoutePlan]:
    """The survey a fleet flies over the search grid: the survey planner's routes (the
    nearest-neighbour round robin with recharges, deterministic), every cell read once by the
    drone whose route visits it, in route order; ``time_s`` the plan's longest route time
    (drones fly at once, recharges included: the survey ends when the last one lands).

    Parameters
    ----------
    grid:
        The search cells (cell ``i`` is waypoint ``i``).
    spacing_m:
        ``(north_south, east_west)`` metres between neighbouring cell centres.
    drones:
        One :class:`~rocsafe_dbn.spec.drones.DroneSpec` per agent.
    depots:
        Each drone's depot cell (its take-off, recharge and landing point).

    Returns
    -------
    tuple
        The :class:`SurveyPlan` and the survey planner's
        :class:`~rocsafe_dbn.survey.routing.RoutePlan` it came from.
    """
    from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

    dy, dx = spacing_m
    xy = grid.coordinates[:, ::-1] * np.array([dx, dy])  # (col, row) cells to (x, y) metres
    depot_xy = xy[np.asarray(depots, dtype=np.int64)]
    routes = plan_routes(SurveyProblem(xy, depot_xy[0], tuple(drones), depots=depot_xy),
                         Method.NEAREST)
    cells = np.concatenate([r.waypoints for r in routes.routes]).astype(np.int64)
    readers = np.concatenate([np.full(len(r.waypoints), k, dtype=np.int64)
                              for k, r in enumerate(routes.routes)])
    return SurveyPlan(cells, readers, None, "survey plan", float(routes.longest_time_s)), routes


def read_survey_readings(path: str | Path, grid: Grid,
                         waypoints: WaypointGrid | None = None) -> SurveyPlan:
    """A real flight's survey readings from a CSV file with a header row.

    Columns ``cell,reading`` (a cell index of the search grid, 0-based in its order) or, when
    the grid is a surveyed points file's (``waypoints``), ``lat,lon,reading`` (WGS84 degrees;
    each position is the cell whose footprint, half a spacing either side of its waypoint,
    holds it). ``reading`` is 0 or 1. Rows are applied in the file's order; a cell may be read
    more than once (each reading is evidence).

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    ValueError
        A file that is not such a CSV: the message names the file, the row (the header is row
        1) and the field, and what is allowed.
    """
    path = Path(path)
    with path.open(newline="", encoding="utf-8-sig") as handle:
        try:
            rows = list(csv.DictReader(handle, skipinitialspace=True))
            header = tuple(rows[0].keys()) if rows else ()
        except (csv.Error, UnicodeDecodeError) as error:
            raise ValueError(f"{path}: not a CSV file of survey readings ({error})") from None
    if not rows:
        raise ValueError(f"{path}: no survey readings (a header row of {','.join(CELL_COLUMNS)} "
                         f"or {','.join(LATLON_COLUMNS)}, then one row per reading)")
    columns = {str(c).strip() for c in header if c is not None}
    if columns == set(CELL_COLUMNS):
        latlon = False
    elif columns == set(LATLON_COLUMNS):
        latlon = True
        if waypoints is None or waypoints.lonlat is None or waypoints.projection is None:
            raise ValueError(f"{path}: lat,lon readings need a search grid from a surveyed "
                             f"points file (WGS84 waypoints); give cell,reading rows (cell "
                             f"indices 0..{grid.n_cells - 1})")
    else:
        raise ValueError(f"{path}: the header names {sorted(columns)}; a survey readings file has "
                         f"the columns {','.join(CELL_COLUMNS)} or {','.join(LATLON_COLUMNS)}")
    values = np.empty(len(rows), dtype=bool)
    cells = np.empty(len(rows), dtype=np.int64)
    positions = np.empty((len(rows), 2))
    for i, raw in enumerate(rows):
        line = i + 2  # the header is row 1
        row = {str(k).strip(): v for k, v in raw.items() if k is not None}
        if None in raw or any(v is None for v in row.values()):
            raise ValueError(f"{path}: row {line} has {len(raw.get(None) or []) + len(row)} "
                             f"fields, the header {len(columns)}")
        values[i] = _reading(path, line, row["reading"])
        if latlon:
            positions[i] = (_number(path, line, "lat", row["lat"], 90.0),
                            _number(path, line, "lon", row["lon"], 180.0))
        else:
            cells[i] = _cell(path, line, row["cell"], grid.n_cells)
    if latlon:
        assert waypoints is not None
        cells = _nearest_waypoints(path, positions, waypoints)
    return SurveyPlan(cells, np.full(len(cells), -1, dtype=np.int64), values, str(path))


def _reading(path: Path, line: int, text: str) -> bool:
    value = text.strip()
    if value not in ("0", "1"):
        raise ValueError(f"{path}: row {line}: reading must be 0 or 1, got {text!r}")
    return value == "1"


def _cell(path: Path, line: int, text: str, n: int) -> int:
    try:
        cell = int(text.strip())
    except ValueError:
        raise ValueError(f"{path}: row {line}: cell must be a cell index (an integer "
                         f"0..{n - 1}), got {text!r}") from None
    if not 0 <= cell < n:
        raise ValueError(f"{path}: row {line}: cell {cell} is not a cell of the grid "
                         f"(0..{n - 1})")
    return cell


def _number(path: Path, line: int, field: str, text: str, bound: float) -> float:
    try:
        value = float(text.strip())
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and -bound <= value <= bound):
        raise ValueError(f"{path}: row {line}: {field} must be degrees in [-{bound:g}, {bound:g}], "
                         f"got {text!r}")
    return value


def _nearest_waypoints(path: Path, latlon: np.ndarray, waypoints: WaypointGrid) -> np.ndarray:
    """The waypoint whose footprint (half a spacing either side, in the grid's local plane)
    holds each ``(lat, lon)``; a position outside every footprint is refused by its row."""
    from scipy.spatial import cKDTree

    assert waypoints.projection is not None
    x, y = waypoints.projection.to_local(latlon[:, 1], latlon[:, 0])
    points = np.stack([x, y], axis=1)
    dy, dx = waypoints.spacing
    scale = np.array([dx, dy])
    # Nearest in units of the spacing: the footprint is the unit square around a waypoint.
    _, nearest = cKDTree(waypoints.xy / scale).query(points / scale)
    offset = np.abs(points - waypoints.xy[nearest]) / scale
    outside = (offset > 0.5 + 1e-9).any(axis=1)
    if outside.any():
        i = int(np.argmax(outside))
        metres = float(np.hypot(*(points[i] - waypoints.xy[nearest[i]])))
        raise ValueError(f"{path}: row {i + 2}: lat,lon ({latlon[i, 0]}, {latlon[i, 1]}) is "
                         f"{metres:.1f} m from the nearest waypoint, outside its cell (half a "
                         f"spacing, {dy / 2:g} m x {dx / 2:g} m, either side)")
    return np.asarray(nearest, dtype=np.int64)


def survey_rng(seed: int, stream: tuple[int, ...], block: int) -> np.random.Generator:
    """The survey's own stream of a block: apart from the world's, the search's and the
    particle filters' streams (none of them changes), and the same for every team, so every
    strategy starts from the same survey of the same world."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*stream, block, 3)))


def _p_one(sensor: Any, cells: np.ndarray, states: np.ndarray) -> np.ndarray:
    """``P(reading 1)`` of a world's reading CPD at ``cells`` with the one target in ``states``
    (arrays of one shape; ``states`` may be ``absent``, the last state): a binary detector
    (``1 - fnr`` where the target is, ``fpr`` elsewhere) or a radiation reading."""
    if isinstance(sensor, BinarySensorCPD):
        return np.where(cells == states, 1.0 - sensor.fnr, sensor.fpr)
    shape = np.broadcast_shapes(cells.shape, states.shape)
    location, state = (np.broadcast_to(a, shape).ravel() for a in (cells, states))
    return np.asarray(sensor.p_one([location, state]), dtype=float).reshape(shape)


def world_target_prior(world: TwoTBN) -> np.ndarray | None:
    """``(n+1,)`` the prior of a world's one target if the world draws it as the built-in
    world does (a uniformly random cell with probability ``p_present``, else ``absent``), else
    None (several targets, or a world declared otherwise)."""
    if world.hypothesis is None or len(world.hypothesis.variables) != 1:
        return None
    cpd = world.initial_cpd(world.hypothesis.variables[0])
    if not isinstance(cpd, DistinctCellCPD) or cpd.parents:
        return None
    return np.append(np.full(cpd.n_cells, cpd.p_present / cpd.n_cells), 1.0 - cpd.p_present)


def draw_world_targets(plan: SurveyPlan, world: TwoTBN, sensor: Any, runs: int,
                       rng: np.random.Generator) -> np.ndarray:
    """``(R,)`` each run's true target state drawn from :func:`world_posterior` (one uniform a
    run, by the inverse of the cumulative distribution)."""
    prior = world_target_prior(world)
    assert prior is not None  # build_scenario checked
    cumulative = np.cumsum(world_posterior(plan, prior, sensor))
    states = np.searchsorted(cumulative, rng.random(runs) * cumulative[-1], side="right")
    return np.minimum(states, len(prior) - 1).astype(np.int64)


def world_posterior(plan: SurveyPlan, prior: np.ndarray, sensor: Any) -> np.ndarray:
    """``(n+1,)`` the world's one target given a file's survey readings: its ``prior``
    ``(n+1,)`` times the likelihood of every reading under the world's reading CPD ``sensor``
    (:func:`_p_one`), normalised; what a simulated run's target is drawn from."""
    assert plan.values is not None
    states = np.arange(len(prior))
    p = _p_one(sensor, plan.cells[:, None], states[None, :])  # (S, n+1)
    with np.errstate(divide="ignore"):
        log = np.log(prior) + np.where(plan.values[:, None], np.log(p), np.log1p(-p)).sum(axis=0)
    if not np.isfinite(log.max()):
        raise ValueError(f"{plan.source}: the world's sensor cannot give these readings with any "
                         f"target (each has probability 0)")
    weights = np.exp(log - log.max())
    return weights / weights.sum()


def draw_survey_readings(plan: SurveyPlan, world_sensors: tuple[Any, ...], targets: np.ndarray,
                         rng: np.random.Generator) -> np.ndarray:
    """``(R, S)`` each run's survey readings, drawn from the true world's sensors.

    Parameters
    ----------
    plan:
        The survey flown (each reading's cell and reader).
    world_sensors:
        The world's reading CPD of each drone: a binary detector (``P(1) = 1 - fnr`` where a
        target is in the read cell, ``fpr`` elsewhere) or a radiation reading of one target.
    targets:
        ``(R, T)`` each run's true target cells (-1: absent).
    rng:
        The survey's stream (:func:`survey_rng`); one uniform per run and reading.
    """
    runs, S = len(targets), plan.n_readings
    cells, readers = plan.cells, plan.readers
    p_one = np.empty((runs, S))
    held = (targets[:, None, :] == cells[None, :, None]).any(axis=2)  # (R, S)
    for a, sensor in enumerate(world_sensors):
        mine = np.flatnonzero(readers == a)
        if not mine.size:
            continue
        if isinstance(sensor, BinarySensorCPD):  # any number of targets
            p_one[:, mine] = np.where(held[:, mine], 1.0 - sensor.fnr, sensor.fpr)
        else:  # a radiation reading of the one target (build_scenario checked)
            n = sensor.cells.shape[0]
            source = np.where(targets[:, 0] >= 0, targets[:, 0], n)
            p_one[:, mine] = _p_one(sensor, cells[mine][None, :], source[:, None])
    return rng.random((runs, S)) < p_one


def apply_survey(beliefs: Any, plan: SurveyPlan, values: np.ndarray, agents: int, *,
                 fpr: np.ndarray | None = None, fnr: np.ndarray | None = None) -> None:
    """Condition every agent's belief on the survey's readings.

    ``beliefs`` is a team's batched filter (rows ``r * agents + a``, with the readers' modelled
    rates ``fpr``/``fnr`` per agent, or those given as ``fpr``/``fnr`` ``(A,)``); ``values``
    ``(R, S)`` the readings of each run (or ``(S,)``, the same for every run). A reading with a
    reader is applied with that reader's modelled rates (as a shared reading is); one without
    (a file's) with each agent's own. One vectorised :meth:`update` per reading, in the
    survey's order. A team that keeps one shared belief per run (the search in seconds) passes
    ``agents = 1`` and the drones' rates: a file's readings are then read with the first
    drone's rates.
    """
    fpr = beliefs.fpr if fpr is None else np.asarray(fpr, dtype=float)
    fnr = beliefs.fnr if fnr is None else np.asarray(fnr, dtype=float)
    rows = np.arange(beliefs.runs, dtype=np.int64)
    runs, own = rows // agents, rows % agents
    values = np.asarray(values, dtype=bool)
    per_run = values.ndim == 2
    for s in range(plan.n_readings):
        reader = int(plan.readers[s])
        who = own if reader < 0 else reader
        beliefs.update(rows, np.full(len(rows), plan.cells[s], dtype=np.int64),
                       values[runs, s] if per_run else np.full(len(rows), values[s]),
                       fpr[who], fnr[who])


def survey_posterior(prior: np.ndarray, plan: SurveyPlan, values: np.ndarray, fpr: float,
                     fnr: float) -> np.ndarray:
    """``(n+1,)`` the static target's posterior after the survey readings ``values`` ``(S,)``,
    read with the modelled rates ``fpr``/``fnr`` from ``prior`` ``(n+1,)`` (``absent`` last):
    the search's prior. The static-target filter's update, reading by reading.

    Examples
    --------
    One cell read 1 by a detector of rates 0.2/0.15, from a uniform prior over one cell and
    ``absent``: ``0.85 * 0.5 / (0.85 * 0.5 + 0.2 * 0.5)``.

    >>> plan = SurveyPlan(np.array([0]), np.array([-1]), np.array([True]), "example")
    >>> survey_posterior(np.array([0.5, 0.5]), plan, plan.values, 0.2, 0.15).round(4).tolist()
    [0.8095, 0.1905]
    """
    from rocsafe_dbn.inference import BatchStaticTargetFilter

    filt = BatchStaticTargetFilter(np.asarray(prior, dtype=float)[None, :])
    for cell, value in zip(plan.cells, np.asarray(values, dtype=bool), strict=True):
        filt.update([0], [cell], [value], fpr, fnr)
    return np.asarray(filt.belief([0])[0])
