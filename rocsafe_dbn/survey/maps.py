"""Maps of a route plan: a static PNG (matplotlib) and a self-contained HTML page (Leaflet).

Both show the same layers: the survey polygon (if given), the waypoints, one route per
drone in its own colour (every sortie, depot legs included) and the depots (one per drone,
possibly shared). The PNG is
drawn in the grid's output frame (``lon``/``lat`` degrees with the aspect set for the
latitude, or planar metres); the HTML map needs a WGS84 grid. The HTML page inlines
Leaflet (from the ``xstatic-leaflet`` package) and the plan, so it works offline: with no
tile layer it draws the scene on a plain background with a scale and the coordinates
under the pointer.
"""

from __future__ import annotations

import html
import json
import math
from os import PathLike
from pathlib import Path

import numpy as np

from rocsafe_dbn.survey.grid import WaypointGrid
from rocsafe_dbn.survey.polygon import CRS, SurveyPolygon, polygon_to_geojson
from rocsafe_dbn.survey.route_export import depot_output_coordinates, routes_to_geojson
from rocsafe_dbn.survey.routing.plan import RoutePlan, SurveyProblem

__all__ = [
    "drone_colours",
    "leaflet_files",
    "plan_figure",
    "plan_map_html",
    "write_plan_html",
    "write_plan_png",
]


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
    from matplotlib.ticker import MaxNLocator

    out = grid.lonlat if grid.lonlat is not None else grid.xy
    depots = [depot_output_coordinates(grid, problem, k) for k in range(problem.k)]
    # Size the figure to the area's shape (in metres), so that the map, not white space,
    # fills the canvas; the legend goes underneath, where it does not squeeze the map.
    span = np.ptp(np.vstack([grid.xy, problem.depots]), axis=0)
    ratio = float(np.clip((span[1] + 1.0) / (span[0] + 1.0), 0.3, 2.0))  # height / width
    legend_rows = math.ceil((problem.k + 2) / 3)
    width = 8.0
    fig, ax = plt.subplots(figsize=(width, width * ratio + 0.9 + 0.25 * legend_rows))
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
        # Longitudes print with many digits: few ticks, so that their labels never meet.
        ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    else:
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    ax.set_title(
        title
        or f"{problem.k} drone(s), longest {plan.longest_time_s:.0f} s "
        f"(bound {plan.lower_bound_time_s:.0f} s, {plan.ratio_to_bound:.3f}x)"
    )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, fontsize=8, frameon=False)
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
    """Save :func:`plan_figure` as a PNG (150 dpi, cropped to its contents)."""
    import matplotlib.pyplot as plt

    fig = plan_figure(plan, problem, grid, polygon, title)
    try:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    finally:
        plt.close(fig)


def leaflet_files() -> Path:
    """The folder of Leaflet's ``leaflet.js`` and ``leaflet.css`` (the ``xstatic-leaflet`` package)."""
    import xstatic.pkg.leaflet

    return Path(xstatic.pkg.leaflet.BASE_DIR)


