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
from typing import TYPE_CHECKING, Any

import numpy as np

from rocsafe_dbn.app.schemas import (
    MAX_DRONES,
    MAX_SEED,
    GridBody,
    InputError,
    PlanBody,
    ReplanBody,
    SceneBody,
    SearchBody,
)
from rocsafe_dbn.app.tomlwrite import dumps as toml_dumps
from rocsafe_dbn.spec import DroneFile, ExperimentSpec
from rocsafe_dbn.spec.experiment import MODEL_BUILDER_KEYS
from rocsafe_dbn.survey import (
    CRS,
    SurveyPolygon,
    WaypointGrid,
    points_to_geojson,
    polygon_from_geojson,
    waypoint_grid,
)
from rocsafe_dbn.survey.grid import DEPOT_MAX_M, nearest_waypoint
from rocsafe_dbn.survey.points_io import points_from_geojson

if TYPE_CHECKING:  # the simulation package is imported when a search runs
    from rocsafe_dbn.simulation.run_trace import RunTrace

__all__ = [
    "PLAN_LIMITS",
    "SEARCH_LIMITS",
    "InputError",
    "PlanInputs",
    "PlanLimits",
    "SearchLimits",
    "check_request",
    "execute",
    "make_grid",
    "measure_scene",
    "plan_exports",
    "prepare_plan",
    "prepare_search",
    "read_drone_file",
    "read_result",
    "read_view",
    "replay_page",
    "search_drones",
    "search_exports",
]


# Steps of the replayed run kept for the page's belief map (longer runs are thinned): the
# experiment's trace of its run 0 keeps as many (simulation.run_trace.TRACE_FRAMES).
REPLAY_FRAMES = 300

# Numbers of belief in one page of a replay (a page is whole frames; at least one).
REPLAY_PAGE_VALUES = 200_000

# Bins of the TTD histograms.
HISTOGRAM_BINS = 30


@dataclass(frozen=True)
class SearchLimits:
    """What one search job may ask for (a local server shares two cores).

    Attributes
    ----------
    max_runs, max_cells, max_steps, max_agents, max_targets, max_particles:
        Upper bounds on ``[run] runs``, the grid's cells, ``[run] max_steps``, the agents
        (``[search] agents`` or ``[[agent]]`` tables), ``[search] targets`` /
        ``max_targets`` and ``[model] particles``.
    max_memory_gib:
        Estimated memory of the experiment (the toolkit's estimate, before anything is built).
    """

    max_runs: int = 100_000
    max_cells: int = 10_000
    max_steps: int = 100_000
    max_agents: int = 20
    max_targets: int = 100
    max_particles: int = 10_000
    max_memory_gib: float = 2.0


SEARCH_LIMITS = SearchLimits()


@dataclass(frozen=True)
class PlanLimits:
    """What one plan job may ask for.

    Attributes
    ----------
    max_points:
        Waypoints of a plan (counted before the points are read).
    max_memory_gib:
        Estimated memory of the planner: its distance matrices and the solver's tables grow
        with the square of the waypoints and depots (:data:`PLAN_PAIR_BYTES` per pair).
    """

    max_points: int = 20_000
    max_memory_gib: float = 1.0


PLAN_LIMITS = PlanLimits()

# Bytes per (waypoint or depot) pair a plan holds at its peak: measured 3.4 GB for 10,201
# points with OR-Tools (33 bytes a pair), rounded up.
PLAN_PAIR_BYTES = 40

GIB = 1024**3

# A job's worker checks its request again (to build it) against no limit of its own: the
# server's, which may differ from the defaults, were checked when the job was accepted.
_WORKER_PLAN_LIMITS = PlanLimits(max_points=2**62, max_memory_gib=1e12)
_WORKER_SEARCH_LIMITS = SearchLimits(max_runs=2**62, max_cells=2**62, max_steps=2**62, max_agents=2**62,
                                     max_targets=2**62, max_particles=2**62, max_memory_gib=1e12)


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
    except RecursionError:
        raise InputError("toml", "the drone file is nested too deeply to read; a drone file is "
                         "[[drone]] tables of numbers") from None
    if len(parsed.drones) > MAX_DRONES:
        raise InputError("toml", f"the drone file has {len(parsed.drones)} drones; a plan takes at "
                         f"most {MAX_DRONES}")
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
    _, far, xy = nearest_waypoint(grid, lat, lon)
    if far > DEPOT_MAX_M:
        raise InputError(
            field,
            f"is {far / 1000:.0f} km from the nearest waypoint (more than "
            f"{DEPOT_MAX_M / 1000:.0f} km): give [lat, lon], latitude first",
        )
    return xy


