"""What the API computes, on top of the toolkit's public functions.

Quick requests (measure a scene, grid it, read a drone file) are answered on the request
thread. Plans and searches are *jobs*: :func:`prepare_plan` and :func:`prepare_search`
check a request on the request thread (so bad input is a 4xx at once, never a failed
job), and :func:`execute` runs it in a worker process, writing the export files into the
job's folder and returning the document that ``rocsafe-dbn plan --json`` or ``simulate
--json`` prints.

Every bad value is an :class:`InputError` naming the request field it came from.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rocsafe_dbn.app.schemas import GridBody, PlanBody, SceneBody, SearchBody
from rocsafe_dbn.app.tomlwrite import dumps as toml_dumps
from rocsafe_dbn.spec import DroneFile
from rocsafe_dbn.survey import (
    CRS,
    SurveyPolygon,
    WaypointGrid,
    points_to_geojson,
    polygon_from_geojson,
    waypoint_grid,
)
from rocsafe_dbn.survey.points_io import points_from_geojson

__all__ = [
    "SEARCH_LIMITS",
    "InputError",
    "PlanInputs",
    "SearchLimits",
    "execute",
    "make_grid",
    "measure_scene",
    "plan_exports",
    "prepare_plan",
    "prepare_search",
    "read_drone_file",
    "search_exports",
]

# A depot farther than this from every waypoint is taken for a typing mistake (latitude
# and longitude swapped), as ``rocsafe-dbn plan`` does.
DEPOT_MAX_M = 50_000.0

# Steps of the replayed run kept for the page's belief map (longer runs are subsampled).
REPLAY_FRAMES = 300

# Bins of the TTD histograms.
HISTOGRAM_BINS = 30


class InputError(ValueError):
    """A request value the toolkit refused.

    Attributes
    ----------
    field:
        The request field it came from, dotted (``"drones.1.speed_m_s"``).
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class SearchLimits:
    """What one search job may ask for (a local server shares two cores)."""

    max_runs: int = 100_000
    max_cells: int = 10_000


SEARCH_LIMITS = SearchLimits()


# --- scene and grid ----------------------------------------------------------------------


def _polygon(document: Mapping[str, Any], field: str = "polygon") -> SurveyPolygon:
    try:
        return polygon_from_geojson(document, crs=CRS.WGS84)
    except ValueError as error:
        raise InputError(field, str(error)) from None


def measure_scene(body: SceneBody) -> dict[str, Any]:
    """Area (m^2), perimeter (m, holes included) and vertex count of a WGS84 polygon,
    measured in its local azimuthal-equidistant plane."""
    polygon = _polygon(body.polygon)
    shape = polygon.local_shape
    return {
        "area_m2": float(shape.area),
        "perimeter_m": float(shape.length),
        "vertices": len(polygon.exterior),
    }


def make_grid(body: GridBody, max_points: int) -> dict[str, Any]:
    """The points FeatureCollection of ``rocsafe-dbn grid -o`` for the request."""
    polygon = _polygon(body.polygon)
    dy, dx = body.spacing_m
    try:
        grid = waypoint_grid(polygon, dy, dx, max_points=max_points)
    except ValueError as error:
        raise InputError("spacing_m", str(error)) from None
    return points_to_geojson(grid)


def read_drone_file(text: str) -> dict[str, Any]:
    """The drones of a drone TOML file as the API's drone objects."""
    try:
        parsed = DroneFile.parse(text, source="drone file")
    except ValueError as error:
        raise InputError("toml", str(error)) from None
    drones = []
    for spec, depot in zip(parsed.drones, parsed.depots):
        item: dict[str, Any] = spec.to_dict()
        # JSON has no infinity: no battery limit is null, as in the plan request.
        item["flight_time_s"] = spec.flight_time_s if spec.has_battery_limit else None
        item["depot"] = list(depot) if depot is not None else None
        drones.append(item)
    return {"drones": drones}


# --- plans ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlanInputs:
    """A checked plan request, as the toolkit's objects.

    Attributes
    ----------
    grid:
        The waypoints (WGS84).
    problem:
        Waypoints in local metres, depots and drones.
    polygon:
        The survey polygon to draw on the map, or ``None``.
    depots:
        Per drone, its own depot ``(lat, lon)`` as given, or ``None`` (the shared one).
    """

    grid: WaypointGrid
    problem: Any  # SurveyProblem (imported lazily with the routing package)
    polygon: SurveyPolygon | None
    depots: tuple[tuple[float, float] | None, ...]


