"""The mission designer's web server: one page and a JSON API (FastAPI on uvicorn).

Every error is a JSON object ``{"error": message, "field": name}`` (``field`` when one
request field is to blame), with a 4xx status for bad input: 400 malformed JSON or a Host
header the server does not answer to, 401 a missing or wrong token, 404 unknown job or
export, 408 a body sent too slowly, 409 an export of an unfinished job, 413 a body over
the size limit, 422 a value the schema or the toolkit refused, 429 a full job queue.
"""

from __future__ import annotations

import asyncio
import hmac
import math
import tempfile
import time
from collections.abc import Awaitable, Callable, MutableMapping
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from rocsafe_dbn.app import work
from rocsafe_dbn.app.jobs import JobManager, ProgressProbe, QueueFull, default_data_dir
from rocsafe_dbn.app.live import LiveBody, LiveSessions, ReadingBody, add_live_routes
from rocsafe_dbn.app.schemas import (
    MAX_DRONES,
    DroneBody,
    DroneFileBody,
    GridBody,
    PlanBody,
    ReplanBody,
    SceneBody,
    SearchBody,
)

__all__ = ["LOOPBACK_HOSTS", "AppSettings", "create_app"]

#: Host names that always reach this machine only.
LOOPBACK_HOSTS = frozenset({"localhost", "127.0.0.1", "::1"})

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
    max_queued:
        Jobs that may wait for a slot (a submission beyond is a 429).
    search_limits:
        Largest search job.
    plan_limits:
        Largest plan job.
    token:
        Required on every request (``?token=``, an ``Authorization: token ...`` header or
        the cookie the server sets when the token came in the address); ``None``: none.
    allowed_hosts:
        Host header values answered (without port); ``None``: any.
    data_dir:
        Folder under which the jobs' files are kept (default
        :func:`rocsafe_dbn.app.jobs.default_data_dir`).
    body_timeout_s:
        Seconds a client has to send a whole request body (a slower one is a 408).
    """

    tiles: str | None = None
    max_body_bytes: int = 8_000_000
    max_points: int = 20_000
    max_running: int = 2
    max_queued: int = 32
    search_limits: work.SearchLimits = work.SEARCH_LIMITS
    plan_limits: work.PlanLimits = work.PLAN_LIMITS
    token: str | None = None
    allowed_hosts: frozenset[str] | None = LOOPBACK_HOSTS
    data_dir: Path | None = None
    body_timeout_s: float = 30.0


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

    def __init__(self, app: Callable[..., Awaitable[None]], limit: int, timeout_s: float = 30.0) -> None:
        self.app = app
        self.limit = limit
        self.timeout_s = timeout_s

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
        deadline = asyncio.get_running_loop().time() + self.timeout_s
        while more:
            try:  # a client that trickles its body is not waited for
                message = await asyncio.wait_for(receive(), deadline - asyncio.get_running_loop().time())
            except (TimeoutError, ValueError):
                slow = _error(408, f"the request body did not arrive within {self.timeout_s:g} s", "body")
                await slow(scope, receive, send)
                return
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


class Guard:
    """ASGI middleware: the Host check (against DNS rebinding) and the token.

    A request whose Host header (port aside) is not one of ``allowed_hosts`` is a 400. With
    a ``token``, every request must carry it: as ``?token=`` in the address (the server then
    sets a cookie, so that the page's own requests carry it), an ``Authorization: token
    ...`` (or ``Bearer ...``) header, or that cookie; otherwise a 401.
    """

    def __init__(self, app: Callable[..., Awaitable[None]], token: str | None,
                 allowed_hosts: frozenset[str] | None) -> None:
        self.app = app
        self.token = token
        self.allowed = None if allowed_hosts is None else frozenset(h.lower() for h in allowed_hosts)

    async def __call__(self, scope: MutableMapping[str, Any], receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        host = _host_name(headers.get("host", ""))
        if self.allowed is not None and host not in self.allowed:
            refused = _error(400, f"this server does not answer to Host {host!r} (it answers to "
                             f"{', '.join(sorted(self.allowed))})", "host")
            await refused(scope, receive, send)
            return
        if self.token is None:
            await self.app(scope, receive, send)
            return
        cookie_name = f"rocsafe_dbn_token_{(scope.get('server') or ('', 0))[1]}"
        from urllib.parse import parse_qs

        given = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token", [None])[-1]
        from_query = given is not None
        if given is None:
            scheme, _, value = headers.get("authorization", "").partition(" ")
            if scheme.lower() in ("token", "bearer"):
                given = value.strip()
        if given is None:
            from http.cookies import CookieError, SimpleCookie

            try:
                jar = SimpleCookie(headers.get("cookie", ""))
            except CookieError:
                jar = SimpleCookie()
            given = jar[cookie_name].value if cookie_name in jar else None
        if given is None or not hmac.compare_digest(given.encode(), self.token.encode()):
            missing = _error(401, "this server needs its token: open the address it printed "
                             "(…/?token=...), or send an Authorization: token ... header", "token")
            await missing(scope, receive, send)
            return
        if not from_query:
            await self.app(scope, receive, send)
            return
        cookie = f"{cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict".encode("latin-1")

        async def send_with_cookie(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), (b"set-cookie", cookie)]}
            await send(message)

        await self.app(scope, receive, send_with_cookie)


def _host_name(header: str) -> str:
    """The host of a Host header, without its port (``[::1]:8765`` -> ``::1``)."""
    header = header.strip().lower()
    if header.startswith("["):
        return header[1:].split("]", 1)[0]
    return header.rsplit(":", 1)[0] if header.count(":") == 1 else header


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
    live_box: dict[str, LiveSessions] = {}

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        manager_box["jobs"] = JobManager(max_running=settings.max_running, max_queued=settings.max_queued,
                                         data_dir=settings.data_dir)
        # Live sessions belong to the data folder, not to this server: a restart keeps them.
        live_box["live"] = LiveSessions((settings.data_dir or default_data_dir()) / "live")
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
        for e in errors:
            # A server check run as the body was read (sizes, file keys): its own field and words.
            reason = (e.get("ctx") or {}).get("error") if isinstance(e.get("ctx"), dict) else None
            if isinstance(reason, work.InputError):
                return _error(422, f"{reason.field}: {reason}", reason.field)
        # Of a union's failed branches, the deepest error is the one about the value given.
        # Among equally deep ones, a wrong type is the branch that was not meant (a list given
        # where a number or a list is allowed is about the list).
        errors.sort(key=lambda e: (-len(e.get("loc", ())), str(e.get("type", "")).endswith("_type")))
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
        if model is None and request.url.path.startswith("/api/live/"):
            model = ReadingBody
        loc = [p for p in error.get("loc", ()) if p != "body"][:-1]
        if model is None:
            return "see /docs"
        if loc and loc[0] == "drones":
            model = DroneBody
        return ", ".join(model.model_fields)

    @app.exception_handler(work.InputError)
    async def refused(request: Request, exc: work.InputError) -> JSONResponse:
        return _error(422, f"{exc.field}: {exc}", exc.field)

    @app.exception_handler(QueueFull)
    async def queue_full(request: Request, exc: QueueFull) -> JSONResponse:
        response = _error(429, str(exc))
        response.headers["Retry-After"] = "5"
        return response

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400 and str(exc.detail) == "There was an error parsing the body":
            # FastAPI's words for a body json cannot read (one nested deeper than it goes).
            return _error(400, "the body could not be read as JSON (is it nested too deeply?)", "body")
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
            "max_cells": settings.search_limits.max_cells,
            "max_drones": MAX_DRONES,
            "max_queued": settings.max_queued,
            "token_required": settings.token is not None,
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
        inputs = work.prepare_plan(body, settings.plan_limits)
        params = body.model_dump(exclude={"points", "polygon"})
        job = jobs().submit(
            "plan", body.model_dump(), params, work.plan_exports(inputs.polygon is not None),
            _plan_probe(body.time_limit_s, body.method),
        )
        return {"job": job.id}

    @app.post("/api/replan", status_code=202,
              summary="Start re-planning the waypoints not done among the drones not lost; returns the job id")
    def api_replan(body: ReplanBody) -> dict[str, str]:
        work.prepare_replan_request(body, settings.plan_limits)
        params = body.model_dump(exclude={"points", "polygon", "plan"})
        job = jobs().submit("replan", body.model_dump(), params, work.replan_exports(),
                            _plan_probe(body.time_limit_s, body.method))
        return {"job": job.id}

    @app.post("/api/search", status_code=202, summary="Start a Monte Carlo search experiment; returns the job id")
    def api_search(body: SearchBody) -> dict[str, str]:
        with tempfile.TemporaryDirectory(dir=jobs().root) as uploads:  # declared models, checked
            config = work.prepare_search(body, settings.search_limits, Path(uploads))
        shown = config.to_dict()
        for section in ("model", "world"):
            if shown[section].get("file"):
                shown[section]["file"] = f"{section}.json"  # as the exported search.toml names it
        params = {"config": shown, "points": body.points is not None}
        job = jobs().submit(
            "search", body.model_dump(), _finite(params), work.search_exports(body),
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

    def _document(job) -> dict[str, Any]:
        snapshot = job.snapshot()
        document = snapshot.to_json()
        if snapshot.state.value == "done":
            document["result"] = work.read_result(snapshot.directory)
            document["view"] = work.read_view(snapshot.directory) if snapshot.kind == "search" else {}
        return document

    @app.get("/api/jobs/{job_id}", summary="A job's state, progress, result and error")
    def api_job(job_id: str) -> dict[str, Any]:
        return _document(_job(job_id))

    @app.get("/api/jobs/{job_id}/replays/{index}",
             summary="A page of a search job's belief replay (frames start .. start + count)")
    def api_replay(job_id: str, index: int, start: int = Query(0, ge=0),
                   count: int | None = Query(None, ge=1)) -> dict[str, Any]:
        snapshot = _job(job_id).snapshot()
        if snapshot.state.value != "done":
            raise StarletteHTTPException(409, f"job {job_id} is {snapshot.state.value}, not done")
        try:
            return work.replay_page(snapshot.directory, index, start, count)
        except KeyError:
            raise StarletteHTTPException(404, f"job {job_id} has no replay {index}") from None

    @app.delete("/api/jobs/{job_id}", summary="Cancel a job (stops its worker process)")
    def api_cancel(job_id: str) -> dict[str, Any]:
        job = _job(job_id)
        jobs().cancel(job_id)
        # The monitor stops the process within a poll; report the state after that.
        deadline = time.time() + 15
        while not job.snapshot().state.finished and time.time() < deadline:
            time.sleep(0.05)
        return _document(job)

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

    add_live_routes(app, lambda: live_box["live"], settings.search_limits, STATIC)

    _BODIES: dict[str, type[BaseModel]] = {"/api/scene": SceneBody, "/api/grid": GridBody, "/api/plan": PlanBody,
               "/api/replan": ReplanBody,
               "/api/search": SearchBody, "/api/drones": DroneFileBody, "/api/live": LiveBody}

    app.add_middleware(BodyLimit, limit=settings.max_body_bytes, timeout_s=settings.body_timeout_s)
    # Added last, so it runs first: nothing is read from a client that may not ask.
    app.add_middleware(Guard, token=settings.token, allowed_hosts=settings.allowed_hosts)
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
