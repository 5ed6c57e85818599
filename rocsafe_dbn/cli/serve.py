"""``rocsafe-dbn serve``: the mission designer, a local web app (see rocsafe_dbn.app)."""

from __future__ import annotations

import argparse
import sys

from rocsafe_dbn.cli._help import HelpFormatter, examples


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        formatter_class=HelpFormatter,
        epilog=examples(
            'rocsafe-dbn serve --open                 # then the page at http://localhost:8765/',
        ),
        help="the mission designer: draw the scene, grid it, plan routes, search, export (web app)",
        description=(
            "Start a local web server with the mission-designer page and its JSON API "
            "(reference at /docs). Everything it needs is served locally: without --tiles "
            "the map shows the scene on a plain background with a scale and coordinates."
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
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import threading
    import webbrowser

    import uvicorn

    from rocsafe_dbn.app import AppSettings, create_app

    if not 0 < args.port < 65536:
        raise ValueError(f"--port must be in 1..65535, got {args.port}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be a positive integer, got {args.jobs}")
    if args.tiles is not None and not all(k in args.tiles for k in ("{z}", "{x}", "{y}")):
        raise ValueError(f"--tiles must be a URL template with {{z}}, {{x}} and {{y}}, got {args.tiles!r}")
    app = create_app(AppSettings(tiles=args.tiles, max_running=args.jobs))
    shown = "localhost" if args.host in ("127.0.0.1", "0.0.0.0", "::") else args.host
    url = f"http://{shown}:{args.port}/"
    print(f"mission designer at {url} (API reference at {url}docs); Ctrl-C stops it", flush=True)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"note: bound to {args.host}, so other machines can reach it", file=sys.stderr)
    if args.open:
        threading.Timer(1.0, webbrowser.open, args=(url,)).start()
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0
