"""``rocsafe-dbn serve``: the mission designer, a local web app (see rocsafe_dbn.app)."""

from __future__ import annotations

import argparse
import secrets
import sys
from pathlib import Path
from typing import Any

from rocsafe_dbn.cli._help import HelpFormatter, examples

# What a slow or greedy client may hold (see docs/app.md, "Limits").
MAX_CONNECTIONS = 32  # connections and requests at once; beyond, uvicorn answers 503
KEEP_ALIVE_S = 5  # an idle connection is closed after this
HEADER_TIMEOUT_S = 10.0  # a request's headers must have arrived within this
MAX_HEADER_BYTES = 64 * 1024  # h11's largest incomplete event (request line and headers)
GRACEFUL_SHUTDOWN_S = 5  # requests still open after this are dropped at Ctrl-C / SIGTERM

WILDCARD_HOSTS = ("0.0.0.0", "::", "")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn serve --open                 # then the page at http://localhost:8765/',
            'rocsafe-dbn serve --host 0.0.0.0         # other machines too: open the ?token= address it prints',
        ),
        help="the mission designer: draw the scene, grid it, plan routes, search, export (web app)",
        description=(
            "Start a local web server with the mission-designer page and its JSON API "
            "(reference at /docs). Everything it needs is served locally: without --tiles "
            "the map shows the scene on a plain background with a scale and coordinates. "
            "Bound to anything but this machine (127.0.0.1, localhost, ::1), every request needs "
            "the token printed in the address (see docs/app.md, Security)."
        ),
    )
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=8765, help="port (default 8765)")
    parser.add_argument("--tiles", metavar="URL_TEMPLATE",
                        help="tile layer under the map, e.g. http://localhost:8080/{z}/{x}/{y}.png")
    parser.add_argument("--open", action="store_true", help="open the page in a web browser")
    parser.add_argument("--jobs", type=int, default=2, metavar="N",
                        help="plans and searches that run at once (default 2)")
    parser.add_argument("--queue", type=int, default=32, metavar="N",
                        help="plans and searches that may wait for a slot (default 32); more are refused (429)")
    parser.add_argument("--token", metavar="TOKEN",
                        help="the token every request must carry (default: a random one when bound to "
                             "anything but this machine; none on 127.0.0.1)")
    parser.add_argument("--no-token", action="store_true",
                        help="require no token even when bound to other machines (anyone who can reach "
                             "the port can start jobs)")
    parser.add_argument("--data-dir", type=Path, metavar="DIR",
                        help="folder for the jobs' files (default: a folder in the system's temporary "
                             "folder; emptied at start of what servers that are gone left)")
    parser.set_defaults(func=run)


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only."""
    from rocsafe_dbn.app.server import LOOPBACK_HOSTS

    return host.lower() in LOOPBACK_HOSTS or host.startswith("127.")


def allowed_hosts(host: str, token: str | None) -> frozenset[str] | None:
    """Host header values the server answers to: the loopback names and the bound host; any
    when bound to every address with a token (the token, not the name, keeps strangers out)."""
    from rocsafe_dbn.app.server import LOOPBACK_HOSTS

    if host in WILDCARD_HOSTS:
        return None if token is not None else LOOPBACK_HOSTS | {_machine_name()}
    return LOOPBACK_HOSTS | {host.lower()}


def _machine_name() -> str:
    import socket

    return socket.gethostname().lower()


def uvicorn_config(app: Any, host: str, port: int, **overrides: Any):
    """The uvicorn configuration of ``serve``: connection limits and timeouts for slow
    clients (a connection that has not sent a request's headers within
    :data:`HEADER_TIMEOUT_S` is closed)."""
    import uvicorn

    options: dict[str, Any] = dict(
        host=host, port=port, log_level="warning", http=_header_timeout_protocol(),
        limit_concurrency=MAX_CONNECTIONS, timeout_keep_alive=KEEP_ALIVE_S,
        h11_max_incomplete_event_size=MAX_HEADER_BYTES, timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
        ws="none", lifespan="on",
    )
    options.update(overrides)
    return uvicorn.Config(app, **options)


def _header_timeout_protocol():
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class HeaderTimeoutProtocol(H11Protocol):
        """uvicorn's h11 protocol, closing a connection whose request headers are late."""

        _header_timer = None

        def connection_made(self, transport) -> None:  # type: ignore[override]
            super().connection_made(transport)
            self._arm()

        def _arm(self) -> None:
            self._disarm()
            self._header_timer = self.loop.call_later(HEADER_TIMEOUT_S, self._late)

        def _disarm(self) -> None:
            if self._header_timer is not None:
                self._header_timer.cancel()
                self._header_timer = None

        def _late(self) -> None:
            self._header_timer = None
            if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
                self.transport.close()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self.conn.their_state is not h11.IDLE:  # the headers are in
                self._disarm()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if not self.transport.is_closing():
                self._arm()  # the next request's headers

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

    return HeaderTimeoutProtocol


def run(args: argparse.Namespace) -> int:
    import threading
    import webbrowser

    import uvicorn

    from rocsafe_dbn.app import AppSettings, create_app

    if not 0 < args.port < 65536:
        raise ValueError(f"--port must be in 1..65535, got {args.port}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be a positive integer, got {args.jobs}")
    if args.queue < 0:
        raise ValueError(f"--queue must be a non-negative integer, got {args.queue}")
    if args.tiles is not None and not all(k in args.tiles for k in ("{z}", "{x}", "{y}")):
        raise ValueError(f"--tiles must be a URL template with {{z}}, {{x}} and {{y}}, got {args.tiles!r}")
    if args.token is not None and args.no_token:
        raise ValueError("give --token or --no-token, not both")
    if args.token is not None and (len(args.token) < 8 or not args.token.isprintable() or " " in args.token):
        raise ValueError("--token must be at least 8 printable characters without spaces")
    loopback = is_loopback(args.host)
    token = args.token
    if token is None and not loopback and not args.no_token:
        token = secrets.token_urlsafe(24)
    if args.no_token and not loopback:
        print(f"warning: --no-token on {args.host}: anyone who can reach port {args.port} can start "
              "jobs and read their results", file=sys.stderr)
    app = create_app(AppSettings(tiles=args.tiles, max_running=args.jobs, max_queued=args.queue,
                                 token=token, allowed_hosts=allowed_hosts(args.host, token),
                                 data_dir=args.data_dir))
    shown = "localhost" if args.host in ("127.0.0.1",) + WILDCARD_HOSTS else args.host
    if ":" in shown:
        shown = f"[{shown}]"
    url = f"http://{shown}:{args.port}/" + (f"?token={token}" if token else "")
    print(f"mission designer at {url} (API reference at http://{shown}:{args.port}/docs); "
          "Ctrl-C stops it", flush=True)
    if not loopback:
        print(f"note: bound to {args.host}, so other machines can reach it", file=sys.stderr)
    if args.open:
        threading.Timer(1.0, webbrowser.open, args=(url,)).start()
    uvicorn.Server(uvicorn_config(app, args.host, args.port)).run()
    return 0
