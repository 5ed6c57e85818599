// The mission designer page: draws on a Leaflet map and talks to the JSON API.
// The server validates everything; this script only collects the inputs and shows
// the answers (errors beside the field they name).
"use strict";

const $ = (id) => document.getElementById(id);
const state = {
  settings: null, vertices: [], holes: [], markers: [], points: null, depot: null, picking: null,
  plan: null, search: null, replayTimer: null,
  // Re-planning: the waypoint markers by index, those marked done since the plan shown, those
  // an earlier re-plan recorded as done, and the drones ticked lost.
  waypointMarkers: [], done: new Set(), doneBefore: new Set(), lost: new Set(),
  // Bumped by every change of the polygon; a grid, plan or search made of an older scene is stale.
  scene: 0, gridScene: -1,
};

// --- the map ----------------------------------------------------------------------------
const map = L.map("map", {maxZoom: 23}).setView([53.2793, -9.0641], 16);
L.control.scale({imperial: false}).addTo(map);
const coordinates = L.control({position: "bottomright"});
coordinates.onAdd = () => {
  const div = L.DomUtil.create("div", "coordinates");
  div.id = "coordinates";
  map.on("mousemove", (e) => {
    div.textContent = `lat ${e.latlng.lat.toFixed(6)}, lon ${e.latlng.lng.toFixed(6)}`;
  });
  return div;
};
coordinates.addTo(map);
const scene = L.polygon([], {color: "#c0392b", weight: 2, fillOpacity: 0.08, interactive: false,
                             className: "scene"}).addTo(map);
const waypointLayer = L.featureGroup().addTo(map);
// The search's belief, under the routes and waypoints (its own pane, below the overlays).
map.createPane("belief").style.zIndex = 350;
const beliefLayer = L.featureGroup().addTo(map);
const beliefRenderer = L.svg({pane: "belief"});
const routeLayer = L.featureGroup().addTo(map);
const depotLayer = L.featureGroup().addTo(map);
const legend = L.control({position: "topright"});
legend.onAdd = () => {
  const box = Object.assign(L.DomUtil.create("div", "legend"), {id: "route-legend", hidden: true});
  L.DomEvent.disableClickPropagation(box);  // its "lost" boxes are not clicks on the scene
  return box;
};
legend.addTo(map);
const beliefLegend = L.control({position: "bottomleft"});
beliefLegend.onAdd = () => {
  const box = Object.assign(L.DomUtil.create("div", "legend belief-legend"), {id: "belief-legend", hidden: true});
  box.innerHTML = '<div id="belief-legend-title" class="key"></div>' +
    '<svg id="belief-map-colourbar" xmlns="http://www.w3.org/2000/svg"></svg>' +
    '<div class="key"><span class="target-key"></span> true target' +
    ' <span class="drone-key"></span> drone</div>';
  return box;
};
beliefLegend.addTo(map);

// --- talking to the server ------------------------------------------------------------------
async function api(method, path, body) {
  const options = {method, headers: {}};
  if (body !== undefined) {
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body);
  }
  const response = await fetch(path, options);
  const data = await response.json().catch(() => ({error: `${response.status} ${response.statusText}`}));
  if (!response.ok) {
    const error = new Error(data.error || response.statusText);
    error.field = data.field;
    throw error;
  }
  return data;
}

// Show an error beside the field it names (its first part: "drones.1.speed_m_s" -> drones).
function showError(error, fallback) {
  const field = (error.field || "").split(".")[0];
  const target = (field && $(`err-${field}`)) || $(fallback);
  target.textContent = error.message;
}

function clearErrors(section) {
  $(section).querySelectorAll(".error").forEach((e) => { e.textContent = ""; });
}

// Every action starts from a clean page: an error stays only until the operator acts again.
function clearAllErrors() {
  document.querySelectorAll("#panel .error").forEach((e) => { e.textContent = ""; });
}

function fieldError(field, message) {
  return Object.assign(new Error(message), {field});
}

const number = (id) => { const v = $(id).value.trim(); return v !== "" && isFinite(v) ? Number(v) : v; };

// --- 1. scene -------------------------------------------------------------------------------
const closed = (ring) => [...ring, ring[0]];

// The polygon as GeoJSON (exterior ring, then its holes), or null before it has 3 vertices.
function polygonGeometry() {
  if (state.vertices.length < 3) return null;
  const lonlat = (ring) => closed(ring.map((p) => [p.lng, p.lat]));
  return {type: "Polygon", coordinates: [lonlat(state.vertices), ...state.holes.map(lonlat)]};
}

function drawScene() {
  scene.setLatLngs(state.holes.length ? [state.vertices, ...state.holes] : state.vertices);
}

// The exterior ring's vertices (editable) and the holes (kept as loaded; drawn and sent).
function setVertices(latlngs, holes = []) {
  state.markers.forEach((m) => m.remove());
  state.vertices = latlngs.map((p) => L.latLng(p));
  state.holes = holes.map((ring) => ring.map((p) => L.latLng(p)));
  state.markers = state.vertices.map((p, i) => vertexMarker(p, i));
  sceneChanged();
}

function vertexMarker(latlng, index) {
  const marker = L.marker(latlng, {draggable: true,
    icon: L.divIcon({className: "vertex", iconSize: [12, 12]})}).addTo(map);
  marker.on("drag", (e) => {
    state.vertices[state.markers.indexOf(marker)] = e.target.getLatLng();
    drawScene();
  });
  marker.on("dragend", sceneChanged);
  marker.on("contextmenu", () => {
    clearAllErrors();
    const i = state.markers.indexOf(marker);
    state.markers.splice(i, 1)[0].remove();
    state.vertices.splice(i, 1);
    sceneChanged();
  });
  return marker;
}

// What was made of the old scene (its grid, the routes over that grid, a search on its cells,
// their export links) no longer describes it: take it off the page.
function invalidate(what) {
  if (state.points) {
    state.points = null;
    waypointLayer.clearLayers();
    $("grid-info").textContent = `The ${what} changed: grid it again (Plan and Search re-grid it).`;
    $("grid-warning").textContent = "";
  }
  dropPlan();
  if (state.search && state.search.params.points) dropSearch();
  showExports();
  remember();
}

