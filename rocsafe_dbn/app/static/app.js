// The mission designer page: draws on a Leaflet map and talks to the JSON API.
// The server validates everything; this script only collects the inputs and shows
// the answers (errors beside the field they name).
"use strict";

const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
const $ = (id) => document.getElementById(id);
const state = {
  settings: null, vertices: [], markers: [], points: null, depot: null, picking: null,
  plan: null, search: null, replayTimer: null,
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
const routeLayer = L.featureGroup().addTo(map);
const depotLayer = L.featureGroup().addTo(map);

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

const number = (id) => { const v = $(id).value.trim(); return v !== "" && isFinite(v) ? Number(v) : v; };

// --- 1. scene -------------------------------------------------------------------------------
function polygonGeometry() {
  const ring = state.vertices.map((p) => [p.lng, p.lat]);
  return {type: "Polygon", coordinates: [[...ring, ring[0]]]};
}

function setVertices(latlngs) {
  state.markers.forEach((m) => m.remove());
  state.vertices = latlngs.map((p) => L.latLng(p));
  state.markers = state.vertices.map((p, i) => vertexMarker(p, i));
  sceneChanged();
}

function vertexMarker(latlng, index) {
  const marker = L.marker(latlng, {draggable: true,
    icon: L.divIcon({className: "vertex", iconSize: [12, 12]})}).addTo(map);
  marker.on("drag", (e) => {
    state.vertices[state.markers.indexOf(marker)] = e.target.getLatLng();
    scene.setLatLngs(state.vertices);
  });
  marker.on("dragend", sceneChanged);
  marker.on("contextmenu", () => {
    const i = state.markers.indexOf(marker);
    state.markers.splice(i, 1)[0].remove();
    state.vertices.splice(i, 1);
    sceneChanged();
  });
  return marker;
}

let measureTimer = null;
function sceneChanged() {
  scene.setLatLngs(state.vertices);
  clearErrors("sec-scene");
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
  if (state.picking !== null) { pickDepot(e.latlng); return; }
  state.vertices.push(e.latlng);
  state.markers.push(vertexMarker(e.latlng, state.vertices.length - 1));
  sceneChanged();
});

$("btn-clear-scene").onclick = () => setVertices([]);

