"""The lattice's placement against uncovered boundary: corner anchor against centred.

    python experiments/survey/lattice_anchor.py [--step 0.25]

For each of the source's regions at its spacing, the number of waypoints and the radius
of the largest empty circle centred inside the polygon (the farthest any point of the
polygon is from its nearest waypoint), for ``anchor="corner"`` (the source's method) and
``anchor="centre"``. The radius is the maximum over a ``--step`` metre lattice of points
inside the polygon and its boundary densified at ``step / 2``: a lower estimate of the true
radius by at most ``step / sqrt(2)``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import shapely
from scipy.spatial import cKDTree

from rocsafe_dbn.survey import read_polygon_geojson, waypoint_grid

REGIONS = Path(__file__).resolve().parent / "regions"
SPACING = {"rectangle": (23.0, 25.0), "triangle": (23.0, 25.0), "hexagon": (32.0, 38.0)}


def empty_circle(shape, waypoints: np.ndarray, step: float) -> float:
    """Largest distance from a sampled point of ``shape`` (inside or on it) to ``waypoints``."""
    x0, y0, x1, y1 = shape.bounds
    xs, ys = np.meshgrid(np.arange(x0, x1 + step, step), np.arange(y0, y1 + step, step))
    xs, ys = xs.ravel(), ys.ravel()
    inside = shapely.contains_xy(shape, xs, ys)
    ring = shapely.segmentize(shape.exterior, step / 2)
    edge = shapely.get_coordinates(ring)
    samples = np.vstack([np.column_stack([xs[inside], ys[inside]]), edge])
    dist, _ = cKDTree(waypoints).query(samples)
    return float(dist.max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.25, help="sampling step, metres")
    args = parser.parse_args()
    print(f"{'region':<10} {'spacing m':>10} {'anchor':>7} {'points':>6} {'empty circle m':>14}")
    for name, (dy, dx) in SPACING.items():
        polygon = read_polygon_geojson(REGIONS / f"{name}.geojson")
        for anchor in ("corner", "centre"):
            grid = waypoint_grid(polygon, dy, dx, anchor=anchor)
            radius = empty_circle(polygon.local_shape, grid.xy, args.step)
            print(f"{name:<10} {f'{dy:g} x {dx:g}':>10} {anchor:>7} {grid.n_points:>6} {radius:>14.2f}")


if __name__ == "__main__":
    main()