let measureTimer = null;
function sceneChanged() {
  state.scene += 1;
  // Below three vertices the polygon is gone, and its holes with it.
  if (state.vertices.length < 3) state.holes = [];
  drawScene();
  clearErrors("sec-scene");
  invalidate("scene");
  const n = state.vertices.length;
  if (n < 3) {
    $("scene-info").textContent = n ? `${n} vertex(es): at least 3 make a polygon` : "No vertices yet.";
    return;
  }
  clearTimeout(measureTimer);
  measureTimer = setTimeout(async () => {
    try {
      const m = await api("POST", "/api/scene", {polygon: polygonGeometry()});
      $("scene-info").textContent = `${m.vertices} vertices, area ${(m.area_m2 / 1e4).toFixed(3)} ha ` +
        `(${Math.round(m.area_m2)} m²), perimeter ${m.perimeter_m.toFixed(1)} m`;
    } catch (error) {
      $("scene-info").textContent = `${n} vertices`;
      showError(error, "err-polygon");
    }
  }, 150);
}

map.on("click", (e) => {
  clearAllErrors();
  if (state.picking !== null) { pickDepot(e.latlng); return; }
  state.vertices.push(e.latlng);
  state.markers.push(vertexMarker(e.latlng, state.vertices.length - 1));
  sceneChanged();
});

$("btn-clear-scene").onclick = () => { clearAllErrors(); setVertices([]); };

// The rings (exterior first, then the holes) of a GeoJSON Polygon, one-part MultiPolygon,
// Feature or FeatureCollection, each as open [lat, lon] vertices.
function polygonRings(doc) {
  if (doc === null || typeof doc !== "object") throw new Error("expected a GeoJSON object");
  if (doc.type === "FeatureCollection") {
    const found = (doc.features || []).filter((g) => g.geometry && /Polygon$/.test(g.geometry.type));
    if (found.length !== 1) throw new Error(`the file must hold one Polygon feature, it holds ${found.length}`);
    return polygonRings(found[0].geometry);
  }
  if (doc.type === "Feature") return polygonRings(doc.geometry);
  let rings;
  if (doc.type === "Polygon") rings = doc.coordinates;
  else if (doc.type === "MultiPolygon") {
    if (doc.coordinates.length !== 1) {
      throw new Error(`the MultiPolygon has ${doc.coordinates.length} parts; the page takes one polygon`);
    }
    rings = doc.coordinates[0];
  } else throw new Error(`expected a GeoJSON Polygon, got ${doc.type}`);
  return rings.map((ring) => {
    const open = ring.length > 1 && ring[0][0] === ring.at(-1)[0] && ring[0][1] === ring.at(-1)[1]
      ? ring.slice(0, -1) : ring;
    return open.map(([lon, lat]) => [lat, lon]);
  });
}

function setPolygon(doc) {
  const [exterior, ...holes] = polygonRings(doc);
  setVertices(exterior, holes);
}

function readFile(input, then, errorId) {
  const file = input.files[0];
  if (!file) return;
  if (state.settings && file.size > state.settings.max_body_bytes) {
    $(errorId).textContent = `${file.name} is ${file.size} bytes; the limit is ${state.settings.max_body_bytes}`;
    input.value = "";
    return;
  }
  file.text().then(then).catch((error) => { $(errorId).textContent = `${file.name}: ${error.message}`; })
    .finally(() => { input.value = ""; });
}

$("polygon-file").onchange = (e) => { clearAllErrors(); readFile(e.target, (text) => {
  setPolygon(JSON.parse(text));
  map.fitBounds(scene.getBounds(), {padding: [30, 30]});
}, "err-polygon"); };

// --- 2. grid ----------------------------------------------------------------------------------
function drawPoints(points) {
  state.points = points;
  state.gridScene = state.scene;
  waypointLayer.clearLayers();
  state.waypointMarkers = [];
  for (const f of points.features) {
    const [lon, lat] = f.geometry.coordinates;
    const index = f.properties.index;
    const marker = L.circleMarker([lat, lon], {radius: 3, weight: 1, color: "#555", fillOpacity: 0.7,
      className: "waypoint"}).bindTooltip(`waypoint ${index}`).addTo(waypointLayer);
    // With a plan shown, a click marks the waypoint done (not a vertex of the scene).
    marker.on("click", (e) => {
      if (!state.plan) return;
      L.DomEvent.stopPropagation(e);
      toggleDone(index);
    });
    state.waypointMarkers[index] = marker;
  }
  const [rows, cols] = points.lattice_shape;
  const n = points.features.length;
  $("grid-info").textContent = `${n} waypoint${n === 1 ? "" : "s"} on a ${rows} x ${cols} lattice`;
  $("spacing-dy").value = points.spacing_m[0];
  $("spacing-dx").value = points.spacing_m[1];
  const [dy, dx] = points.spacing_m;
  $("grid-warning").textContent = n === 1
    ? `Only 1 waypoint: the spacing (${dy} m x ${dx} m) is larger than the scene; make it smaller.`
    : (rows === 1 || cols === 1)
      ? `The grid is a single ${rows === 1 ? "row" : "column"}: the ${rows === 1 ? "north-south" : "east-west"} ` +
        `spacing is larger than the scene.`
      : "";
}

// The waypoints of the polygon as it is now (errors as the API's, naming the field).
async function makeGrid() {
  const polygon = polygonGeometry();
  if (!polygon) {
    throw fieldError("polygon", "Draw a polygon first: click the map at three or more points, or load a GeoJSON file.");
  }
  const scene = state.scene;
  const points = await api("POST", "/api/grid", {polygon,
    spacing_m: [number("spacing-dy"), number("spacing-dx")]});
  if (scene !== state.scene) throw fieldError("polygon", "The scene changed while it was being gridded: grid it again.");
  // A new grid: routes over the old one, and a search on its cells, are stale.
  dropPlan();
  if (state.search && state.search.params.points) dropSearch();
  drawPoints(points);
  showExports();
  remember();
  return points;
}

const spacingShown = (points) => String(points.spacing_m[0]) === $("spacing-dy").value.trim()
  && String(points.spacing_m[1]) === $("spacing-dx").value.trim();

// The grid to plan or search on: the one drawn if it still is the scene's at the spacing
// shown, else the scene gridded again (said in ``note``). Null when there is no scene.
async function currentGrid(note) {
  $(note).textContent = "";
  if (state.points && state.gridScene === state.scene && (state.vertices.length < 3 || spacingShown(state.points))) {
    return state.points;
  }
  if (!polygonGeometry()) return null;
  const why = state.points ? "the spacing changed since the last grid" : "the scene had no grid, or it changed since the last one";
  const points = await makeGrid();
  $(note).textContent = `Gridded the scene first (${why}): ${points.features.length} waypoints.`;
  return points;
}