def _count_points(document: Mapping[str, Any], limits: PlanLimits, drones: int) -> None:
    """Refuse a points document over the limits by counting its features (nothing is read)."""
    features = document.get("features")
    n = len(features) if isinstance(features, list) else 0
    if n > limits.max_points:
        raise InputError("points", f"{n} waypoints; this server plans at most {limits.max_points}")
    need = PLAN_PAIR_BYTES * (n + drones + 1) ** 2
    if need > limits.max_memory_gib * GIB:
        raise InputError(
            "points",
            f"planning {n} waypoints for {drones} drone(s) needs about {need / GIB:.3g} GiB of memory "
            f"(the planner's tables grow with the square of the waypoints), above this server's "
            f"{limits.max_memory_gib:g} GiB; plan a coarser grid or split the area",
        )


def prepare_plan(body: PlanBody, limits: PlanLimits = PLAN_LIMITS) -> PlanInputs:
    """Check a plan request and build its problem (cheap; the planning is :func:`execute`'s).

    The waypoints are counted and the planner's memory estimated before any is read; a fleet
    that cannot reach a waypoint and come back on a full battery is refused here too.
    """
    from rocsafe_dbn.survey import SurveyProblem, identical_drones
    from rocsafe_dbn.survey.drones import at_altitude

    _count_points(body.points, limits, body.drones if isinstance(body.drones, int) else len(body.drones))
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
    # The missions' altitude is the one the sorties are timed at (take-off and landing).
    drones = at_altitude(drones, body.altitude_m)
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
    try:
        problem = SurveyProblem(grid.xy, np.asarray(depot), drones, depots=depots)  # type: ignore[arg-type]
    except ValueError as error:
        raise InputError("drones", str(error)) from None
    if problem.has_battery_limits:
        from rocsafe_dbn.survey.routing import lower_bound

        try:  # the bound refuses a waypoint that no drone can reach and come back from
            lower_bound(problem)
        except ValueError as error:
            raise InputError("drones", str(error)) from None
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
    inputs = prepare_plan(body, _WORKER_PLAN_LIMITS)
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


def prepare_replan_request(body: ReplanBody, limits: PlanLimits = PLAN_LIMITS):
    """Check a re-plan request and build its instance (cheap; the planning is :func:`execute`'s).

    Returns
    -------
    tuple
        ``(PlanInputs, ReplanStart)``: the first plan's inputs and the re-plan instance.
    """
    from rocsafe_dbn.survey.replan import ReplanError, prepare_replan, read_plan_document

    inputs = prepare_plan(body, limits)
    grid = inputs.grid
    try:
        flown = read_plan_document(body.plan, inputs.problem, "plan")
        at = None
        if body.at is not None:
            at = [None if p is None else _local(p, grid, f"at.{j}") for j, p in enumerate(body.at)]
        start = prepare_replan(flown.problem_for(inputs.problem), flown.routes, flown.done | set(body.done),
                               flown.lost | set(body.lost), at, body.charge)
    except ReplanError as error:
        raise InputError(error.key, str(error)) from None
    if body.backend == "ortools" and start.sub.starts_late:
        raise InputError("backend", "the ortools backend does not model drones still flying home; use auto")
    if start.sub.has_battery_limits:
        from rocsafe_dbn.survey.routing import lower_bound

        try:  # a waypoint no drone left can reach and come back from
            lower_bound(start.sub)
        except ValueError as error:
            raise InputError("lost", str(error)) from None
    return inputs, start


