"""The mission designer's web server: one page and a JSON API (FastAPI on uvicorn).

Every error is a JSON object ``{"error": message, "field": name}`` (``field`` when one
request field is to blame), with a 4xx status for bad input: 400 malformed JSON, 404
unknown job or export, 409 an export of an unfinished job, 413 a body over the size
limit, 422 a value the schema or the toolkit refused.
"""

from __future__ import annotations

import math
import time
from collections.abc import Awaitable, Callable, MutableMapping
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from rocsafe_dbn.app import work
from rocsafe_dbn.app.jobs import JobManager, ProgressProbe
from rocsafe_dbn.app.schemas import (
    DroneBody,
    DroneFileBody,
    GridBody,
    PlanBody,
    SceneBody,
    SearchBody,
)

__all__ = ["AppSettings", "create_app"]

STATIC = Path(__file__).parent / "static"

# Media types of the export files, by suffix.
_MEDIA = {
    ".json": "application/json", ".geojson": "application/geo+json", ".csv": "text/csv",
    ".zip": "application/zip", ".html": "text/html", ".toml": "application/toml",
}


@dataclass(frozen=True)
class AppSettings:
    """What a server allows and shows.

    Attributes
    ----------
    tiles:
        Tile URL template for the map's base layer, or ``None`` (a plain background).
    max_body_bytes:
        Largest request body accepted (uploads included).
    max_points:
        Largest waypoint grid ``POST /api/grid`` makes.
    max_running:
        Jobs that run at once.
    search_limits:
        Largest search job.
    """

    tiles: str | None = None
    max_body_bytes: int = 8_000_000
    max_points: int = 20_000
    max_running: int = 2
    search_limits: work.SearchLimits = work.SEARCH_LIMITS


def _error(status: int, message: str, field: str | None = None) -> JSONResponse:
    body: dict[str, Any] = {"error": message}
    if field is not None:
        body["field"] = field
    return JSONResponse(body, status_code=status)


def _location(loc: tuple[Any, ...]) -> str:
    # FastAPI prefixes "body"; pydantic names the union branch it tried ("list[DroneBody]").
    parts = [str(p) for p in loc if p != "body" and not _is_branch(str(p))]
    return ".".join(parts)


def _is_branch(part: str) -> bool:
    return part in ("int", "float", "str", "none") or part.startswith(("list[", "dict[", "function-", "constrained-"))