$("btn-grid").onclick = async () => {
  clearAllErrors();
  try {
    await makeGrid();
  } catch (error) {
    showError(error, "err-spacing_m");
  }
};

// --- 3. fleet ---------------------------------------------------------------------------------
const DRONE_KEYS = ["speed_m_s", "sample_time_s", "flight_time_s", "initial_charge", "recharge_time_s"];
const DRONE_DEFAULTS = {speed_m_s: 5, sample_time_s: 2, flight_time_s: null, initial_charge: 1,
                        recharge_time_s: 600};

function addDrone(values = DRONE_DEFAULTS) {
  const row = $("fleet").tBodies[0].insertRow();
  row.insertCell().className = "index";
  for (const key of DRONE_KEYS) {
    const input = document.createElement("input");
    input.name = key;
    input.value = values[key] === null || values[key] === undefined ? "" : values[key];
    row.insertCell().append(input);
  }
  const cell = row.insertCell();
  cell.className = "depot";
  const text = document.createElement("span");
  const pick = document.createElement("button");
  pick.type = "button";
  pick.textContent = "pick";
  pick.onclick = () => startPicking(row);
  cell.append(text, " ", pick);
  const remove = document.createElement("button");
  remove.type = "button";
  remove.textContent = "x";
  remove.title = "remove this drone";
  remove.onclick = () => { row.remove(); renumber(); };
  row.insertCell().append(remove);
  setRowDepot(row, values.depot || null);
  renumber();
}

function renumber() {
  [...$("fleet").tBodies[0].rows].forEach((r, i) => { r.cells[0].textContent = i; });
}

function setRowDepot(row, depot) {
  row.depot = depot;
  row.querySelector(".depot span").textContent = depot ? `${depot[0].toFixed(6)}, ${depot[1].toFixed(6)}` : "shared";
  drawDepots();
}

function fleet() {
  return [...$("fleet").tBodies[0].rows].map((row) => {
    const drone = {};
    for (const input of row.querySelectorAll("input")) {
      const v = input.value.trim();
      if (input.name === "flight_time_s" && v === "") drone[input.name] = null;
      else drone[input.name] = v !== "" && isFinite(v) ? Number(v) : v;
    }
    if (row.depot) drone.depot = row.depot;
    return drone;
  });
}

function setFleet(drones) {
  $("fleet").tBodies[0].innerHTML = "";
  drones.forEach((d) => addDrone(d));
}

function startPicking(row) {
  state.picking = row;
  document.body.classList.add("picking");
}

function pickDepot(latlng) {
  const depot = [latlng.lat, latlng.lng];
  if (state.picking === "shared") {
    state.depot = depot;
    $("depot-info").textContent = `${depot[0].toFixed(6)}, ${depot[1].toFixed(6)}`;
    drawDepots();
  } else {
    setRowDepot(state.picking, depot);
  }
  state.picking = null;
  document.body.classList.remove("picking");
}

function drawDepots() {
  depotLayer.clearLayers();
  const picked = [...$("fleet").tBodies[0].rows].map((r) => r.depot).filter(Boolean);
  if (state.depot) picked.push(state.depot);
  for (const d of picked) {
    L.circleMarker(d, {radius: 7, color: "#000", weight: 2, fillColor: "#fff", fillOpacity: 1,
      className: "depot-picked"}).addTo(depotLayer);
  }
}

$("btn-add-drone").onclick = () => { clearAllErrors(); addDrone(); };
$("btn-pick-depot").onclick = () => { clearAllErrors(); startPicking("shared"); };
$("btn-clear-depot").onclick = () => {
  clearAllErrors();
  state.depot = null;
  $("depot-info").textContent = "waypoint 0";
  drawDepots();
};
$("drone-file").onchange = (e) => readFile(e.target, async (text) => {
  clearAllErrors();
  try {
    setFleet((await api("POST", "/api/drones", {toml: text})).drones);
  } catch (error) {
    showError(error, "err-toml");
  }
}, "err-toml");

// --- jobs -------------------------------------------------------------------------------------
async function follow(id, progress, status) {
  for (;;) {
    const job = await api("GET", `/api/jobs/${id}`);
    progress.value = job.progress;
    status.textContent = `${job.state} ${Math.round(job.progress * 100)}% (${job.seconds.toFixed(1)} s)`;
    if (["done", "failed", "cancelled"].includes(job.state)) return job;
    await new Promise((resolve) => setTimeout(resolve, 300));
  }
}

function remember() {
  const ids = [state.plan, state.search].filter(Boolean).map((j) => `job=${j.id}`);
  history.replaceState(null, "", ids.length ? `/?${ids.join("&")}` : "/");
}

// Submit a job, follow it, and show its result unless the scene changed meanwhile (then the
// result is of a grid no longer on the page, and is not drawn).
async function runJob(kind, path, body) {
  const [button, cancel] = [$(`btn-${kind}`), $(`btn-cancel-${kind}`)];
  const scene = state.scene;
  const onGrid = body.points !== undefined;
  let id;
  try {
    id = (await api("POST", path, body)).job;
  } catch (error) {
    showError(error, `err-${kind}`);
    return;
  }
  button.disabled = true;
  cancel.disabled = false;
  cancel.onclick = () => api("DELETE", `/api/jobs/${id}`).catch((error) => showError(error, `err-${kind}`));
  try {
    const job = await follow(id, $(`${kind}-progress`), $(`${kind}-status`));
    if (job.state !== "done") $(`err-${kind}`).textContent = job.error || job.state;
    else if (onGrid && (scene !== state.scene || body.points !== state.points)) {
      $(`err-${kind}`).textContent = `The grid changed while this ${kind} ran: its result is of the old grid ` +
        `and is not shown; ${kind} again.`;
    } else await show(job);
  } finally {
    button.disabled = false;
    cancel.disabled = true;
  }
}

async function show(job) {
  if (job.kind === "plan" || job.kind === "replan") await showPlan(job);
  else await showSearch(job);
  remember();
  showExports();
}

// The file name a download is saved as: a search's files start with "search" (a plan and a
// search both export points.geojson; saved to one folder, they must not overwrite each other).
function downloadName(job, name) {
  return job.kind === "search" && !name.startsWith("search") ? `search-${name}` : name;
}