def _run_replan(payload: Mapping[str, Any], directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    from rocsafe_dbn.survey import Backend, Method, route_export
    from rocsafe_dbn.survey.replan import solve_replan

    body = ReplanBody.model_validate(payload)
    inputs, start = prepare_replan_request(body, _WORKER_PLAN_LIMITS)
    result = solve_replan(start, Method(body.method), time_limit_s=body.time_limit_s,
                          backend=Backend(body.backend), seed=body.seed)
    document = result.to_dict(inputs.grid)
    plan, problem, grid = result.plan, result.problem, inputs.grid
    out = directory / "exports"
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(document) + "\n", encoding="utf-8")
    (out / "points.geojson").write_text(json.dumps(points_to_geojson(grid)) + "\n", encoding="utf-8")
    route_export.write_routes_geojson(out / "routes.geojson", plan, problem, grid)
    route_export.write_routes_csv(out / "routes.csv", plan, problem, grid)
    for name, write in (("qgc", route_export.write_qgc_plans), ("wpl", route_export.write_wpl_files)):
        with tempfile.TemporaryDirectory(dir=directory) as folder:
            write(folder, plan, problem, grid, altitude_m=body.altitude_m)
            _zip_folder(Path(folder), out / f"{name}.zip")
    return document, {}


def replan_exports() -> list[str]:
    """The export files of a re-plan job."""
    return ["plan.json", "points.geojson", "routes.geojson", "routes.csv", "qgc.zip", "wpl.zip"]


def plan_exports(has_polygon: bool) -> list[str]:
    """The export files of a plan job."""
    names = ["plan.json", "points.geojson", "points.csv", "routes.geojson", "routes.csv",
             "qgc.zip", "wpl.zip", "map.html", "drones.toml"]
    return names + (["polygon.geojson"] if has_polygon else [])


# --- searches ------------------------------------------------------------------------------

# Integer keys of a configuration with their server limit (``SearchLimits`` attribute).
_CAPPED_KEYS = (
    ("run", "runs", "max_runs"),
    ("run", "max_steps", "max_steps"),
    ("search", "agents", "max_agents"),
    ("search", "targets", "max_targets"),
    ("search", "max_targets", "max_targets"),
    ("model", "particles", "max_particles"),
)

# Strategies one search may compare (each is a team simulated in full).
MAX_STRATEGIES = 32

# Uploaded declared models: request field -> the configuration section that names its file.
_MODEL_UPLOADS = {"model": "model", "world": "world"}


def _config_error(error: ValueError) -> InputError:
    return InputError("config", str(error))


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_sizes(data: Mapping[str, Any], limits: SearchLimits) -> None:
    """Refuse a configuration over the server's limits from its raw values (nothing built).

    Only integers are compared here; any other type is left to the configuration's own
    checks, which name the key and the type expected.
    """
    for section, key, limit_name in _CAPPED_KEYS:
        table = data.get(section)
        value = table.get(key) if isinstance(table, dict) else None
        limit = getattr(limits, limit_name)
        if _is_int(value) and value > limit:
            raise InputError(f"config.{section}.{key}", f"must be at most {limit} on this server, got {value}")
    run = data.get("run")
    seed = run.get("seed") if isinstance(run, dict) else None
    if isinstance(seed, int) and not isinstance(seed, bool) and not 0 <= seed <= MAX_SEED:
        raise InputError("config.run.seed", f"must be a non-negative integer of at most {MAX_SEED} (2**63 - 1), got {seed}")
    drones = data.get("drone")
    if isinstance(drones, list) and len(drones) > limits.max_agents:
        raise InputError("config.drone", f"{len(drones)} [[drone]] tables; this server allows at "
                         f"most {limits.max_agents} agents")
    agents = data.get("agent")
    if isinstance(agents, list) and len(agents) > limits.max_agents:
        raise InputError("config.agent", f"{len(agents)} [[agent]] tables; this server allows at most "
                         f"{limits.max_agents}")
    strategies = (data.get("search") or {}).get("strategy") if isinstance(data.get("search"), dict) else None
    if isinstance(strategies, list) and len(strategies) > MAX_STRATEGIES:
        raise InputError("config.search.strategy", f"{len(strategies)} strategies; a search compares "
                         f"at most {MAX_STRATEGIES}")
    grid = data.get("grid")
    if isinstance(grid, dict):
        cells = grid.get("cells")
        if isinstance(cells, list):
            n, shape = len(cells), f"{len(cells)} cells"
        else:
            rows, cols = grid.get("rows", 10), grid.get("cols", 10)
            n = rows * cols if _is_int(rows) and _is_int(cols) and rows > 0 and cols > 0 else 0
            shape = f"{rows} x {cols} = {n} cells"
        if n > limits.max_cells:
            raise InputError("config.grid", f"the search grid has {shape}; this server allows at "
                             f"most {limits.max_cells}")


