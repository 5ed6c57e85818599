"""The app's search job against ``rocsafe-dbn simulate`` on the search it exports.

    python benchmarks/bench_app_search.py [--runs 200] [--repeat 3]

The page's default search (the four strategies random, sweep, epsilon-greedy and saccadic, one
drone, one target, fpr = fnr model = truth as the page sets them, 200 runs) on the source's
rectangle surveyed at 23 m x 25 m (160 cells): the job as a server worker runs it
(``work.execute("search", ...)``: the experiment, the page's replay of run 0, the exports),
then ``rocsafe-dbn simulate --json --no-store`` on the job's exported ``search.toml``, both as
whole processes (wall clock, median of ``--repeat``), after one warm-up of each so numba's
cache is loaded, not compiled. The job used to simulate block 0 again per strategy to replay
run 0 (issue 22, case 17b); it now replays the experiment's own trace. Runs on any checkout
(set ``PYTHONPATH`` to it): the two sides use only the app's worker entry point and the CLI.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RECTANGLE = [(53.2781933786, -9.0671226391), (53.2803800539, -9.067182416),
             (53.2804392784, -9.0611222377), (53.2782526061, -9.0610624609)]

JOB = """
import json, sys
from rocsafe_dbn.app import work
from rocsafe_dbn.app.schemas import SearchBody
body = SearchBody.model_validate(json.loads(sys.argv[1])).model_dump()
work.execute("search", body, sys.argv[2])
"""

# The installed ``rocsafe-dbn`` script, from the checkout on PYTHONPATH.
CLI = "import sys; from rocsafe_dbn.cli.main import main; sys.exit(main(sys.argv[1:]))"


def body(runs: int) -> dict:
    from rocsafe_dbn.survey import CRS, points_to_geojson, polygon_from_geojson, waypoint_grid

    ring = [[lon, lat] for lat, lon in RECTANGLE]
    polygon = polygon_from_geojson({"type": "Polygon", "coordinates": [ring + ring[:1]]},
                                   crs=CRS.WGS84)
    points = points_to_geojson(waypoint_grid(polygon, 23.0, 25.0))
    config = {"search": {"strategy": ["random", "sweep", "epsilon_greedy", "saccadic"],
                         "agents": 1, "targets": 1},
              "sensor": {"fpr": 0.2, "fnr": 0.15}, "model": {"fpr": 0.2, "fnr": 0.15},
              "run": {"runs": runs, "seed": 0}}
    return {"config": config, "points": points}


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    request = json.dumps(body(args.runs))
    with tempfile.TemporaryDirectory() as tmp:
        page, cli = [], []
        for k in range(args.repeat + 1):  # the first of each is the warm-up
            folder = Path(tmp) / f"job{k}"
            folder.mkdir()
            page.append(timed([sys.executable, "-c", JOB, request, str(folder)]))
            toml = folder / "exports" / "search.toml"
            cli.append(timed([sys.executable, "-c", CLI, "simulate", str(toml),
                              "--json", "--no-store"]))
        replays = json.loads((Path(tmp) / "job0" / "view.json").read_text())["replays"]
    page_s, cli_s = statistics.median(page[1:]), statistics.median(cli[1:])
    print(f"page search job (worker process): {page_s:.2f} s  (runs {', '.join(f'{t:.2f}' for t in page[1:])})")
    print(f"rocsafe-dbn simulate search.toml:   {cli_s:.2f} s  (runs {', '.join(f'{t:.2f}' for t in cli[1:])})")
    print(f"page / CLI: {page_s / cli_s:.2f}; run 0 of each strategy replayed, "
          f"ttd {[r['ttd'] for r in replays]}")


if __name__ == "__main__":
    main()