// Save a file under ``name``: through a blob, since a server's Content-Disposition file name
// would take precedence over the link's ``download`` name.
async function saveAs(url, name) {
  try {
    const response = await fetch(url);
    if (!response.ok) throw new Error(`${response.status} ${response.statusText}`);
    const blob = URL.createObjectURL(await response.blob());
    const a = Object.assign(document.createElement("a"), {href: blob, download: name});
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(blob), 60_000);
  } catch (error) {
    $("err-export").textContent = `${name}: ${error.message}`;
  }
}

function showExports() {
  const list = $("exports");
  list.innerHTML = "";
  const jobs = [state.plan, state.search].filter(Boolean);
  if (!jobs.length) list.innerHTML = '<li class="info">Plan or search first.</li>';
  for (const job of jobs) {
    for (const name of job.exports) {
      const a = document.createElement("a");
      a.href = `/api/jobs/${job.id}/export/${name}`;
      a.download = downloadName(job, name);
      a.textContent = `${job.kind}: ${a.download}`;
      a.onclick = (event) => { event.preventDefault(); saveAs(a.href, a.download); };
      const li = document.createElement("li");
      li.append(a);
      list.append(li);
    }
  }
}

function fillTable(table, header, rows) {
  table.innerHTML = "";
  const head = table.createTHead().insertRow();
  header.forEach((h) => { head.append(Object.assign(document.createElement("th"), {textContent: h})); });
  const body = table.createTBody();
  rows.forEach((r) => { const tr = body.insertRow(); r.forEach((v) => { tr.insertCell().textContent = v; }); });
}

// --- 4. plan ----------------------------------------------------------------------------------
$("btn-plan").onclick = async () => {
  clearAllErrors();
  let points;
  try {
    points = await currentGrid("plan-note");
  } catch (error) { showError(error, "err-spacing_m"); return; }
  if (!points) {
    $("err-polygon").textContent = "Draw a polygon first (then Plan grids it), or load a GeoJSON file.";
    return;
  }
  const body = {points, drones: fleet(), method: $("method").value,
                time_limit_s: number("time-limit"), altitude_m: number("altitude")};
  if (state.depot) body.depot = state.depot;
  if (state.vertices.length >= 3) body.polygon = polygonGeometry();
  return runJob("plan", "/api/plan", body);
};

function dropPlan() {
  if (!state.plan) return;
  state.plan = null;
  routeLayer.clearLayers();
  $("route-legend").hidden = true;
  for (const id of ["plan-table", "plan-summary", "plan-status", "plan-note", "replan-status", "replan-info"]) {
    $(id).textContent = "";
  }
  $("plan-progress").value = 0;
  $("replan-progress").value = 0;
  $("replan").hidden = true;
  resetReplan(new Set());
  fleetInfo();
}

// One arrow per leg, at its middle, pointing the way the drone flies it. The angle is taken
// in the map's (Web Mercator) plane, which is conformal: it does not change with the zoom.
function arrow(from, to, colour, drone, sortie) {
  const [a, b] = [map.project(from, 0), map.project(to, 0)];
  const degrees = Math.atan2(b.y - a.y, b.x - a.x) * 180 / Math.PI;
  const middle = L.latLng((from[0] + to[0]) / 2, (from[1] + to[1]) / 2);
  const icon = L.divIcon({className: "arrow", iconSize: [10, 10],
    html: `<div class="arrow-head" style="transform: rotate(${degrees.toFixed(2)}deg); ` +
          `border-left-color: ${colour}"></div>`});
  const marker = L.marker(middle, {icon, interactive: false, keyboard: false}).addTo(routeLayer);
  Object.assign(marker.getElement().dataset, {drone, sortie, angle: degrees.toFixed(2)});
}

// Routes drawn per sortie: the surveying legs solid, the flights from and back to the depot
// dashed, an arrow on every leg, and a mark where a sortie ends for a recharge.
function drawRoutes(routes, result) {
  routeLayer.clearLayers();
  const latlon = (c) => [c[1], c[0]];
  const where = new Map();
  const depotOf = new Map();
  for (const f of routes.features) {
    const p = f.properties;
    if (p.role === "waypoint") where.set(p.index, latlon(f.geometry.coordinates));
    else if (p.role === "depot") {
      p.drones.forEach((d) => depotOf.set(d, latlon(f.geometry.coordinates)));
      L.circleMarker(latlon(f.geometry.coordinates), {radius: 7, color: "#000", weight: 2,
        fillColor: "#ffd700", fillOpacity: 1, className: "depot"})
        .bindTooltip(`depot of drone(s) ${p.drones.join(", ")}`).addTo(routeLayer);
    }
  }
  const legs = result.routes.reduce((n, r) => n + r.sorties.reduce((m, s) => m + s.length + 1, 0), 0);
  const every = Math.max(1, Math.ceil(legs / 600));  // arrows on a big plan: every k-th leg
  const rows = [];
  for (const r of result.routes) {
    const colour = COLOURS[r.drone % COLOURS.length];
    const depot = depotOf.get(r.drone);
    const sorties = r.sorties.filter((s) => s.length).map((s) => s.map((w) => where.get(w)));
    rows.push(`<div><span class="swatch" style="background: ${colour}"></span>drone ${r.drone}: ` +
      `${sorties.length} sortie${sorties.length === 1 ? "" : "s"}, ${r.recharges} recharge${r.recharges === 1 ? "" : "s"}, ` +
      `${r.time_s.toFixed(0)} s<label class="lost"><input type="checkbox" class="lost" data-drone="${r.drone}"> lost</label></div>`);
    if (!sorties.length) continue;
    L.polyline(sorties, {color: colour, weight: 3, className: `route route-${r.drone}`})
      .bindTooltip(`drone ${r.drone}: ${r.length_m.toFixed(0)} m, ${r.time_s.toFixed(0)} s`).addTo(routeLayer);
    L.polyline(sorties.flatMap((s) => [[depot, s[0]], [s.at(-1), depot]]), {color: colour, weight: 2,
      dashArray: "6 5", interactive: false, className: `transit transit-${r.drone}`}).addTo(routeLayer);
    let leg = 0;
    sorties.forEach((s, k) => {
      const path = [depot, ...s, depot];
      for (let i = 0; i + 1 < path.length; i++, leg++) {
        if (leg % every === 0) arrow(path[i], path[i + 1], colour, r.drone, k);
      }
      if (k + 1 < sorties.length) {
        const mark = L.marker(s.at(-1), {keyboard: false, icon: L.divIcon({className: "sortie-break",
          iconSize: [16, 16], html: `<div style="border-color: ${colour}">&#8617;</div>`})})
          .bindTooltip(`drone ${r.drone}: sortie ${k + 1} ends here; back to the depot to recharge, then sortie ${k + 2}`)
          .addTo(routeLayer);
        Object.assign(mark.getElement().dataset, {drone: r.drone, sortie: k, lat: s.at(-1)[0], lon: s.at(-1)[1]});
        // The mark covers the sortie's last waypoint: a click on it marks that waypoint.
        const last = r.sorties.filter((q) => q.length)[k].at(-1);
        mark.on("click", (e) => { L.DomEvent.stopPropagation(e); toggleDone(last); });
      }
    });
  }
  // A re-plan: each drone in the air flies home first, from where it was (dotted).
  const home = result.replan ? result.replan.drones.filter((d) => d.at) : [];
  for (const d of home) {
    L.polyline([d.at, depotOf.get(d.drone)], {color: COLOURS[d.drone % COLOURS.length], weight: 2,
      dashArray: "2 4", interactive: false, className: `home home-${d.drone}`}).addTo(routeLayer);
  }
  const box = $("route-legend");
  box.innerHTML = rows.join("") +
    (home.length ? '<div class="key"><span class="home-key"></span> flight home before the re-plan</div>' : "") +
    '<div class="key"><span class="arrow-key">&#9654;</span> direction of flight</div>' +
    '<div class="key"><span class="dash-key"></span> to and from the depot</div>' +
    '<div class="key"><span class="break-key">&#8617;</span> end of a sortie: back to recharge</div>' +
    '<div class="key"><span class="depot-key"></span> depot</div>';
  box.hidden = false;
  box.querySelectorAll("input.lost").forEach((input) => {
    input.onchange = () => {
      const drone = Number(input.dataset.drone);
      if (input.checked) state.lost.add(drone); else state.lost.delete(drone);
      replanInfo();
    };
  });
  waypointLayer.bringToFront();  // above the routes, so that a click on a waypoint reaches it
}