def _refuse_files(data: Mapping[str, Any]) -> None:
    # The API opens no path a client names: the answer is the same whether it exists or not.
    for section in ("model", "world"):
        table = data.get(section)
        if isinstance(table, dict) and "file" in table:
            raise InputError(
                f"config.{section}.file",
                f"the server opens no file a request names; send the declared model itself as the "
                f"request's {section!r} (the JSON object `TwoTBN.save` writes) and leave out "
                f"[{section}] file",
            )
    grid = data.get("grid")
    if isinstance(grid, dict) and "points" in grid:
        raise InputError("config.grid.points", "the server opens no file a request names; send the "
                         "points FeatureCollection itself as the request's 'points' and leave out "
                         "[grid] points")
    survey = data.get("survey")
    if isinstance(survey, dict) and "readings" in survey:
        raise InputError("config.survey.readings", "the server opens no file a request names; "
                         "[survey] readings is for a configuration file on this machine "
                         "(rocsafe-dbn simulate)")


def check_request(data: Mapping[str, Any], limits: SearchLimits = SEARCH_LIMITS) -> None:
    """Refuse a search request over the limits, or naming a model file, from its raw values.

    Called on the request as read (:class:`~rocsafe_dbn.app.schemas.SearchBody`), before its
    configuration is validated: that validation would open a ``[model] file`` it names, and
    the surveyed grid's points are read only once they are counted.
    """
    config = data.get("config")
    if isinstance(config, dict):
        _refuse_files(config)
        _check_sizes(config, limits)
        for name, section in _MODEL_UPLOADS.items():
            table = config.get(section)
            given = [k for k in MODEL_BUILDER_KEYS[section] if isinstance(table, dict) and k in table]
            if data.get(name) is not None and given:
                raise InputError(f"config.{section}", f"the request's {name!r} declares the whole "
                                 f"model; remove {', '.join(repr(k) for k in given)} (or the model)")
    _count_cells(data.get("points"), limits)
    _check_fleet(data, limits)


def _check_fleet(data: Mapping[str, Any], limits: SearchLimits) -> None:
    """Refuse a planned fleet the search cannot fly: without the surveyed grid, beside a
    configuration's own drones or spacing, or over the server's agents."""
    drones = data.get("drones")
    if drones is None:
        return
    if not isinstance(data.get("points"), dict):
        raise InputError("drones", "the planned drones fly the surveyed grid: give its points too")
    config = data.get("config")
    grid = config.get("grid") if isinstance(config, dict) else None
    if isinstance(config, dict) and "drone" in config:
        raise InputError("config.drone", "give either drones (the planned fleet) or [[drone]] "
                         "tables in the configuration, not both")
    if isinstance(grid, dict) and "spacing_m" in grid:
        raise InputError("config.grid.spacing_m", "the planned fleet flies the surveyed grid at "
                         "its own spacing; leave out [grid] spacing_m")
    if isinstance(drones, list) and len(drones) > limits.max_agents:
        raise InputError("drones", f"{len(drones)} drones; this server searches with at most "
                         f"{limits.max_agents} agents")


def search_drones(data: Mapping[str, Any], grid: WaypointGrid) -> list[dict[str, Any]]:
    """The ``[[drone]]`` tables of a search request's planned fleet on the surveyed grid.

    Each drone keeps its flight keys (at the request's ``altitude_m``, the plan's, when given)
    and takes off from the surveyed cell nearest its depot: its own ``depot``, else the
    request's shared ``depot``, else waypoint 0 (as the plan's depots). A drone object that is
    not valid is refused, naming it and its key.
    """
    from pydantic import ValidationError

    from rocsafe_dbn.spec import DroneTable
    from rocsafe_dbn.spec.drones import describe

    altitude = data.get("altitude_m")
    tables: list[dict[str, Any]] = []
    for k, drone in enumerate(data["drones"]):
        try:
            spec = DroneTable.model_validate(drone)
        except ValidationError as error:
            raise InputError(f"drones.{k}", describe(error.errors()[0])) from None
        flight = spec.flight().to_dict()
        if isinstance(altitude, int | float) and not isinstance(altitude, bool):
            flight["altitude_m"] = altitude
        where: Any = data.get("depot")
        field = "depot"
        if spec.depot is not None:
            where, field = list(spec.depot), f"drones.{k}.depot"
        depot = 0
        if isinstance(where, list) and len(where) == 2 and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in where):
            x, y = _local(where, grid, field)
            depot = int(np.argmin(np.hypot(grid.xy[:, 0] - x, grid.xy[:, 1] - y)))
        tables.append({**flight, "depot": depot})
    return tables