class BodyLimit:
    """ASGI middleware: refuse request bodies over ``limit`` bytes with a 413.

    The body is read here in full (up to the limit) before the application sees it, so
    a client that sends no Content-Length, or a false one, is held to the limit too.
    """

    def __init__(self, app: Callable[..., Awaitable[None]], limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: MutableMapping[str, Any], receive, send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        too_big = _error(413, f"the request body is larger than the limit of {self.limit} bytes",
                         "body")
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > self.limit:
                await too_big(scope, receive, send)
                return
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await too_big(scope, receive, send)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        delivered = False

        async def replay() -> MutableMapping[str, Any]:
            nonlocal delivered
            if delivered:
                return await receive()
            delivered = True
            return {"type": "http.request", "body": body, "more_body": False}

        await self.app(scope, replay, send)


def _plan_probe(time_limit_s: float, method: str) -> ProgressProbe:
    def probe(directory: Path, elapsed: float) -> float:
        # The solver uses its whole time budget; the round robin is instant.
        return elapsed / time_limit_s if method == "solver" else 0.0

    return probe


def _search_probe(blocks: int) -> ProgressProbe:
    def probe(directory: Path, elapsed: float) -> float:
        store = directory / "store"
        return sum(1 for _ in store.rglob("*.npz")) / blocks if store.exists() else 0.0

    return probe


def create_app(settings: AppSettings | None = None) -> FastAPI:
    """The application (its job manager starts and stops with the server's lifespan)."""
    settings = settings or AppSettings()
    manager_box: dict[str, JobManager] = {}

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        manager_box["jobs"] = JobManager(max_running=settings.max_running)
        try:
            yield
        finally:
            manager_box.pop("jobs").shutdown()

    app = FastAPI(
        title="rocsafe-dbn mission designer",
        version="1",
        summary="Grid a scene, plan the drones' routes, run a search, export the mission.",
        docs_url=None,  # the stock pages load their scripts from a CDN; /docs is ours
        redoc_url=None,
        lifespan=lifespan,
    )

    def jobs() -> JobManager:
        return manager_box["jobs"]

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors: list[dict[str, Any]] = [dict(e) for e in exc.errors()]
        # Of a union's failed branches, the deepest error is the one about the value given.
        errors.sort(key=lambda e: -len(e.get("loc", ())))
        first = errors[0] if errors else {"loc": (), "msg": "invalid request", "type": ""}
        if first.get("type") == "json_invalid":
            ctx = first.get("ctx")
            reason = ctx.get("error", "") if isinstance(ctx, dict) else ""
            return _error(400, f"the body is not valid JSON: {reason}".rstrip(": "), "body")
        config = [e for e in errors if tuple(e.get("loc", ()))[:2] == ("body", "config")
                  and (len(e["loc"]) > 2 or e.get("type") == "contradiction")]
        if config:
            # A search configuration's keys are named as in its file (search.agents), as the CLI does.
            from rocsafe_dbn.spec.experiment import error_message

            message = error_message([{**e, "loc": tuple(e["loc"])[2:]} for e in config])  # type: ignore[typeddict-item]
            return _error(422, f"config: {message}", "config")
        field = _location(tuple(first.get("loc", ()))) or "body"
        if first.get("type") == "missing":
            message = f"{field}: required field is missing"
        elif first.get("type") == "extra_forbidden":
            message = f"{field}: unknown field; allowed: {_allowed(request, first)}"
        else:
            message = f"{field}: {first.get('msg', 'invalid value')}"
        return _error(422, message, field)

    def _allowed(request: Request, error: dict[str, Any]) -> str:
        model: type[BaseModel] | None = _BODIES.get(request.url.path)
        loc = [p for p in error.get("loc", ()) if p != "body"][:-1]
        if model is None:
            return "see /docs"
        if loc and loc[0] == "drones":
            model = DroneBody
        return ", ".join(model.model_fields)

    @app.exception_handler(work.InputError)
    async def refused(request: Request, exc: work.InputError) -> JSONResponse:
        return _error(422, f"{exc.field}: {exc}", exc.field)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(exc.status_code, str(exc.detail))

    @app.exception_handler(Exception)
    async def unexpected(request: Request, exc: Exception) -> JSONResponse:
        # A bug, not bad input: say so plainly (the traceback stays in the server's log).
        return _error(500, f"internal error: {type(exc).__name__}: {exc}")

    # -- page and static files -----------------------------------------------------------

    @app.get("/", include_in_schema=False)
    async def page() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return HTMLResponse(_docs_page(app.openapi()))

    from rocsafe_dbn.survey.maps import leaflet_files

    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.mount("/leaflet", StaticFiles(directory=leaflet_files()), name="leaflet")

    # -- API --------------------------------------------------------------------------------

    @app.get("/api/settings", summary="What the page needs to know about this server")
    async def api_settings() -> dict[str, Any]:
        from rocsafe_dbn.strategies import StrategyName

        return {
            "tiles": settings.tiles,
            "max_points": settings.max_points,
            "max_body_bytes": settings.max_body_bytes,
            "max_runs": settings.search_limits.max_runs,
            "strategies": [s.value for s in StrategyName],
        }

    @app.post("/api/scene", summary="Area and perimeter of a polygon (and whether it is valid)")
    def api_scene(body: SceneBody) -> dict[str, Any]:
        return work.measure_scene(body)

    @app.post("/api/grid", summary="The waypoint grid of a polygon, as `rocsafe-dbn grid -o` writes it")
    def api_grid(body: GridBody) -> dict[str, Any]:
        return work.make_grid(body, settings.max_points)

    @app.post("/api/drones", summary="Read a drone TOML file ([[drone]] tables) into drone objects")
    def api_drones(body: DroneFileBody) -> dict[str, Any]:
        return work.read_drone_file(body.toml)

    @app.post("/api/plan", status_code=202, summary="Start planning routes; returns the job id")
    def api_plan(body: PlanBody) -> dict[str, str]:
        inputs = work.prepare_plan(body)
        params = body.model_dump(exclude={"points", "polygon"})
        job = jobs().submit(
            "plan", body.model_dump(), params, work.plan_exports(inputs.polygon is not None),
            _plan_probe(body.time_limit_s, body.method),
        )
        return {"job": job.id}

    @app.post("/api/search", status_code=202, summary="Start a Monte Carlo search experiment; returns the job id")
    def api_search(body: SearchBody) -> dict[str, str]:
        config = work.prepare_search(body, settings.search_limits)
        params = {"config": config.to_dict(), "points": body.points is not None}
        job = jobs().submit(
            "search", body.model_dump(), _finite(params), work.search_exports(body.points is not None),
            _search_probe(work.search_blocks(config)),
        )
        return {"job": job.id}

    @app.get("/api/jobs", summary="Every job kept, newest first (without results)")
    def api_jobs() -> list[dict[str, Any]]:
        listed = sorted((j.snapshot() for j in jobs().jobs()), key=lambda s: -s.created)
        return [{k: v for k, v in s.to_json().items() if k not in ("result", "view")} for s in listed]

    def _job(job_id: str):
        job = jobs().get(job_id)
        if job is None:
            raise StarletteHTTPException(404, f"no job {job_id!r} (jobs are kept while the server runs)")
        return job

    @app.get("/api/jobs/{job_id}", summary="A job's state, progress, result and error")
    def api_job(job_id: str) -> dict[str, Any]:
        return _job(job_id).snapshot().to_json()

    @app.delete("/api/jobs/{job_id}", summary="Cancel a job (stops its worker process)")
    def api_cancel(job_id: str) -> dict[str, Any]:
        job = _job(job_id)
        jobs().cancel(job_id)
        # The monitor stops the process within a poll; report the state after that.
        deadline = time.time() + 5
        while not job.snapshot().state.finished and time.time() < deadline:
            time.sleep(0.05)
        return job.snapshot().to_json()

    @app.get("/api/jobs/{job_id}/export/{name}", summary="One export file of a finished job")
    def api_export(job_id: str, name: str) -> FileResponse:
        job = _job(job_id)
        snapshot = job.snapshot()
        if name not in snapshot.exports:
            raise StarletteHTTPException(
                404, f"no export {name!r}; a {snapshot.kind} job has: {', '.join(snapshot.exports)}"
            )
        if snapshot.state.value != "done":
            raise StarletteHTTPException(409, f"job {job_id} is {snapshot.state.value}, not done")
        path = job.directory / "exports" / name
        # Inline, so that map.html opens in a tab; the page's links download (their
        # ``download`` attribute), and the file name is given either way.
        return FileResponse(path, media_type=_MEDIA.get(path.suffix, "application/octet-stream"),
                            filename=name, content_disposition_type="inline")

    _BODIES: dict[str, type[BaseModel]] = {"/api/scene": SceneBody, "/api/grid": GridBody, "/api/plan": PlanBody,
               "/api/search": SearchBody, "/api/drones": DroneFileBody}

    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    return app


def _finite(value: Any) -> Any:
    """``value`` with infinite floats as ``None`` (JSON has no infinity)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def _docs_page(schema: dict[str, Any]) -> str:
    """A plain HTML reference of the API from its OpenAPI schema (nothing fetched)."""
    import html
    import json

    rows = []
    for path, methods in schema.get("paths", {}).items():
        for method, operation in methods.items():
            rows.append(
                f"<h3><code>{method.upper()} {html.escape(path)}</code></h3>"
                f"<p>{html.escape(operation.get('summary', ''))}</p>"
            )
    schemas = json.dumps(schema.get("components", {}).get("schemas", {}), indent=2)
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>API reference</title>"
        "<style>body{font:14px sans-serif;max-width:60em;margin:2em auto}pre{background:#f4f4f4;"
        "padding:1em;overflow:auto}</style></head><body>"
        f"<h1>{html.escape(schema['info']['title'])}: API</h1>"
        "<p>The machine-readable OpenAPI document is <a href='/openapi.json'>/openapi.json</a>.</p>"
        + "".join(rows)
        + f"<h2>Request schemas</h2><pre>{html.escape(schemas)}</pre></body></html>"
    )