async function showPlan(job) {
  state.plan = job;
  fleetInfo();
  drawRoutes(await api("GET", `/api/jobs/${job.id}/export/routes.geojson`), job.result);
  resetReplan(new Set(job.result.replan ? job.result.replan.done : []));
  $("replan").hidden = false;
  const r = job.result;
  fillTable($("plan-table"), ["drone", "waypoints", "sorties", "recharges", "length m", "time s"],
    r.routes.map((d) => [d.drone, d.waypoints.length, d.sorties.length, d.recharges,
                         d.length_m.toFixed(1), d.time_s.toFixed(1)]));
  const ratio = r.lower_bound_time_s > 0 ? (r.longest_time_s / r.lower_bound_time_s).toFixed(3) : "-";
  $("plan-summary").textContent = `longest route ${r.longest_time_s.toFixed(1)} s; lower bound ` +
    `${r.lower_bound_time_s.toFixed(1)} s (${ratio}x); even split of one drone's route ` +
    `${r.even_split_time_s.toFixed(1)} s; ${r.method} (${r.backend})`;
  if (r.replan) {
    $("plan-summary").textContent += `; a re-plan (times from then, flights home included): ` +
      `${r.replan.done.length} waypoints done before, lost: ${r.replan.lost.join(", ") || "none"}`;
  }
}

// --- re-planning in flight: waypoints marked done, drones ticked lost -----------------------
function markDone(index, done) {
  const marker = state.waypointMarkers[index];
  if (!marker) return;
  marker.setStyle(done ? {color: "#2ca02c", fillColor: "#2ca02c"} : {color: "#555", fillColor: "#555"});
  const element = marker.getElement();
  if (element) element.classList.toggle("done", done);
}

function resetReplan(before) {
  for (const i of [...state.done, ...state.doneBefore]) markDone(i, false);
  state.done = new Set();
  state.lost = new Set();
  state.doneBefore = before;
  for (const i of before) markDone(i, true);
  replanInfo();
}

function toggleDone(index) {
  if (state.doneBefore.has(index)) return;  // done before the plan shown: not undone here
  if (state.done.has(index)) state.done.delete(index); else state.done.add(index);
  markDone(index, state.done.has(index));
  replanInfo();
}

function replanInfo() {
  const lost = [...state.lost].sort((a, b) => a - b);
  $("replan-info").textContent = `${state.done.size} waypoint${state.done.size === 1 ? "" : "s"} marked done; ` +
    `lost: ${lost.length ? lost.join(", ") : "none"}`;
}

$("btn-replan").onclick = () => {
  clearAllErrors();
  const job = state.plan;
  if (!job) return;
  // The plan's own request (its points, fleet, depot and altitude), with what has happened since.
  const p = job.params;
  const body = {points: state.points, drones: p.drones, method: $("method").value,
                time_limit_s: number("time-limit"), altitude_m: p.altitude_m, backend: p.backend, seed: p.seed,
                plan: job.result, done: [...state.done].sort((a, b) => a - b),
                lost: [...state.lost].sort((a, b) => a - b)};
  if (p.depot) body.depot = p.depot;
  return runJob("replan", "/api/replan", body);
};

// --- 5. search --------------------------------------------------------------------------------
function searchConfig() {
  const strategies = [...$("strategies").querySelectorAll("input:checked")].map((c) => c.value);
  const config = {
    search: {strategy: strategies, agents: number("agents"), targets: number("targets")},
    sensor: {fpr: number("fpr"), fnr: number("fnr")},
    model: {fpr: number("fpr"), fnr: number("fnr")},
    run: {runs: number("runs"), seed: number("seed")},
  };
  const extra = $("config-extra").value.trim();
  if (extra) {
    let more;
    try { more = JSON.parse(extra); } catch (error) {
      throw Object.assign(new Error(`more configuration: not valid JSON (${error.message})`), {field: "config"});
    }
    for (const [section, values] of Object.entries(more)) {
      config[section] = (values && typeof values === "object" && !Array.isArray(values))
        ? {...(config[section] || {}), ...values} : values;
    }
  }
  return config;
}

$("btn-search").onclick = async () => {
  clearAllErrors();
  let config;
  try { config = searchConfig(); } catch (error) { showError(error, "err-search"); return; }
  const body = {config};
  try {
    const points = await currentGrid("search-note");
    if (points) body.points = points;
  } catch (error) { showError(error, "err-spacing_m"); return; }
  // Gridding again drops a plan of the old grid: the fleet is asked for after it.
  const fleet = plannedFleet();
  if (fleet && body.points) {
    Object.assign(body, fleet);
    delete config.search.agents;
  }
  return runJob("search", "/api/search", body);
};