def _count_cells(points: Any, limits: SearchLimits) -> None:
    """Refuse a surveyed grid over the limits by counting its features (nothing is read)."""
    features = points.get("features") if isinstance(points, dict) else None
    if isinstance(features, list) and len(features) > limits.max_cells:
        raise InputError("points", f"{len(features)} waypoints; this server searches at most "
                         f"{limits.max_cells} cells")


def _write_uploads(body: SearchBody, data: dict[str, Any], uploads: Path | None) -> None:
    """Write the request's declared models as ``<uploads>/<name>.json`` and name them as the
    configuration's ``[model] file`` / ``[world] file`` (in place of the builder keys)."""
    from rocsafe_dbn.models.network import TwoTBN

    for name, section in _MODEL_UPLOADS.items():
        document = getattr(body, name)
        if document is None:
            continue
        try:
            TwoTBN.from_dict(document)
        except RecursionError:
            raise InputError(name, "the model is nested too deeply to read") from None
        except (ValueError, KeyError, TypeError, AttributeError) as error:
            raise InputError(name, f"not a declared model ({type(error).__name__}: {error})") from None
        if uploads is None:
            raise InputError(name, "a declared model needs a folder to be written to")
        path = uploads / f"{name}.json"
        path.write_text(json.dumps(document), encoding="utf-8")
        table = {k: v for k, v in data[section].items() if k not in MODEL_BUILDER_KEYS[section]}
        data[section] = {**table, "file": str(path)}


def prepare_search(body: SearchBody, limits: SearchLimits = SEARCH_LIMITS, uploads: Path | None = None):
    """The experiment configuration of a search request (checked as the request was read),
    within this server's limits.

    With ``points``, the search runs on the surveyed grid (its cells are the configuration's
    ``[grid] cells``, see :class:`~rocsafe_dbn.app.schemas.SearchBody`); a configuration that
    gives another grid of its own is refused. Sizes are checked from the values before
    anything is built; a declared model comes as the request's ``model`` or ``world``, written
    into ``uploads`` and named as the configuration's ``[model] file`` / ``[world] file``.

    Returns
    -------
    rocsafe_dbn.spec.ExperimentSpec
    """
    from rocsafe_dbn.simulation.limits import Limits, SizeLimitError, check_size

    config = body.config
    data = config.to_dict()
    # The request was checked against the default limits as it was read; these are the server's.
    _check_sizes(data, limits)
    _count_cells(body.points, limits)
    if body.points is not None:
        surveyed = tuple(tuple(cell) for cell in points_grid(body.points).cells.tolist())
        if config.grid.cells != surveyed:
            raise InputError("config.grid", "give either points (search the surveyed grid) or "
                             "[grid] in the configuration, not both")
    if body.model is not None or body.world is not None:
        _write_uploads(body, data, uploads)
        try:
            config = ExperimentSpec.from_dict(data)
        except ValueError as error:
            raise _config_error(error) from None
    try:
        check_size(config, Limits(max_cells=limits.max_cells, max_memory_gib=limits.max_memory_gib))
    except SizeLimitError as error:
        # The toolkit's message names the command-line options; the server's limits are fixed.
        reason = str(error).split("; ")[0]
        raise InputError("config", f"{reason}; this server allows {limits.max_memory_gib:g} GiB "
                         f"and {limits.max_cells} cells") from None
    # Every check between keys and models (model files against the team, grids that differ,
    # what the engine cannot run) is the scenario builder's: run it before the job is queued,
    # so that a contradiction is a 422 now, not a failed job later.
    from rocsafe_dbn.simulation.scenario import build_scenario

    try:
        build_scenario(config)
    except ValueError as error:
        raise _config_error(error) from None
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


class _RunZeroStopped(Exception):
    """Raised by :class:`_FirstRun` to end a replayed block once run 0 has stopped."""