# The map page's own script: reads the plan document from the page and draws its layers.
# Circle markers and a non-collapsed layer control need none of Leaflet's images.
_MAP_SCRIPT = """
(function () {
  var doc = JSON.parse(document.getElementById("plan-data").textContent);
  var map = L.map("map", {maxZoom: 23});
  if (doc.tiles) { L.tileLayer(doc.tiles, {maxZoom: 23, maxNativeZoom: 19}).addTo(map); }
  L.control.scale({imperial: false}).addTo(map);
  var overlays = {};
  function swap(c) { return [c[1], c[0]]; }
  if (doc.polygon) {
    overlays.polygon = L.polygon(doc.polygon.geometry.coordinates.map(function (ring) {
      return ring.map(swap);
    }), {color: "#333333", weight: 2, fill: false}).addTo(map);
  }
  var points = L.featureGroup(), depots = L.featureGroup();
  doc.routes.features.forEach(function (f) {
    var p = f.properties;
    if (f.geometry.type === "LineString") {
      var line = L.polyline(f.geometry.coordinates.map(swap), {color: doc.colours[p.drone], weight: 3})
        .bindTooltip("drone " + p.drone + ": " + p.length_m.toFixed(0) + " m, " +
                     p.time_s.toFixed(0) + " s, " + p.sorties + " sortie(s)");
      overlays["drone " + p.drone] = L.featureGroup([line]).addTo(map);
    } else if (p.role === "depot") {
      L.circleMarker(swap(f.geometry.coordinates), {radius: 7, color: "#000000", weight: 2,
        fillColor: "#ffffff", fillOpacity: 1}).bindTooltip("depot (drone " + p.drones.join(", ") + ")")
        .addTo(depots);
    } else {
      L.circleMarker(swap(f.geometry.coordinates), {radius: 2, color: "#777777", weight: 1,
        fillOpacity: 0.8}).bindTooltip("waypoint " + p.index).addTo(points);
    }
  });
  overlays.waypoints = points.addTo(map);
  overlays.depots = depots.addTo(map);
  L.control.layers(null, overlays, {collapsed: false}).addTo(map);
  var all = L.featureGroup(Object.keys(overlays).map(function (k) { return overlays[k]; }));
  map.fitBounds(all.getBounds(), {padding: [20, 20]});
  var where = L.control({position: "bottomright"});
  where.onAdd = function () {
    var div = L.DomUtil.create("div", "coordinates");
    map.on("mousemove", function (e) {
      div.textContent = "lat " + e.latlng.lat.toFixed(6) + ", lon " + e.latlng.lng.toFixed(6);
    });
    return div;
  };
  where.addTo(map);
})();
"""

_MAP_STYLE = """
html, body, #map { height: 100%; margin: 0; }
#map { background: #f4f4ef; }
.coordinates { background: rgba(255, 255, 255, 0.8); padding: 2px 6px; font: 12px sans-serif; }
"""


def _script_json(value: object) -> str:
    # "</" would end the script element early; JSON allows the escaped form.
    return json.dumps(value).replace("</", "<\\/")


def plan_map_html(
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    polygon: SurveyPolygon | None = None,
    tiles: str | None = None,
    title: str | None = None,
) -> str:
    """A self-contained HTML page of the plan (see the module docstring).

    Parameters
    ----------
    plan, problem, grid:
        The plan, the problem it solves and the waypoints it visits (WGS84).
    polygon:
        Survey area to outline (WGS84), or ``None``.
    tiles:
        A tile URL template (``https://.../{z}/{x}/{y}.png``) to draw under the plan, or
        ``None`` for a plain background (nothing is fetched).
    title:
        The page title.

    Raises
    ------
    ValueError
        For a planar grid or polygon (web maps need latitude and longitude).
    """
    if grid.lonlat is None:
        raise ValueError("an HTML map needs a WGS84 (lat/lon) grid, got a planar one")
    if polygon is not None and polygon.crs is not CRS.WGS84:
        raise ValueError("an HTML map needs a WGS84 (lat/lon) polygon, got a planar one")
    document = {
        "routes": routes_to_geojson(plan, problem, grid),
        "polygon": polygon_to_geojson(polygon) if polygon is not None else None,
        "colours": drone_colours(problem.k),
        "tiles": tiles,
    }
    folder = leaflet_files()
    css = (folder / "leaflet.css").read_text(encoding="utf-8")
    js = (folder / "leaflet.js").read_text(encoding="utf-8")
    heading = title or (
        f"{problem.k} drone(s), longest route {plan.longest_time_s:.0f} s "
        f"(lower bound {plan.lower_bound_time_s:.0f} s)"
    )
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{html.escape(heading)}</title>\n"
        f"<style>\n{css}\n{_MAP_STYLE}</style>\n<script>\n{js}\n</script>\n</head>\n<body>\n"
        "<div id=\"map\"></div>\n"
        f"<script type=\"application/json\" id=\"plan-data\">{_script_json(document)}</script>\n"
        f"<script>{_MAP_SCRIPT}</script>\n</body>\n</html>\n"
    )


def write_plan_html(
    path: str | PathLike[str],
    plan: RoutePlan,
    problem: SurveyProblem,
    grid: WaypointGrid,
    polygon: SurveyPolygon | None = None,
    tiles: str | None = None,
) -> None:
    """Save :func:`plan_map_html` to ``path`` (one file, no network needed to view it).

    Raises
    ------
    ValueError
        For a planar grid (web maps need latitude and longitude).
    """
    Path(path).write_text(plan_map_html(plan, problem, grid, polygon, tiles), encoding="utf-8")