// The fleet of the plan shown (its request's drones, depot and altitude; a re-plan's drones
// not lost), when the search is to fly it; else null.
function plannedFleet() {
  if (!state.plan || !$("use-fleet").checked) return null;
  const p = state.plan.params;
  const lost = new Set(p.lost || []);
  const drones = (typeof p.drones === "number" ? Array.from({length: p.drones}, () => ({})) : p.drones)
    .filter((d, i) => !lost.has(i));
  const fleet = {drones};
  if (p.depot) fleet.depot = p.depot;
  if (p.altitude_m !== undefined) fleet.altitude_m = p.altitude_m;
  return fleet;
}

function fleetInfo() {
  const fleet = state.plan ? plannedFleet() : null;
  $("agents").disabled = Boolean(fleet);
  $("fleet-note").textContent = !state.plan ? "(plan first)"
    : fleet ? `${fleet.drones.length} drone${fleet.drones.length === 1 ? "" : "s"} of the plan, in seconds`
      : "readings only";
  if (fleet) $("agents").value = fleet.drones.length;
}
$("use-fleet").onchange = fleetInfo;

function dropSearch() {
  if (!state.search) return;
  state.search = null;
  clearInterval(state.replayTimer);
  for (const id of ["search-table", "histograms", "search-status", "search-note"]) $(id).textContent = "";
  $("search-progress").value = 0;
  $("replay").hidden = true;
  beliefLayer.clearLayers();
  $("belief-legend").hidden = true;
}

async function showSearch(job) {
  state.search = job;
  const pct = (v) => (v === null || Number.isNaN(v) ? "-" : v.toFixed(3));
  const minutes = (v) => (v === null || v === undefined || Number.isNaN(v) ? "-" : (v / 60).toFixed(1));
  // A search in seconds (the planned fleet): minutes and energy beside the readings.
  const timed = job.result.results.some((s) => s.mean_time_s !== null && s.mean_time_s !== undefined);
  const header = ["strategy", "runs", timed ? "mean readings" : "mean TTD", timed ? "SD readings" : "SD TTD",
    ...(timed ? ["mean time min", "SD time min", "air time min", "recharges", "longest sortie min"] : []),
    "FN rate", "wrong loc", "distance"];
  fillTable($("search-table"), header,
    job.result.results.map((s) => [s.strategy, s.runs, s.mean_ttd.toFixed(2), pct(s.sd_ttd),
      ...(timed ? [minutes(s.mean_time_s), minutes(s.sd_time_s), minutes(s.mean_air_time_s),
        s.mean_recharges === null ? "-" : s.mean_recharges.toFixed(2), minutes(s.max_sortie_air_time_s)] : []),
      pct(s.false_negative_rate), pct(s.wrong_location_rate), s.mean_distance.toFixed(1)]));
  $("search-table").classList.toggle("timed", timed);
  $("search-table").title = timed ? "readings: the team's; time: from take-off to the reading that stopped the " +
    "SPRT; air time: every drone's flight and hover (energy); longest sortie: air time between two recharges" : "";
  const box = $("histograms");
  box.innerHTML = "";
  job.view.histograms.forEach((h) => box.append(histogram(h)));
  const select = $("replay-strategy");
  select.innerHTML = "";
  job.view.replays.forEach((r, i) => select.append(new Option(r.strategy, i)));
  $("replay").hidden = job.view.replays.length === 0;
  select.onchange = () => startReplay(job, Number(select.value));
  if (job.view.replays.length) startReplay(job, 0);
}

// About ``count`` round tick values (1, 2 or 5 times a power of ten, whole numbers: counts
// and steps) within [low, high], or from low to the first at or above high when ``cover``.
function ticks(low, high, count, cover = false) {
  const raw = (high - low) / Math.max(1, count) || 1;
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = Math.max(1, [1, 2, 5, 10].map((m) => m * power).find((v) => v >= raw));
  const values = [];
  const end = cover ? Math.ceil(high / step - 1e-9) * step : high;
  for (let v = Math.floor(low / step) * step; v <= end + step * 1e-9; v += step) {
    if (v >= low - step * 1e-9) values.push(Number(v.toPrecision(12)));
  }
  return {values, step};
}

// A TTD histogram: bars over the bin edges, a count axis from 0 to a round number at or above
// the tallest bar, and a time axis under the bars.
function histogram(h) {
  const [width, height] = [420, 150];
  const [left, right, top, bottom] = [40, 12, 18, 32];
  const svg = svgElement("svg", {width, height, class: "ttd-histogram", "data-strategy": h.strategy});
  const tallest = Math.max(...h.counts, 1);
  const y = ticks(0, tallest, 4, true);
  const yMax = y.values.at(-1);
  const [x0, x1] = [h.edges[0], h.edges.at(-1) > h.edges[0] ? h.edges.at(-1) : h.edges[0] + 1];
  const px = (v) => left + (v - x0) / (x1 - x0) * (width - left - right);
  const py = (c) => height - bottom - c / yMax * (height - top - bottom);
  h.counts.forEach((c, i) => {
    if (c <= 0) return;
    const [a, b] = [px(h.edges[i]), px(h.edges[i + 1])];
    svg.append(svgElement("rect", {class: "ttd-bar", x: a, y: py(c), width: Math.max(1, b - a - 1),
      height: py(0) - py(c), "data-count": c}));
  });
  const axis = svgElement("g", {class: "axis"});
  axis.append(svgElement("line", {class: "y-axis", x1: left, y1: py(0), x2: left, y2: py(yMax)}));
  axis.append(svgElement("line", {class: "x-axis", x1: left, y1: py(0), x2: width - right, y2: py(0)}));
  for (const v of y.values) {
    axis.append(svgElement("line", {x1: left - 4, y1: py(v), x2: left, y2: py(v)}));
    axis.append(svgElement("text", {class: "y-tick", x: left - 6, y: py(v) + 3, "text-anchor": "end"}, String(v)));
  }
  for (const v of ticks(x0, x1, 6).values) {
    axis.append(svgElement("line", {x1: px(v), y1: py(0), x2: px(v), y2: py(0) + 4}));
    axis.append(svgElement("text", {class: "x-tick", x: px(v), y: py(0) + 14, "text-anchor": "middle"}, String(v)));
  }
  axis.append(svgElement("text", {x: (left + width - right) / 2, y: height - 4, "text-anchor": "middle"},
    "time to decision (steps)"));
  axis.append(svgElement("text", {x: 10, y: (top + height - bottom) / 2, "text-anchor": "middle",
    transform: `rotate(-90 10 ${(top + height - bottom) / 2})`}, "runs"));
  axis.append(svgElement("text", {x: left, y: 12, class: "title"}, `${h.strategy}: time to decision`));
  svg.append(axis);
  return svg;
}