class _FirstRun:
    """Observer of block 0 recording run 0 as the engine's
    :class:`~rocsafe_dbn.simulation.run_trace.RunTraceRecorder` does (agent 0's belief thinned
    to at most :data:`REPLAY_FRAMES` frames, every agent's cell, the largest cell belief; an
    observer sees no readings). At run 0's last step it raises :class:`_RunZeroStopped`: the
    rest of the block is not needed. Used only where the experiment has no trace of its run 0
    (its block 0 was loaded from a store)."""

    def __init__(self) -> None:
        from rocsafe_dbn.simulation.run_trace import RunTraceRecorder

        self.recorder = RunTraceRecorder(REPLAY_FRAMES)

    def __call__(self, view) -> None:
        if self.recorder.stopped:
            return
        self.recorder.record(int(view.step), view.beliefs.belief(np.array([0]))[0],
                             view.positions[0], None, bool(view.active[0, 0]))
        if self.recorder.stopped:
            raise _RunZeroStopped

    @property
    def belief_max(self) -> float:
        return self.recorder.belief_max

    def trace(self) -> RunTrace:
        return self.recorder.result()

    def result(self) -> tuple[list[int], np.ndarray]:
        """The kept steps and agent 0's belief at each."""
        trace = self.recorder.result()
        return trace.steps.tolist(), trace.beliefs

    def cells(self) -> list[list[int]]:
        """Every agent's cell at each kept step."""
        return self.recorder.result().kept_cells().tolist()


def _rerun_first_run(scenario, team, runs: int) -> RunTrace:
    """Run 0 of block 0 simulated again (on the vectorised loop, which gives the compiled
    kernel's runs for a static target), cut short at run 0's last step."""
    from rocsafe_dbn.simulation import run_block

    observer = _FirstRun()
    try:
        run_block(scenario, team, 0, runs, observer=observer)
    except _RunZeroStopped:
        pass
    return observer.trace()


def _replay(label: str, trace: RunTrace, arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The page's replay of run 0 from its trace; its outcome (time to decision, targets,
    cells found) from the experiment's records."""
    return {
        "strategy": label,
        "steps": trace.steps.tolist(),
        "frames": trace.beliefs,
        # Every agent's cell at each kept step (agent 0's belief is the one drawn).
        "positions": trace.kept_cells().tolist(),
        # The largest cell belief of the whole run: the map's fixed colour scale.
        "belief_max": float(f"{trace.belief_max:.4g}"),
        "targets": arrays["targets"][0].tolist(),
        "found": [int(c) for c in arrays["agent_found"][0, 0] if c >= 0],
        "ttd": int(arrays["agent_ttd"][0, 0]),  # agent 0's own time to decision
    }


def _search(config, store: Path) -> tuple[Any, list[dict[str, Any] | None]]:
    """Run the experiment, and the page's replay of its run 0.

    The experiment runs as ``rocsafe-dbn simulate`` runs it, and records its run 0 of block 0
    step by step as it goes (``first_run_trace``, on whichever loop ran the block): the
    replay is that trace, so nothing is simulated twice. Only a block 0 loaded from a store
    (no trace) is simulated again, cut short at run 0's last step.

    Returns
    -------
    (ExperimentResult, replays)
        ``replays``: per team, run 0's frames (``None`` for the occupancy method, which
        records no trace).
    """
    from rocsafe_dbn.simulation import TargetMethod, run_experiment
    from rocsafe_dbn.simulation.engine import block_sizes
    from rocsafe_dbn.simulation.scenario import build_scenario

    scenario = build_scenario(config)  # built once: the experiment and any replay share it
    result = run_experiment(scenario, out=store, workers=1, progress=False, first_run_trace=True)
    first_runs = block_sizes(config.run.runs, config.run.block_size)[0]
    records = {rec.label: rec for rec in result.records}
    replays: list[dict[str, Any] | None] = []
    for team, trace in zip(scenario.teams, result.first_runs, strict=True):
        if scenario.method is TargetMethod.OCCUPANCY:
            replays.append(None)
            continue
        if scenario.scene is not None:  # the timed loop records no trace: its own replay
            replays.append(_timed_replay(scenario, team, first_runs, records[team.label].arrays))
            continue
        if trace is None:
            trace = _rerun_first_run(scenario, team, first_runs)
        replays.append(_replay(team.label, trace, records[team.label].arrays))
    return result, replays