def points_grid(document: Mapping[str, Any], field: str = "points") -> WaypointGrid:
    """The waypoint grid of a points FeatureCollection."""
    try:
        return points_from_geojson(document)
    except ValueError as error:
        raise InputError(field, str(error)) from None


def _local(latlon: list[float], grid: WaypointGrid, field: str) -> tuple[float, float]:
    """A ``[lat, lon]`` in the grid's local metres, refused when far from every waypoint."""
    lat, lon = latlon
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise InputError(field, f"must be [lat, lon] in degrees (latitude first), got {latlon}")
    assert grid.projection is not None  # WGS84 grids only reach here
    x, y = grid.projection.to_local(lon, lat)
    far = float(np.hypot(grid.xy[:, 0] - x, grid.xy[:, 1] - y).min())
    if far > DEPOT_MAX_M:
        raise InputError(
            field,
            f"is {far / 1000:.0f} km from the nearest waypoint (more than "
            f"{DEPOT_MAX_M / 1000:.0f} km): give [lat, lon], latitude first",
        )
    return float(x), float(y)


def prepare_plan(body: PlanBody) -> PlanInputs:
    """Check a plan request and build its problem (cheap; the planning is :func:`execute`'s)."""
    from rocsafe_dbn.survey import SurveyProblem, identical_drones

    grid = points_grid(body.points)
    if grid.lonlat is None:
        raise InputError("points", "the app plans WGS84 (lon/lat) points, got planar ones")
    if isinstance(body.drones, int):
        drones = identical_drones(body.drones)
        own: tuple[tuple[float, float] | None, ...] = (None,) * body.drones
    else:
        if not body.drones:
            raise InputError("drones", "give a number of drones or at least one drone object")
        drones = tuple(d.flight() for d in body.drones)  # checked as the request was read
        own = tuple(None if d.depot is None else (d.depot[0], d.depot[1]) for d in body.drones)
    depot = (
        (float(grid.xy[0, 0]), float(grid.xy[0, 1]))
        if body.depot is None
        else _local(body.depot, grid, "depot")
    )
    depots = None
    if any(d is not None for d in own):
        depots = [None if d is None else _local(list(d), grid, f"drones.{k}.depot") for k, d in enumerate(own)]
    if body.backend == "pyvrp" and any(d.has_battery_limit for d in drones):
        raise InputError("backend", "the pyvrp backend does not model battery limits; use auto or ortools")
    # SurveyProblem takes any sequence of points for the depots (typed as it stores them).
    problem = SurveyProblem(grid.xy, np.asarray(depot), drones, depots=depots)  # type: ignore[arg-type]
    polygon = _polygon(body.polygon) if body.polygon is not None else None
    return PlanInputs(grid, problem, polygon, own)


def drone_toml(inputs: PlanInputs) -> str:
    """The fleet as a drone file (``[[drone]]`` tables) that ``rocsafe-dbn plan
    --drone-config`` reads back."""
    tables = []
    for spec, depot in zip(inputs.problem.drones, inputs.depots):
        table: dict[str, Any] = spec.to_dict()
        if depot is not None:
            table["depot"] = list(depot)
        tables.append(table)
    return toml_dumps({"drone": tables})


def _zip_folder(folder: Path, target: Path) -> None:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.iterdir()):
            archive.write(path, path.name)


