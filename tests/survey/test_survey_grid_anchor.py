"""Where the lattice sits in the bounding box: the source's corner anchor, or centred."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rocsafe_dbn.cli.main import main
from rocsafe_dbn.survey.grid import Anchor, waypoint_grid
from rocsafe_dbn.survey.points_io import read_points_geojson
from rocsafe_dbn.survey.polygon import SurveyPolygon

# 100 m x 50 m at 30 m: 4 columns and 2 rows fit, leaving 10 m east-west and 20 m
# north-south over.
RECTANGLE = SurveyPolygon.planar([(0, 0), (100, 0), (100, 50), (0, 50)])
CORNERS = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 50.0], [0.0, 50.0]])


def _farthest_corner(xy: np.ndarray) -> float:
    return float(np.linalg.norm(CORNERS[:, None] - xy[None], axis=2).min(axis=1).max())


def test_corner_anchor_is_the_default_and_leaves_the_far_strips():
    grid = waypoint_grid(RECTANGLE, 30, 30)
    assert grid.origin == (0.0, 0.0)
    assert sorted(set(grid.xy[:, 0])) == [0, 30, 60, 90] and sorted(set(grid.xy[:, 1])) == [0, 30]
    # (100, 50) is sqrt(10^2 + 20^2) from (90, 30).
    assert _farthest_corner(grid.xy) == pytest.approx(np.hypot(10, 20))


def test_centre_anchor_splits_the_leftover():
    grid = waypoint_grid(RECTANGLE, 30, 30, anchor="centre")
    assert grid.origin == pytest.approx((5.0, 10.0))
    assert sorted(set(grid.xy[:, 0])) == pytest.approx([5, 35, 65, 95])
    assert sorted(set(grid.xy[:, 1])) == pytest.approx([10, 40])
    assert grid.n_points == 8 and grid.shape == (2, 4)
    # Every corner is sqrt(5^2 + 10^2) from its nearest waypoint.
    assert _farthest_corner(grid.xy) == pytest.approx(np.hypot(5, 10))
    assert waypoint_grid(RECTANGLE, 30, 30, anchor=Anchor.CENTRE).origin == grid.origin
    assert waypoint_grid(RECTANGLE, 30, 30, anchor="center").origin == grid.origin


def test_bad_anchor_is_named():
    with pytest.raises(ValueError, match="anchor must be 'corner' or 'centre', got 'middle'"):
        waypoint_grid(RECTANGLE, 30, 30, anchor="middle")


def test_cli_anchor_round_trips_through_the_points_file(tmp_path, capsys):
    polygon = tmp_path / "rect.geojson"
    polygon.write_text(json.dumps({"type": "Polygon", "coordinates": [CORNERS.tolist() + [[0.0, 0.0]]]}))
    out = tmp_path / "points.geojson"
    assert main(["grid", str(polygon), "--planar", "--spacing", "30", "30", "--anchor", "centre",
                 "-o", str(out)]) == 0
    back = read_points_geojson(out)
    assert back.origin == pytest.approx((5.0, 10.0))
    np.testing.assert_allclose(back.xy, waypoint_grid(RECTANGLE, 30, 30, anchor="centre").xy)