def _timed_replay(scenario, team, runs: int,
                  arrays: Mapping[str, np.ndarray]) -> dict[str, Any] | None:
    """Run 0 of a search in seconds, for the page's belief map.

    Block 0 is simulated again on the timed loop with an observer that keeps run 0's readings
    (the clock, the drone, the cell, the value), and the team's belief is filtered again from
    them: the prior, each reading with its drone's sensor, a cell the SPRT accepted excluded
    before the next (the sequential method). Frames are the belief after a reading, as the
    SPRT tested it, thinned evenly to at most :data:`REPLAY_FRAMES` (the last always kept);
    each drone is drawn over the cell of its last reading (its depot before the first). A
    search that flies the survey first (``[survey] first``) starts from the survey's posterior,
    which its readings alone do not give: it has no replay (None).
    """
    from rocsafe_dbn.inference import BatchStaticTargetFilter
    from rocsafe_dbn.simulation.engine import agent_priors
    from rocsafe_dbn.simulation.timed import TimedEvent, run_timed_block
    from rocsafe_dbn.sprt import Decision

    if scenario.survey is not None:
        return None
    events: list[tuple[float, int, int, int]] = []

    def observe(event: TimedEvent) -> None:
        mine = np.flatnonzero(event.runs == 0)
        if mine.size:
            i = int(mine[0])
            events.append((float(event.times[i]), int(event.drones[i]), int(event.cells[i]),
                           int(event.values[i])))

    run_timed_block(scenario, team, 0, runs, observer=observe)
    models = scenario.models_of(team)
    targets = np.asarray(arrays["targets"][:1])
    filt = BatchStaticTargetFilter(agent_priors(scenario.prior, models, targets)[:1])
    sensors = models.agent_sensors()
    fpr = np.array([s.fpr for s in sensors if s is not None])
    fnr = np.array([s.fnr for s in sensors if s is not None])
    assert scenario.scene is not None
    where = [int(c) for c in scenario.scene.depots]
    keep = set(np.linspace(0, len(events) - 1, min(len(events), REPLAY_FRAMES)).round().astype(int).tolist())
    steps: list[int] = []
    times: list[float] = []
    frames: list[np.ndarray] = []
    positions: list[list[int]] = []
    belief_max, found, row = 0.0, 0, np.array([0])
    for k, (at, drone, cell, value) in enumerate(events):
        filt.update(row, np.array([cell]), np.array([value]), fpr[[drone]], fnr[[drone]])
        where[drone] = cell
        belief = filt.belief(row)[0]
        belief_max = max(belief_max, float(belief[:-1].max()))
        if k in keep:
            steps.append(k + 1)
            times.append(round(at, 3))
            frames.append(belief.copy())
            positions.append(list(where))
        decision = scenario.sprt.decide(scenario.sprt.log_statistic(*filt.log_joints(row),
                                                                    filt.prior_log_odds))
        if np.atleast_1d(decision)[0] == Decision.PRESENT:
            found += 1
            if found < scenario.target_limit:  # no target there: search again
                filt.exclude(row, filt.most_probable_cells(row))
    if not frames:
        return None
    return {
        "strategy": team.label,
        "steps": steps,
        "times_s": times,
        "frames": np.array(frames),
        "positions": positions,
        "belief_max": float(f"{belief_max:.4g}"),
        "targets": arrays["targets"][0].tolist(),
        "found": [int(c) for c in arrays["agent_found"][0, 0] if c >= 0],
        "ttd": int(arrays["agent_ttd"][0, 0]),
    }