def _run_plan(payload: Mapping[str, Any], directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    from rocsafe_dbn.survey import Backend, Method, plan_routes, route_export, write_points_csv
    from rocsafe_dbn.survey.maps import write_plan_html

    body = PlanBody.model_validate(payload)
    inputs = prepare_plan(body)
    plan = plan_routes(
        inputs.problem,
        Method(body.method),
        time_limit_s=body.time_limit_s,
        backend=Backend(body.backend),
        seed=body.seed,
    )
    result = plan.to_dict()
    grid, problem = inputs.grid, inputs.problem
    out = directory / "exports"
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(result) + "\n", encoding="utf-8")
    (out / "points.geojson").write_text(json.dumps(points_to_geojson(grid)) + "\n", encoding="utf-8")
    write_points_csv(grid, out / "points.csv")
    route_export.write_routes_geojson(out / "routes.geojson", plan, problem, grid)
    route_export.write_routes_csv(out / "routes.csv", plan, problem, grid)
    with tempfile.TemporaryDirectory(dir=directory) as qgc:
        route_export.write_qgc_plans(qgc, plan, problem, grid, altitude_m=body.altitude_m)
        _zip_folder(Path(qgc), out / "qgc.zip")
    with tempfile.TemporaryDirectory(dir=directory) as wpl:
        route_export.write_wpl_files(wpl, plan, problem, grid, altitude_m=body.altitude_m)
        _zip_folder(Path(wpl), out / "wpl.zip")
    write_plan_html(out / "map.html", plan, problem, grid, inputs.polygon)
    (out / "drones.toml").write_text(drone_toml(inputs), encoding="utf-8")
    if inputs.polygon is not None:
        from rocsafe_dbn.survey import polygon_to_geojson

        (out / "polygon.geojson").write_text(
            json.dumps(polygon_to_geojson(inputs.polygon)) + "\n", encoding="utf-8"
        )
    return result, {}


def plan_exports(has_polygon: bool) -> list[str]:
    """The export files of a plan job."""
    names = ["plan.json", "points.geojson", "points.csv", "routes.geojson", "routes.csv",
             "qgc.zip", "wpl.zip", "map.html", "drones.toml"]
    return names + (["polygon.geojson"] if has_polygon else [])


# --- searches ------------------------------------------------------------------------------


def prepare_search(body: SearchBody, limits: SearchLimits = SEARCH_LIMITS):
    """The experiment configuration of a search request (checked as the request was read),
    within this server's limits.

    With ``points``, the search runs on the surveyed grid (its cells are the configuration's
    ``[grid] cells``, see :class:`~rocsafe_dbn.app.schemas.SearchBody`); a configuration that
    gives another grid of its own is refused.

    Returns
    -------
    rocsafe_dbn.spec.ExperimentSpec
    """
    config = body.config
    if body.points is not None:
        surveyed = tuple(tuple(cell) for cell in points_grid(body.points).cells.tolist())
        if config.grid.cells != surveyed:
            raise InputError("config.grid", "give either points (search the surveyed grid) or "
                             "[grid] in the configuration, not both")
    if config.run.runs > limits.max_runs:
        raise InputError("config.run.runs", f"must be at most {limits.max_runs} on this server, "
                         f"got {config.run.runs}")
    cells = len(_cells(config))
    if cells > limits.max_cells:
        raise InputError("config.grid", f"the search grid has {cells} cells; this server allows at "
                         f"most {limits.max_cells}")
    return config


def _cells(config) -> list[list[int]]:
    """The ``(row, col)`` of every search cell, in the engine's cell order."""
    listed = getattr(config.grid, "cells", None)
    if listed:
        return [list(map(int, c)) for c in listed]
    rows, cols = config.grid.rows, config.grid.cols
    return [[r, c] for r in range(rows) for c in range(cols)]


def _histogram(ttd: np.ndarray) -> dict[str, list]:
    values = np.asarray(ttd, dtype=float)
    counts, edges = np.histogram(values, bins=min(HISTOGRAM_BINS, max(1, len(np.unique(values)))))
    return {"edges": edges.tolist(), "counts": counts.tolist()}


