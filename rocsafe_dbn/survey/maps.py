"""Maps of a route plan: a static PNG (matplotlib) and an interactive HTML page (folium/Leaflet).

Both show the same layers: the survey polygon (if given), the waypoints, one route per
drone in its own colour (every sortie, depot legs included) and the depots (one per drone,
possibly shared). The PNG is
drawn in the grid's output frame (``lon``/``lat`` degrees with the aspect set for the
latitude, or planar metres); the HTML map needs a WGS84 grid.
"""

from __future__ import annotations

import math
from os import PathLike

import numpy as np

from rocsafe_dbn.survey.grid import WaypointGrid
from rocsafe_dbn.survey.polygon import SurveyPolygon
from rocsafe_dbn.survey.route_export import depot_output_coordinates
from rocsafe_dbn.survey.routing.plan import RoutePlan, SurveyProblem

__all__ = ["drone_colours", "plan_figure", "write_plan_html", "write_plan_png"]


def drone_colours(count: int) -> list[str]:
    """``count`` distinct hex colours (matplotlib's ``tab10``, then ``tab20``)."""
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    cmap = colormaps["tab10" if count <= 10 else "tab20"]
    return [to_hex(cmap(i % cmap.N)) for i in range(count)]


def _paths(plan: RoutePlan, out: np.ndarray, depots: list[tuple[float, float]]) -> list[np.ndarray]:
    paths = []
    for route in plan.routes:
        depot = depots[route.drone]
        pts = [depot]
        for sortie in route.sorties:
            pts.extend(map(tuple, out[sortie].tolist()))
            pts.append(depot)
        paths.append(np.asarray(pts, dtype=float))
    return paths


def plan_figure(
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    polygon: SurveyPolygon | None = None,
    title: str | None = None,
):
    """A matplotlib figure of the plan (see the module docstring); the caller closes it."""
    import matplotlib

    if matplotlib.get_backend().lower() not in {"agg", "module://matplotlib_inline.backend_inline"}:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = grid.lonlat if grid.lonlat is not None else grid.xy
    depots = [depot_output_coordinates(grid, problem, k) for k in range(problem.k)]
    fig, ax = plt.subplots(figsize=(7, 6))
    if polygon is not None:
        for ring in (polygon.exterior, *polygon.holes):
            closed = np.vstack([ring, ring[:1]])
            ax.plot(closed[:, 0], closed[:, 1], color="0.3", lw=1.2)
    ax.scatter(out[:, 0], out[:, 1], s=6, color="0.55", zorder=2, label="waypoints")
    for route, path, colour in zip(plan.routes, _paths(plan, out, depots), drone_colours(problem.k)):
        label = f"drone {route.drone}: {route.length_m:.0f} m, {route.time_s:.0f} s"
        if len(route.sorties) > 1:
            label += f", {len(route.sorties)} sorties"
        ax.plot(path[:, 0], path[:, 1], color=colour, lw=1.3, zorder=3, label=label)
    ax.scatter([d[0] for d in depots], [d[1] for d in depots], marker="*", s=220, color="k", zorder=4, label="depot")
    if grid.lonlat is not None:
        ax.set_aspect(1.0 / math.cos(math.radians(float(np.mean(out[:, 1])))))
        ax.set_xlabel("longitude (deg)")
        ax.set_ylabel("latitude (deg)")
        ax.ticklabel_format(useOffset=False)
    else:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    ax.set_title(
        title
        or f"{problem.k} drone(s), longest {plan.longest_time_s:.0f} s "
        f"(bound {plan.lower_bound_time_s:.0f} s, {plan.ratio_to_bound:.3f}x)"
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return fig


def write_plan_png(
    path: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    polygon: SurveyPolygon | None = None,
    title: str | None = None,
) -> None:
    """Save :func:`plan_figure` as a PNG (150 dpi)."""
    import matplotlib.pyplot as plt

    fig = plan_figure(plan, problem, grid, polygon, title)
    try:
        fig.savefig(path, dpi=150)
    finally:
        plt.close(fig)


def write_plan_html(
    path: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    polygon: SurveyPolygon | None = None,
) -> None:
    """Save an interactive Leaflet map (folium) with one toggleable layer per element.

    Raises
    ------
    ValueError
        For a planar grid (web maps need latitude and longitude).
    """
    import folium

    if grid.lonlat is None:
        raise ValueError("an HTML map needs a WGS84 (lat/lon) grid, got a planar one")
    depots = [depot_output_coordinates(grid, problem, k) for k in range(problem.k)]
    latlon = grid.lonlat[:, ::-1]
    fmap = folium.Map(location=[float(latlon[:, 0].mean()), float(latlon[:, 1].mean())], zoom_start=17,
                      max_zoom=22, tiles="OpenStreetMap")
    if polygon is not None and polygon.crs.value == "WGS84":
        layer = folium.FeatureGroup(name="polygon")
        for ring in (polygon.exterior, *polygon.holes):
            folium.Polygon(ring[:, ::-1].tolist(), color="#333333", weight=2, fill=False).add_to(layer)
        layer.add_to(fmap)
    points = folium.FeatureGroup(name="waypoints")
    for i, (lat, lon) in enumerate(latlon.tolist()):
        folium.CircleMarker([lat, lon], radius=2, color="#777777", fill=True, tooltip=f"waypoint {i}").add_to(points)
    points.add_to(fmap)
    paths = _paths(plan, grid.lonlat, depots)
    for route, path_, colour in zip(plan.routes, paths, drone_colours(problem.k)):
        layer = folium.FeatureGroup(name=f"drone {route.drone}")
        folium.PolyLine(
            path_[:, ::-1].tolist(), color=colour, weight=3,
            tooltip=f"drone {route.drone}: {route.length_m:.0f} m, {route.time_s:.0f} s, "
            f"{len(route.sorties)} sortie(s)",
        ).add_to(layer)
        layer.add_to(fmap)
    for lon0, lat0 in dict.fromkeys(depots):
        drones = ", ".join(str(k) for k, d in enumerate(depots) if d == (lon0, lat0))
        folium.Marker([lat0, lon0], tooltip=f"depot (drone {drones})",
                      icon=folium.Icon(color="black", icon="home")).add_to(fmap)
    folium.LayerControl().add_to(fmap)
    fmap.save(str(path))