// The belief map's colours (colours.js's scale), linear from 0 to the scale's maximum.
function beliefColour(value, top) {
  return scaleColour(value / top);
}

function drawColourbar(top, svg = $("belief-colourbar"), width = 420) {
  const [height, left, right] = [34, 10, 40];
  const span = drawScaleBar(svg, width, height, left, right);
  for (const [fraction, anchor] of [[0, "start"], [0.5, "middle"], [1, "end"]]) {
    svg.append(svgElement("text", {class: "colourbar-tick", x: left + fraction * span, y: 27,
      "text-anchor": anchor, "data-value": fraction * top}, (fraction * top).toPrecision(3)));
  }
  svg.append(svgElement("text", {x: width - right + 4, y: 12}, "belief"));
}

// A replay's frames: those sent with the job, the others fetched a page at a time when first
// needed (a server that pages replays gives ``frames``, the count, and ``page_frames``).
function replayFrames(jobId, index, replay) {
  const total = typeof replay.frames === "number" ? replay.frames : replay.belief.length;
  const size = replay.page_frames || total;
  const frames = new Array(total).fill(null);
  replay.belief.forEach((b, i) => { frames[i] = b; });
  const pending = new Map();
  return {
    total,
    frames,
    get: (i) => frames[i],
    load(i) {
      if (frames[i]) return Promise.resolve(frames[i]);
      const first = Math.floor(i / size) * size;
      if (!pending.has(first)) {
        pending.set(first, api("GET", `/api/jobs/${jobId}/replays/${index}?start=${first}&count=${size}`)
          .then((page) => { page.belief.forEach((b, k) => { frames[page.start + k] = b; }); })
          .finally(() => pending.delete(first)));
      }
      return pending.get(first).then(() => frames[i]);
    },
  };
}

// The colour scale's maximum: the largest belief of a cell over the whole replayed run (from
// the server, or from the frames when all are at hand; else 1, the largest there can be).
function beliefMax(replay, store) {
  if (replay.belief_max) return replay.belief_max;
  if (store.frames.every(Boolean)) return Math.max(...store.frames.map((f) => Math.max(...f))) || 1;
  return 1;
}

function startReplay(job, index) {
  const view = job.view;
  const replay = view.replays[index];
  const store = replayFrames(job.id, index, replay);
  const slider = $("replay-step");
  const play = $("btn-play");
  const last = replay.steps.length - 1;
  clearInterval(state.replayTimer);
  state.replayTimer = null;
  play.textContent = "Play";
  slider.max = last;
  slider.value = 0;
  const top = beliefMax(replay, store);
  drawColourbar(top);
  const onMap = beliefOnMap(view, replay, top);
  const show = (frame) => {
    const belief = store.get(frame);
    const draw = (b) => { drawBelief(view, replay, frame, b, top); if (onMap) onMap(frame, b); };
    if (belief) { draw(belief); return; }
    store.load(frame).then((b) => { if (Number(slider.value) === frame) draw(b); })
      .catch((error) => { $("err-search").textContent = `replay: ${error.message}`; });
  };
  slider.oninput = () => show(Number(slider.value));
  // Played in steps of the run per second (a long run's frames are thinned steps); the play
  // waits for a frame still being fetched.
  let origin = null;
  const anchor = () => { origin = {time: performance.now(), step: replay.steps[Number(slider.value)]}; };
  const stop = () => { clearInterval(state.replayTimer); state.replayTimer = null; play.textContent = "Play"; };
  const tick = () => {
    const step = origin.step + Number($("replay-speed").value) * (performance.now() - origin.time) / 1000;
    let frame = Number(slider.value);
    while (frame < last && replay.steps[frame + 1] <= step && store.get(frame + 1)) frame++;
    if (frame < last && !store.get(frame + 1)) { store.load(frame + 1).catch(() => {}); anchor(); }
    if (frame !== Number(slider.value)) {
      slider.value = frame;
      show(frame);
    }
    if (frame >= last) stop();
  };
  $("replay-speed").onchange = () => { if (state.replayTimer) anchor(); };
  play.onclick = () => {
    if (state.replayTimer) { stop(); return; }
    if (Number(slider.value) >= last) { slider.value = 0; show(0); }
    anchor();
    play.textContent = "Pause";
    state.replayTimer = setInterval(tick, 40);
  };
  show(0);
}

// The belief map: one square per search cell (north up), coloured on the fixed scale; the
// drones over their cells (agent 0, whose belief it is, ringed), the true target(s) ringed in
// red, the cells the run returned outlined at the last step.
function drawBelief(view, replay, frame, belief, top) {
  const svg = $("belief-map");
  const rows = Math.max(...view.cells.map((c) => c[0])) + 1;
  const cols = Math.max(...view.cells.map((c) => c[1])) + 1;
  const scale = Math.min(420 / cols, 260 / rows);
  svg.setAttribute("width", cols * scale);
  svg.setAttribute("height", rows * scale);
  svg.setAttribute("viewBox", `0 0 ${cols} ${rows}`);
  svg.innerHTML = "";
  view.cells.forEach(([r, c], i) => {
    svg.append(svgElement("rect", {class: "belief-cell", x: c, y: rows - 1 - r, width: 1, height: 1,
      fill: beliefColour(belief[i], top), "data-belief": belief[i]}));
  });
  const centre = (i) => { const [r, c] = view.cells[i]; return [c + 0.5, rows - r - 0.5]; };
  const ring = (cls, i, radius) => {
    const [cx, cy] = centre(i);
    svg.append(svgElement("circle", {class: cls, cx, cy, r: radius}));
  };
  replay.targets.forEach((i) => ring("target", i, 0.42));
  if (frame === replay.steps.length - 1) replay.found.forEach((i) => ring("found", i, 0.3));
  const cells = (replay.positions || [])[frame] || [];
  cells.forEach((cell, a) => {
    // Drones over one cell are spread around its centre.
    const shared = cells.filter((c) => c === cell).length > 1;
    const angle = 2 * Math.PI * a / cells.length;
    const [cx, cy] = centre(cell);
    svg.append(svgElement("circle", {class: `drone drone-${a}`, "data-cell": cell,
      cx: cx + (shared ? 0.2 * Math.cos(angle) : 0), cy: cy + (shared ? 0.2 * Math.sin(angle) : 0),
      r: 0.17, fill: COLOURS[a % COLOURS.length]}));
  });
  const t = view.thresholds;
  const who = cells.length > 1 ? `drone 0's belief (${cells.length} drones, dots)` : "the drone (dot)";
  const clock = replay.times_s ? ` at ${(replay.times_s[frame] / 60).toFixed(2)} min` : "";
  $("replay-info").textContent = `step ${replay.steps[frame]} of ${replay.ttd}${clock}, ${who}: belief in presence ` +
    `${replay.presence[frame].toFixed(3)} (the SPRT stops above ${t.upper.toFixed(3)} or below ` +
    `${t.lower.toFixed(3)})`;
}

