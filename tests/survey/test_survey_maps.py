"""The PNG route map: the map fills its canvas and its tick labels stay apart."""

import itertools

import pytest

from rocsafe_dbn.survey.drones import DroneSpec
from rocsafe_dbn.survey.grid import waypoint_grid
from rocsafe_dbn.survey.maps import plan_figure, write_plan_png
from rocsafe_dbn.survey.polygon import SurveyPolygon
from rocsafe_dbn.survey.routing import Method, SurveyProblem, plan_routes

# About 985 m x 560 m near Galway: 25 x 40 = 1000 waypoints at 23 m x 25 m.
CORNERS = [(53.27819, -9.06712), (53.28323, -9.06712), (53.28323, -9.05233), (53.27819, -9.05233)]


@pytest.fixture(scope="module")
def thousand():
    polygon = SurveyPolygon.from_latlon(CORNERS)
    grid = waypoint_grid(polygon, 23, 25)
    problem = SurveyProblem(grid.xy, grid.xy[0], (DroneSpec(),) * 3)
    return polygon, grid, problem, plan_routes(problem, Method.NEAREST)


def test_the_map_fills_most_of_the_canvas(thousand):
    import matplotlib.pyplot as plt

    polygon, grid, problem, plan = thousand
    assert grid.n_points == 1000
    fig = plan_figure(plan, problem, grid, polygon)
    try:
        fig.canvas.draw()
        axes, canvas = fig.axes[0].get_window_extent(), fig.bbox
        # Before, a third of the canvas; the legend and labels need some of it.
        assert axes.width * axes.height >= 0.5 * canvas.width * canvas.height
        labels = [t.get_window_extent() for t in fig.axes[0].get_xticklabels() if t.get_text()]
        assert len(labels) >= 3
        for a, b in itertools.combinations(labels, 2):
            assert not a.overlaps(b)
    finally:
        plt.close(fig)


def test_png_is_written(thousand, tmp_path):
    polygon, grid, problem, plan = thousand
    write_plan_png(tmp_path / "plan.png", plan, problem, grid, polygon)
    assert (tmp_path / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
