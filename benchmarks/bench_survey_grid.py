"""Waypoint-grid generation time for 1e4, 1e5 and 1e6 points, planar and WGS84.

Run with ``python benchmarks/bench_survey_grid.py``. The polygon is the source's hexagon
(the source's), scaled about its centre in local metres so that a fixed 10 m spacing
gives the target number of points; the planar case uses the same shape in metres.
Each time is the best of three runs of :func:`rocsafe_dbn.survey.waypoint_grid`: wall
clock and this process's CPU time (the two differ when other work shares the machine).
"""

from __future__ import annotations

import time

import numpy as np

from rocsafe_dbn.survey import SurveyPolygon, waypoint_grid

HEXAGON_LATLON = [
    (53.2782526061, -9.0610624609),
    (53.2803800539, -9.06409255),
    (53.2781933786, -9.0671226391),
    (53.27621, -9.0671226391),
    (53.27402, -9.06409255),
    (53.27615, -9.0610624609),
]
SPACING_M = 10.0


def _polygons(target: int) -> tuple[SurveyPolygon, SurveyPolygon]:
    hexagon = SurveyPolygon.from_latlon(HEXAGON_LATLON)
    assert hexagon.projection is not None
    ring = np.asarray(hexagon.local_shape.exterior.coords)[:-1]
    scale = np.sqrt(target * SPACING_M**2 / hexagon.local_shape.area)
    scaled = ring * scale
    lon, lat = hexagon.projection.to_lonlat(scaled[:, 0], scaled[:, 1])
    return SurveyPolygon.planar(scaled), SurveyPolygon.from_lonlat(np.column_stack([lon, lat]))


def _best_time(polygon: SurveyPolygon) -> tuple[float, float, int]:
    wall = cpu = np.inf
    n = 0
    for _ in range(3):
        start, start_cpu = time.perf_counter(), time.process_time()
        grid = waypoint_grid(polygon, SPACING_M, SPACING_M)
        wall = min(wall, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - start_cpu)
        n = grid.n_points
    return wall, cpu, n


def main() -> None:
    print(f"waypoint_grid, hexagon scaled for {SPACING_M:g} m spacing (best of 3)")
    head = f"{'points':>8} {'wall s':>7} {'cpu s':>7}"
    print(f"{'target':>9} | planar {head} | WGS84 {head}")
    print("-" * 74)
    for target in (10_000, 100_000, 1_000_000):
        cells = []
        for polygon in _polygons(target):
            wall, cpu, n = _best_time(polygon)
            cells.append(f"{n:>8} {wall:>7.3f} {cpu:>7.3f}")
        print(f"{target:>9} | planar {cells[0]} | WGS84 {cells[1]}")


if __name__ == "__main__":
    main()