// The exterior ring of a GeoJSON Polygon, MultiPolygon, Feature or FeatureCollection.
function exteriorRing(doc) {
  if (doc.type === "FeatureCollection") {
    const f = doc.features.find((g) => g.geometry && /Polygon$/.test(g.geometry.type));
    if (!f) throw new Error("the file holds no Polygon feature");
    return exteriorRing(f.geometry);
  }
  if (doc.type === "Feature") return exteriorRing(doc.geometry);
  if (doc.type === "Polygon") return doc.coordinates[0];
  if (doc.type === "MultiPolygon") return doc.coordinates[0][0];
  throw new Error(`expected a GeoJSON Polygon, got ${doc.type}`);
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

$("polygon-file").onchange = (e) => readFile(e.target, (text) => {
  const ring = exteriorRing(JSON.parse(text));
  const open = ring.length > 1 && ring[0][0] === ring.at(-1)[0] && ring[0][1] === ring.at(-1)[1]
    ? ring.slice(0, -1) : ring;
  setVertices(open.map(([lon, lat]) => [lat, lon]));
  map.fitBounds(scene.getBounds(), {padding: [30, 30]});
}, "err-polygon");

// --- 2. grid ----------------------------------------------------------------------------------
function drawPoints(points) {
  state.points = points;
  waypointLayer.clearLayers();
  for (const f of points.features) {
    const [lon, lat] = f.geometry.coordinates;
    L.circleMarker([lat, lon], {radius: 3, weight: 1, color: "#555", fillOpacity: 0.7,
      className: "waypoint"}).bindTooltip(`waypoint ${f.properties.index}`).addTo(waypointLayer);
  }
  const [rows, cols] = points.lattice_shape;
  $("grid-info").textContent = `${points.features.length} waypoints on a ${rows} x ${cols} lattice`;
  $("spacing-dy").value = points.spacing_m[0];
  $("spacing-dx").value = points.spacing_m[1];
}

$("btn-grid").onclick = async () => {
  clearErrors("sec-grid");
  clearErrors("sec-scene");
  try {
    const points = await api("POST", "/api/grid", {polygon: polygonGeometry(),
      spacing_m: [number("spacing-dy"), number("spacing-dx")]});
    routeLayer.clearLayers();
    drawPoints(points);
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

$("btn-add-drone").onclick = () => addDrone();
$("btn-pick-depot").onclick = () => startPicking("shared");
$("btn-clear-depot").onclick = () => {
  state.depot = null;
  $("depot-info").textContent = "waypoint 0";
  drawDepots();
};
$("drone-file").onchange = (e) => readFile(e.target, async (text) => {
  clearErrors("sec-fleet");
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

async function runJob(kind, path, body) {
  const section = `sec-${kind}`;
  const [button, cancel] = [$(`btn-${kind}`), $(`btn-cancel-${kind}`)];
  clearErrors(section);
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
    if (job.state === "done") await show(job);
    else $(`err-${kind}`).textContent = job.error || job.state;
  } finally {
    button.disabled = false;
    cancel.disabled = true;
  }
}

async function show(job) {
  if (job.kind === "plan") await showPlan(job);
  else await showSearch(job);
  remember();
  showExports();
}

function showExports() {
  const list = $("exports");
  list.innerHTML = "";
  for (const job of [state.plan, state.search].filter(Boolean)) {
    for (const name of job.exports) {
      const a = document.createElement("a");
      a.href = `/api/jobs/${job.id}/export/${name}`;
      a.download = name;
      a.textContent = `${job.kind}: ${name}`;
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
$("btn-plan").onclick = () => {
  if (!state.points) { $("err-points").textContent = "grid the scene first"; return; }
  const body = {points: state.points, drones: fleet(), method: $("method").value,
                time_limit_s: number("time-limit")};
  if (state.depot) body.depot = state.depot;
  if (state.vertices.length >= 3) body.polygon = polygonGeometry();
  return runJob("plan", "/api/plan", body);
};

async function showPlan(job) {
  state.plan = job;
  const routes = await api("GET", `/api/jobs/${job.id}/export/routes.geojson`);
  routeLayer.clearLayers();
  for (const f of routes.features) {
    const p = f.properties;
    const latlon = (c) => [c[1], c[0]];
    if (p.role === "route") {
      L.polyline(f.geometry.coordinates.map(latlon), {color: COLOURS[p.drone % 10], weight: 3,
        className: `route route-${p.drone}`})
        .bindTooltip(`drone ${p.drone}: ${p.length_m.toFixed(0)} m, ${p.time_s.toFixed(0)} s`).addTo(routeLayer);
    } else if (p.role === "depot") {
      L.circleMarker(latlon(f.geometry.coordinates), {radius: 7, color: "#000", weight: 2,
        fillColor: "#ffd700", fillOpacity: 1, className: "depot"})
        .bindTooltip(`depot of drone(s) ${p.drones.join(", ")}`).addTo(routeLayer);
    }
  }
  const r = job.result;
  fillTable($("plan-table"), ["drone", "waypoints", "sorties", "recharges", "length m", "time s"],
    r.routes.map((d) => [d.drone, d.waypoints.length, d.sorties.length, d.recharges,
                         d.length_m.toFixed(1), d.time_s.toFixed(1)]));
  const ratio = r.lower_bound_time_s > 0 ? (r.longest_time_s / r.lower_bound_time_s).toFixed(3) : "-";
  $("plan-summary").textContent = `longest route ${r.longest_time_s.toFixed(1)} s; lower bound ` +
    `${r.lower_bound_time_s.toFixed(1)} s (${ratio}x); even split of one drone's route ` +
    `${r.even_split_time_s.toFixed(1)} s; ${r.method} (${r.backend})`;
}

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

$("btn-search").onclick = () => {
  clearErrors("sec-search");
  let config;
  try { config = searchConfig(); } catch (error) { showError(error, "err-search"); return; }
  const body = {config};
  if (state.points) body.points = state.points;
  return runJob("search", "/api/search", body);
};

async function showSearch(job) {
  state.search = job;
  const pct = (v) => (v === null || Number.isNaN(v) ? "-" : v.toFixed(3));
  fillTable($("search-table"), ["strategy", "runs", "mean TTD", "SD TTD", "FN rate", "wrong loc", "distance"],
    job.result.results.map((s) => [s.strategy, s.runs, s.mean_ttd.toFixed(2), pct(s.sd_ttd),
      pct(s.false_negative_rate), pct(s.wrong_location_rate), s.mean_distance.toFixed(1)]));
  const box = $("histograms");
  box.innerHTML = "";
  job.view.histograms.forEach((h) => box.append(histogram(h)));
  const select = $("replay-strategy");
  select.innerHTML = "";
  job.view.replays.forEach((r, i) => select.append(new Option(r.strategy, i)));
  $("replay").hidden = job.view.replays.length === 0;
  select.onchange = () => startReplay(job.view, Number(select.value));
  if (job.view.replays.length) startReplay(job.view, 0);
}

const SVG = "http://www.w3.org/2000/svg";
function svgElement(name, attributes, text) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attributes)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

// A TTD histogram: bars over the bin edges, the count axis scaled to the tallest bar.
function histogram(h) {
  const [width, height, pad] = [420, 110, 18];
  const svg = svgElement("svg", {width, height, class: "ttd-histogram", "data-strategy": h.strategy});
  const top = Math.max(...h.counts, 1);
  const span = h.edges.at(-1) - h.edges[0] || 1;
  const x = (v) => pad + (v - h.edges[0]) / span * (width - 2 * pad);
  h.counts.forEach((c, i) => {
    const y = (height - pad) * (1 - c / top);
    svg.append(svgElement("rect", {class: "ttd-bar", x: x(h.edges[i]), y: y + 4,
      width: Math.max(1, x(h.edges[i + 1]) - x(h.edges[i]) - 1), height: height - pad - y - 4},
    ));
  });
  svg.append(svgElement("text", {x: pad, y: 12, "font-size": 11}, `${h.strategy}: time to decision (steps)`));
  svg.append(svgElement("text", {x: pad, y: height - 4, "font-size": 10}, h.edges[0].toFixed(0)));
  svg.append(svgElement("text", {x: width - pad, y: height - 4, "font-size": 10, "text-anchor": "end"},
    h.edges.at(-1).toFixed(0)));
  return svg;
}

function startReplay(view, index) {
  const replay = view.replays[index];
  const slider = $("replay-step");
  slider.max = replay.steps.length - 1;
  slider.value = 0;
  slider.oninput = () => drawBelief(view, replay, Number(slider.value));
  $("btn-play").onclick = () => {
    clearInterval(state.replayTimer);
    slider.value = 0;
    state.replayTimer = setInterval(() => {
      if (Number(slider.value) >= Number(slider.max)) { clearInterval(state.replayTimer); return; }
      slider.value = Number(slider.value) + 1;
      drawBelief(view, replay, Number(slider.value));
    }, 80);
  };
  drawBelief(view, replay, 0);
}

// The belief map: one square per search cell (north up), darker for more belief; the true
// target(s) ringed in red, the cells the run returned outlined in black.
function drawBelief(view, replay, frame) {
  const svg = $("belief-map");
  const rows = Math.max(...view.cells.map((c) => c[0])) + 1;
  const cols = Math.max(...view.cells.map((c) => c[1])) + 1;
  const scale = Math.min(420 / cols, 260 / rows);
  svg.setAttribute("width", cols * scale);
  svg.setAttribute("height", rows * scale);
  svg.setAttribute("viewBox", `0 0 ${cols} ${rows}`);
  svg.innerHTML = "";
  const belief = replay.belief[frame];
  const top = Math.max(...belief) || 1;
  view.cells.forEach(([r, c], i) => {
    const level = Math.round(255 * (1 - belief[i] / top));
    svg.append(svgElement("rect", {class: "belief-cell", x: c, y: rows - 1 - r, width: 1, height: 1,
      fill: `rgb(255, ${level}, ${Math.round(level * 0.6)})`, "data-belief": belief[i]}));
  });
  const ring = (cls, i, radius) => {
    const [r, c] = view.cells[i];
    svg.append(svgElement("circle", {class: cls, cx: c + 0.5, cy: rows - r - 0.5, r: radius}));
  };
  replay.targets.forEach((i) => ring("target", i, 0.42));
  if (frame === replay.steps.length - 1) replay.found.forEach((i) => ring("found", i, 0.3));
  const t = view.thresholds;
  $("replay-info").textContent = `step ${replay.steps[frame]} of ${replay.ttd}: belief in presence ` +
    `${replay.presence[frame].toFixed(3)} (the SPRT stops above ${t.upper.toFixed(3)} or below ` +
    `${t.lower.toFixed(3)})`;
}

// --- start: settings, then any jobs named in the address ---------------------------------------
async function restore(id) {
  const job = await api("GET", `/api/jobs/${id}`);
  if (job.kind === "plan") {
    const points = await api("GET", `/api/jobs/${id}/export/points.geojson`);
    if (job.exports.includes("polygon.geojson")) {
      const polygon = await api("GET", `/api/jobs/${id}/export/polygon.geojson`);
      setVertices(exteriorRing(polygon).slice(0, -1).map(([lon, lat]) => [lat, lon]));
    }
    drawPoints(points);
    map.fitBounds(waypointLayer.getBounds(), {padding: [30, 30]});
    const p = job.params;
    setFleet(typeof p.drones === "number" ? Array(p.drones).fill(DRONE_DEFAULTS) : p.drones);
    $("method").value = p.method;
    $("time-limit").value = p.time_limit_s;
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
  document.body.dataset.ready = "true";
}

start();