// The belief on the map: one rectangle per surveyed cell at its place (the cell's spacing
// around its waypoint), coloured on the replay's fixed scale, with the drones and true
// targets, and the colourbar as the map's legend. Returns the frame drawer (null without the
// cells' places: a search on the 10 x 10 grid has none).
const METRES_PER_DEGREE = Math.PI * 6378137 / 180;
function beliefOnMap(view, replay, top) {
  beliefLayer.clearLayers();
  const box = $("belief-legend");
  if (!view.latlon) { box.hidden = true; return null; }
  const [dy, dx] = view.spacing_m;
  const cells = view.latlon.map(([lat, lon], i) => {
    const [h, w] = [dy / 2 / METRES_PER_DEGREE, dx / 2 / (METRES_PER_DEGREE * Math.cos(lat * Math.PI / 180))];
    const rect = L.rectangle([[lat - h, lon - w], [lat + h, lon + w]], {pane: "belief", renderer: beliefRenderer,
      weight: 0.5, color: "#999", fillOpacity: 0.7, interactive: false, className: "belief-map-cell"})
      .addTo(beliefLayer);
    rect.getElement().dataset.cell = i;
    return rect;
  });
  replay.targets.forEach((i) => L.circleMarker(view.latlon[i], {pane: "belief", renderer: beliefRenderer,
    radius: 9, color: "#d62728", weight: 3, fill: false, interactive: false, className: "belief-target"})
    .addTo(beliefLayer));
  const drones = (replay.positions[0] || []).map((cell, a) => L.circleMarker(view.latlon[cell],
    {pane: "belief", renderer: beliefRenderer, radius: 5, color: "#fff", weight: 1.5, fillOpacity: 1,
     fillColor: COLOURS[a % COLOURS.length], interactive: false, className: `belief-drone belief-drone-${a}`})
    .addTo(beliefLayer));
  $("belief-legend-title").textContent = `${replay.strategy}: belief of run 0` +
    (replay.times_s ? " (team's, in seconds)" : " (drone 0's)");
  drawColourbar(top, $("belief-map-colourbar"), 260);
  box.hidden = false;
  return (frame, belief) => {
    cells.forEach((rect, i) => {
      rect.setStyle({fillColor: beliefColour(belief[i], top)});
      rect.getElement().dataset.belief = belief[i];
    });
    ((replay.positions || [])[frame] || []).forEach((cell, a) => {
      if (drones[a]) {
        drones[a].setLatLng(view.latlon[cell]);
        drones[a].getElement().dataset.cell = cell;
      }
    });
  };
}

// --- start: settings, then any jobs named in the address ---------------------------------------
async function restore(id) {
  const job = await api("GET", `/api/jobs/${id}`);
  if (job.kind === "plan" || job.kind === "replan") {
    const points = await api("GET", `/api/jobs/${id}/export/points.geojson`);
    if (job.exports.includes("polygon.geojson")) {
      setPolygon(await api("GET", `/api/jobs/${id}/export/polygon.geojson`));
    }
    drawPoints(points);
    map.fitBounds(waypointLayer.getBounds(), {padding: [30, 30]});
    const p = job.params;
    setFleet(typeof p.drones === "number" ? Array(p.drones).fill(DRONE_DEFAULTS) : p.drones);
    $("method").value = p.method;
    $("time-limit").value = p.time_limit_s;
    if (p.altitude_m !== undefined) $("altitude").value = p.altitude_m;
    if (p.depot) { state.depot = p.depot; $("depot-info").textContent = p.depot.join(", "); drawDepots(); }
  }
  if (job.kind === "search") restoreSearchForm(job.params.config);
  if (job.kind === "search" && !state.points && job.exports.includes("points.geojson")) {
    drawPoints(await api("GET", `/api/jobs/${id}/export/points.geojson`));
    map.fitBounds(waypointLayer.getBounds(), {padding: [30, 30]});
  }
  const kind = job.kind;
  if (job.state === "done") {
    await show(job);
  } else if (!["failed", "cancelled"].includes(job.state)) {
    const done = await follow(id, $(`${kind}-progress`), $(`${kind}-status`));
    if (done.state === "done") await show(done);
  } else {
    $(`err-${kind}`).textContent = `job ${id}: ${job.error || job.state}`;
  }
}

// The search form as it was sent (the configuration the server resolved).
function restoreSearchForm(config) {
  const strategies = [].concat(config.search.strategy);
  $("strategies").querySelectorAll("input").forEach((box) => { box.checked = strategies.includes(box.value); });
  $("agents").value = config.search.agents;
  $("targets").value = config.search.targets;
  $("fpr").value = config.sensor.fpr;
  $("fnr").value = config.sensor.fnr;
  $("runs").value = config.run.runs;
  $("seed").value = config.run.seed;
}

async function start() {
  state.settings = await api("GET", "/api/settings");
  if (state.settings.tiles) {
    L.tileLayer(state.settings.tiles, {maxZoom: 23, maxNativeZoom: 19}).addTo(map);
  }
  for (const name of state.settings.strategies) {
    const box = Object.assign(document.createElement("input"), {type: "checkbox", value: name,
      checked: name === "saccadic" || name === "random"});
    const label = document.createElement("label");
    label.append(box, ` ${name}`);
    $("strategies").append(label);
  }
  addDrone();
  addDrone();
  const ids = new URLSearchParams(location.search).getAll("job");
  if (ids.length) setFleet([]);
  for (const id of ids) {
    try { await restore(id); } catch (error) { $("err-plan").textContent = `job ${id}: ${error.message}`; }
  }
  if (ids.length && !$("fleet").tBodies[0].rows.length) { addDrone(); addDrone(); }
  fleetInfo();
  document.body.dataset.ready = "true";
}

start();