def _replay(scenario, team) -> dict[str, Any] | None:
    """Agent 0's belief at every step of one run of ``team`` of the built ``scenario`` (block 0,
    a run of its own), until it stopped.

    Returns ``None`` for the occupancy method, whose engine takes no observer.
    """
    from rocsafe_dbn.simulation import TargetMethod, run_block

    if scenario.method is TargetMethod.OCCUPANCY:
        return None
    frames: list[np.ndarray] = []
    steps: list[int] = []
    active: list[bool] = []
    positions: list[list[int]] = []

    def observe(view) -> None:
        # Every step up to and including the one at which agent 0 stopped.
        if steps and not active[-1]:
            return
        steps.append(int(view.step))
        active.append(bool(view.active[0, 0]))
        frames.append(np.array(view.beliefs.belief(np.array([0]))[0], dtype=float))
        positions.append([int(c) for c in view.positions[0]])

    block = run_block(scenario, team, 0, 1, observer=observe)
    kept = np.arange(len(frames))
    if len(frames) > REPLAY_FRAMES:
        kept = np.unique(np.linspace(0, len(frames) - 1, REPLAY_FRAMES).round().astype(int))
    beliefs = np.array([frames[i] for i in kept])
    return {
        "strategy": team.label,
        "steps": [steps[i] for i in kept],
        # Cells' beliefs (the last entry of each belief is "absent"), 4 significant digits.
        "belief": [[float(f"{v:.4g}") for v in row[:-1]] for row in beliefs],
        # The largest cell belief of the whole run (kept frames or not): the map's fixed scale.
        "belief_max": float(f"{max(float(f[:-1].max()) for f in frames):.4g}"),
        "presence": (1.0 - beliefs[:, -1]).round(6).tolist(),
        # Every agent's cell at each kept step (agent 0's belief is the one drawn).
        "positions": [positions[i] for i in kept],
        "targets": block.targets[0].tolist(),
        "found": [int(c) for c in block.agent_found[0, 0] if c >= 0],
        "ttd": int(block.agent_ttd[0, 0]),  # agent 0's own time to decision
    }


def _run_search(payload: Mapping[str, Any], directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    from rocsafe_dbn.simulation import run_experiment
    from rocsafe_dbn.simulation.scenario import build_scenario

    body = SearchBody.model_validate(payload)
    config = prepare_search(body)
    scenario = build_scenario(config)  # built once: the experiment and the replays share it
    # The result store doubles as the progress meter: one file per finished block.
    store = directory / "store"
    result = run_experiment(scenario, out=store, workers=1, progress=False)
    document = {"results": [s.to_json() for s in result.summaries]}
    out = directory / "exports"
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    (out / "search.toml").write_text(toml_dumps(config.to_dict()), encoding="utf-8")
    if body.points is not None:
        (out / "points.geojson").write_text(json.dumps(body.points) + "\n", encoding="utf-8")
    shutil.rmtree(store, ignore_errors=True)
    view = {
        "cells": _cells(config),
        "histograms": [
            {"strategy": rec.label, **_histogram(rec.arrays["ttd"])} for rec in result.records
        ],
        "replays": [r for r in (_replay(scenario, team) for team in scenario.teams) if r is not None],
        "thresholds": _thresholds(config),
    }
    return document, view


def _thresholds(config) -> dict[str, Any]:
    """The belief in presence at which the first SPRT of a run stops (the page draws them).

    Wald's bounds ``A = (1 - beta) / alpha`` and ``B = beta / (1 - alpha)`` are on the
    posterior odds for the ``posterior`` statistic; the ``likelihood`` statistic is the
    posterior odds over the prior odds, so its bounds on the odds are ``A`` and ``B``
    times the prior odds.
    """
    from rocsafe_dbn.sprt import Statistic

    alpha, beta = config.sprt.alpha, config.sprt.beta
    p = config.model.p_present
    scale = p / (1 - p) if config.sprt.statistic is Statistic.LIKELIHOOD else 1.0
    upper, lower = scale * (1 - beta) / alpha, scale * beta / (1 - alpha)
    return {"upper": upper / (1 + upper), "lower": lower / (1 + lower),
            "statistic": config.sprt.statistic.value}


def search_blocks(config) -> int:
    """How many blocks the search job simulates (its progress is blocks stored / this)."""
    from rocsafe_dbn.simulation import teams

    per_team = math.ceil(config.run.runs / config.run.block_size)
    return len(teams(config)) * per_team


def search_exports(has_points: bool) -> list[str]:
    """The export files of a search job."""
    return ["results.json", "search.toml"] + (["points.geojson"] if has_points else [])


# --- the worker-process entry point ----------------------------------------------------------


def execute(kind: str, payload: Mapping[str, Any], directory: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run one job: ``kind`` ``"plan"`` or ``"search"`` on a request body already checked by
    :func:`prepare_plan` / :func:`prepare_search`.

    Returns
    -------
    (result, view)
        ``result``: the document ``rocsafe-dbn plan --json`` / ``simulate --json`` prints;
        ``view``: what the page draws besides (histograms, the replayed belief), JSON-ready.
    """
    runners = {"plan": _run_plan, "search": _run_search}
    return runners[kind](payload, Path(directory))