def _run_search(payload: Mapping[str, Any], directory: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    body = SearchBody.model_validate(payload, context={"limits": _WORKER_SEARCH_LIMITS})
    config = prepare_search(body, _WORKER_SEARCH_LIMITS, uploads=directory)
    # The result store doubles as the progress meter: one file per finished block.
    store = directory / "store"
    result, replays = _search(config, store)
    # As ``rocsafe-dbn simulate --json`` prints it: the results and which loop ran each.
    document = {"results": [s.to_json() for s in result.summaries], "loops": result.loop_names()}
    out = directory / "exports"
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    exported = config.to_dict()
    for name, section in _MODEL_UPLOADS.items():
        if getattr(body, name) is not None:  # beside search.toml, named relative to it
            shutil.copyfile(directory / f"{name}.json", out / f"{name}.json")
            exported[section]["file"] = f"{name}.json"
    (out / "search.toml").write_text(toml_dumps(exported), encoding="utf-8")
    if body.points is not None:
        (out / "points.geojson").write_text(json.dumps(body.points) + "\n", encoding="utf-8")
    shutil.rmtree(store, ignore_errors=True)
    kept: list[dict[str, Any]] = []
    for replay in replays:
        if replay is None:
            continue
        frames = replay.pop("frames")
        # Cells' beliefs (the last entry of each belief is "absent") on disk, paged on request.
        np.save(directory / f"replay-{len(kept)}.npy", frames[:, :-1].astype(np.float32))
        kept.append({**replay, "presence": (1.0 - frames[:, -1]).round(6).tolist(),
                     "frames": len(frames)})
    view = {
        "cells": _cells(config),
        "histograms": [
            {"strategy": rec.label, **_histogram(rec.arrays["ttd"])} for rec in result.records
        ],
        "replays": kept,
        "thresholds": _thresholds(config),
    }
    if body.points is not None:
        # Where each search cell is on the map (the points' order is the cells' order).
        surveyed = points_grid(body.points)
        if surveyed.lonlat is not None:
            view["latlon"] = surveyed.lonlat[:, ::-1].round(8).tolist()
            view["spacing_m"] = list(surveyed.spacing)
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


def search_exports(body: SearchBody) -> list[str]:
    """The export files of a search job."""
    names = ["results.json", "search.toml"] + (["points.geojson"] if body.points is not None else [])
    return names + [f"{name}.json" for name in _MODEL_UPLOADS if getattr(body, name) is not None]


# --- job results on disk -----------------------------------------------------------------------

RESULT_FILE = "result.json"
VIEW_FILE = "view.json"


def replay_page_frames(n_cells: int) -> int:
    """Frames of a belief replay in one page: about :data:`REPLAY_PAGE_VALUES` numbers."""
    return max(1, REPLAY_PAGE_VALUES // max(1, n_cells))


def read_result(directory: Path) -> dict[str, Any] | None:
    """A finished job's result document, or ``None`` if it has none."""
    path = Path(directory) / RESULT_FILE
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else None


def replay_page(directory: Path, index: int, start: int, count: int | None = None) -> dict[str, Any]:
    """Frames ``start .. start + count`` of replay ``index`` of a finished search job (at
    most a page; only those frames are read from the file).

    Raises
    ------
    KeyError
        No such replay.
    """
    path = Path(directory) / f"replay-{index}.npy"
    if index < 0 or not path.exists():
        raise KeyError(index)
    frames = np.load(path, mmap_mode="r")
    total, n_cells = frames.shape
    page = replay_page_frames(n_cells)
    count = page if count is None else max(0, min(count, page))
    start = max(0, min(start, total))
    chunk = np.asarray(frames[start:start + count], dtype=float)
    return {
        "start": start,
        "frames": int(total),
        "page_frames": page,
        # 4 significant digits: what the map can show, and a third of the bytes.
        "belief": [[float(f"{v:.4g}") for v in row] for row in chunk],
    }


def read_view(directory: Path) -> dict[str, Any] | None:
    """A finished job's view document, each replay with its first page of frames."""
    path = Path(directory) / VIEW_FILE
    if not path.exists():
        return None
    view = json.loads(path.read_text(encoding="utf-8"))
    for k, replay in enumerate(view.get("replays", [])):
        page = replay_page(directory, k, 0)
        replay["belief"] = page["belief"]
        replay["page_frames"] = page["page_frames"]
    return view


# --- the worker-process entry point ----------------------------------------------------------


def execute(kind: str, payload: Mapping[str, Any], directory: str) -> None:
    """Run one job: ``kind`` ``"plan"`` or ``"search"`` on a request body already checked by
    :func:`prepare_plan` / :func:`prepare_search`, writing into ``directory``: the export
    files (``exports/``), ``result.json`` (the document ``rocsafe-dbn plan --json`` /
    ``simulate --json`` prints) and ``view.json`` (what the page draws besides: histograms,
    the replayed belief, whose frames are in ``replay-K.npy``).
    """
    runners = {"plan": _run_plan, "replan": _run_replan, "search": _run_search}
    folder = Path(directory)
    result, view = runners[kind](payload, folder)
    for name, document in ((VIEW_FILE, view), (RESULT_FILE, result)):  # the result last: done
        temporary = folder / f".{name}.tmp"
        temporary.write_text(json.dumps(document), encoding="utf-8")
        temporary.replace(folder / name)
