"""Live sessions in the app: ``/api/live`` and the live page (``/live``).

A session is a :class:`~rocsafe_dbn.live.LiveSearch` kept on disk under the server's data
folder, ``<data-dir>/live/<id>/session.json`` (with ``points.geojson`` when the search is on
surveyed waypoints), written whole after every reading. Unlike the jobs' folders these belong
to no server process: a server started again on the same data folder serves them again, so a
restart loses none. The sessions in use are kept in memory too (a bounded cache); one lock
serialises the readings of all sessions (each takes milliseconds).
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
import threading
import uuid
from collections import OrderedDict
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import FastAPI
from fastapi.responses import FileResponse
from pydantic import Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from rocsafe_dbn import _json as strict_json
from rocsafe_dbn.app import work
from rocsafe_dbn.app.schemas import InputError, Integer, Number, Pair, SearchBody, Seed, _Body

__all__ = ["MAX_READINGS", "MAX_SESSIONS", "LiveBody", "LiveSessions", "ReadingBody", "add_live_routes"]

#: Sessions a data folder keeps (a new one beyond is refused until one is deleted).
MAX_SESSIONS = 200
#: Readings one session takes.
MAX_READINGS = 100_000
# Sessions held in memory at once (the others are read from disk when asked for).
_CACHED = 16
_ID = re.compile(r"[0-9a-f]{32}")


class LiveBody(SearchBody):
    """``POST /api/live``: a live session of the search a configuration describes (its first
    team, or ``strategy``'s), on the surveyed ``points`` if given."""

    strategy: str | None = Field(default=None, description="the team to follow (a strategy name)")
    starts: Annotated[list[Integer], Field(min_length=1, max_length=work.SEARCH_LIMITS.max_agents)] | None = Field(
        default=None, description="each drone's start cell (default: [[agent]] start, else cell 0)")
    seed: Seed | None = Field(default=None, description="tie-break seed (default: [run] seed)")


class ReadingBody(_Body):
    """``POST /api/live/ID/readings``: one drone's reading, at a cell or at ``[lat, lon]``."""

    drone: Annotated[int, Field(strict=True, ge=0)]
    cell: Annotated[int, Field(strict=True, ge=0)] | None = Field(default=None, description="flat cell index")
    latlon: Pair | None = Field(default=None, description="[lat, lon] degrees, instead of cell (needs points)")
    reading: Literal[0, 1]
    time_s: Number | None = Field(default=None, description="when it was read, seconds (default: now, last)")
    evidence: dict[str, Integer] | None = Field(
        default=None, description="the model's other evidence of the reading ({variable: state index}, "
        "a GPS reading say), when it declares any")


class LiveSessions:
    """The live sessions kept under ``root`` (``<data-dir>/live``)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._cache: OrderedDict[str, Any] = OrderedDict()

    def _folder(self, session: str) -> Path:
        if not _ID.fullmatch(session) or not (self.root / session / "session.json").is_file():
            raise StarletteHTTPException(404, f"no live session {session!r}")
        return self.root / session

    def ids(self) -> list[str]:
        return sorted(p.name for p in self.root.iterdir() if _ID.fullmatch(p.name)
                      and (p / "session.json").is_file())

    def create(self, body: LiveBody, limits: work.SearchLimits) -> tuple[str, Any]:
        from rocsafe_dbn.live import CellPlaces, LiveSearch
        from rocsafe_dbn.simulation.scenario import build_scenario

        with tempfile.TemporaryDirectory(dir=self.root) as uploads:  # a declared model, read once
            config = work.prepare_search(body, limits, Path(uploads))
            if body.strategy is not None:
                try:
                    config = config.with_strategies([body.strategy])
                except ValueError as error:
                    raise InputError("strategy", str(error)) from None
            try:
                scenario = build_scenario(config)
                live = LiveSearch.from_scenario(scenario, starts=body.starts, seed=body.seed)
            except ValueError as error:
                field = "starts" if str(error).startswith("starts") or "cell index" in str(error) else "config"
                raise InputError(field, str(error)) from None
        places = None
        if body.points is not None:
            places = CellPlaces(work.points_grid(body.points), live.grid)
        with self._lock:
            if len(self.ids()) >= MAX_SESSIONS:
                raise InputError("session", f"this server keeps {MAX_SESSIONS} live sessions; "
                                 "delete one (DELETE /api/live/ID) first")
            session = uuid.uuid4().hex
            folder = self.root / session
            folder.mkdir()
            if body.points is not None:
                (folder / "points.geojson").write_text(json.dumps(body.points), encoding="utf-8")
            live.save(folder / "session.json")
            self._remember(session, (live, places))
        return session, live

    def _remember(self, session: str, entry: Any) -> None:
        self._cache[session] = entry
        self._cache.move_to_end(session)
        while len(self._cache) > _CACHED:
            self._cache.popitem(last=False)

    def _open(self, session: str) -> Any:
        """``(LiveSearch, CellPlaces or None)`` of a session (read from disk if need be)."""
        from rocsafe_dbn.live import CellPlaces, LiveSearch

        if session in self._cache:
            self._cache.move_to_end(session)
            return self._cache[session]
        folder = self._folder(session)
        live = LiveSearch.load(folder / "session.json")
        places = None
        if (folder / "points.geojson").is_file():
            document = json.loads((folder / "points.geojson").read_text(encoding="utf-8"))
            places = CellPlaces(work.points_grid(document), live.grid)
        self._remember(session, (live, places))
        return live, places

    def observe(self, session: str, body: ReadingBody) -> dict[str, Any]:
        with self._lock:
            live, places = self._open(session)
            if len(live.log) >= MAX_READINGS:
                raise InputError("session", f"a live session takes at most {MAX_READINGS} readings")
            if (body.cell is None) == (body.latlon is None):
                raise InputError("cell", "give cell (a cell index) or latlon ([lat, lon]), one of them")
            if body.latlon is not None:
                if places is None:
                    raise InputError("latlon", "this session has no points: give cell")
                try:
                    cell = places.cell(*body.latlon)
                except ValueError as error:
                    raise InputError("latlon", str(error)) from None
            else:
                cell = body.cell
            try:
                update = live.observe(body.drone, cell, body.reading, body.time_s, body.evidence)
            except ValueError as error:
                text = str(error)
                field = next((f for f in ("drone", "evidence") if text.startswith(f)),
                             "cell" if "cell" in text else "reading")
                raise InputError(field, text) from None
            if not update.duplicate:
                live.save(self._folder(session) / "session.json")
            return {"session": session, **update.to_json(belief=True),
                    **_places_json(live, places)}

    def document(self, session: str) -> dict[str, Any]:
        with self._lock:
            live, places = self._open(session)
            return {"session": session, "drones": live.n_drones,
                    "cells": live.grid.coordinates.astype(int).tolist(),
                    "state": live.state().to_json(), "log": [r.to_json() for r in live.log],
                    "points": places is not None, "map": _cell_map(places), **_places_json(live, places)}

    def delete(self, session: str) -> None:
        with self._lock:
            folder = self._folder(session)
            self._cache.pop(session, None)
            shutil.rmtree(folder, ignore_errors=True)


def _places_json(live: Any, places: Any) -> dict[str, Any]:
    """Each drone's next waypoint as ``[lat, lon]`` (None without points)."""
    if places is None or places.points.lonlat is None:
        return {"next_latlon": None}
    return {"next_latlon": [list(places.lonlat(c))[::-1] for c in live.state().next_cells]}


def _cell_map(places: Any) -> dict[str, Any] | None:
    """Where the cells are on the tile map: each cell's waypoint ``[lat, lon]`` and its
    footprint ``[[south, west], [north, east]]`` (the waypoint plus and minus half the grid's
    spacing); None without points or on a planar (x, y metres) points file."""
    if places is None or places.points.projection is None:
        return None
    points = places.points
    assert points.lonlat is not None  # WGS84 points have both
    dy, dx = points.spacing
    x, y = points.xy[:, 0], points.xy[:, 1]
    west, south = points.projection.to_lonlat(x - dx / 2, y - dy / 2)
    east, north = points.projection.to_lonlat(x + dx / 2, y + dy / 2)
    lon, lat = points.lonlat[:, 0], points.lonlat[:, 1]
    return {"latlon": np.column_stack([lat, lon]).tolist(),
            "bounds": np.stack([np.column_stack([south, west]), np.column_stack([north, east])], axis=1).tolist(),
            "spacing_m": [float(dy), float(dx)]}


def add_live_routes(app: FastAPI, sessions: Any, limits: work.SearchLimits, static: Path) -> None:
    """The live page and the ``/api/live`` endpoints; ``sessions()`` gives the
    :class:`LiveSessions` (made with the server's lifespan)."""

    @app.get("/live", include_in_schema=False)
    async def live_page() -> FileResponse:
        return FileResponse(static / "live.html", media_type="text/html")

    @app.post("/api/live", status_code=201, summary="Start a live session; returns its id and state")
    def api_live(body: LiveBody) -> dict[str, Any]:
        session, live = sessions().create(body, limits)
        return _plain({"session": session, "state": live.state().to_json()})

    @app.get("/api/live", summary="Every live session kept (ids)")
    def api_live_list() -> dict[str, Any]:
        return {"sessions": sessions().ids()}

    @app.post("/api/live/{session}/readings", summary="One reading; returns the state after it")
    def api_live_reading(session: str, body: ReadingBody) -> dict[str, Any]:
        return _plain(sessions().observe(session, body))

    @app.get("/api/live/{session}", summary="A live session's state and its log of readings")
    def api_live_get(session: str) -> dict[str, Any]:
        return _plain(sessions().document(session))

    @app.delete("/api/live/{session}", summary="Delete a live session")
    def api_live_delete(session: str) -> dict[str, Any]:
        sessions().delete(session)
        return {"session": session, "deleted": True}


def _plain(value: dict[str, Any]) -> dict[str, Any]:
    # Strict JSON: NaN and infinities as null (the response encoder would refuse them).
    return json.loads(strict_json.dumps(value))  # type: ignore[no-any-return]
