// The live page: start or open a session, enter readings (form or keys), and draw the
// belief, the drones, their next cells and the decision after each one.
"use strict";

const live = { id: null, doc: null, settings: null, leaflet: null, fitted: null };

// The belief's colours: the main page's scale (colours.js) on a log scale fixed for the
// session, from the decade at or below a tenth of the uniform share (0.1 / cells) up to 1, so
// that a cell keeps its colour while its belief does, reading after reading.
function scaleBottom(cells) {
  return Math.floor(Math.log10(0.1 / cells));  // a power of ten, as its exponent
}

function beliefColour(value, bottom) {
  return scaleColour(value > 0 ? 1 - Math.log10(value) / bottom : 0);
}

// The colourbar: the gradient with a tick at every decade of the scale.
function drawColourbar(bottom) {
  const [width, height, left, right] = [260, 34, 8, 44];
  const svg = $("live-colourbar");
  const span = drawScaleBar(svg, width, height, left, right);
  for (let e = bottom; e <= 0; e += 1) {
    const x = left + span * (1 - e / bottom);
    svg.append(svgElement("line", { x1: x, y1: 14, x2: x, y2: 18, stroke: "#666" }));
    svg.append(svgElement("text", { class: "colourbar-tick", x, y: 28, "text-anchor": "middle",
      "data-value": 10 ** e }, e === 0 ? "1" : `1e${e}`));
  }
  svg.append(svgElement("text", { x: width - right + 6, y: 12 }, "belief"));
}

function $(id) { return document.getElementById(id); }

async function call(path, options) {
  const response = await fetch(path, options);
  let body = null;
  try { body = await response.json(); } catch (_) { body = { error: `HTTP ${response.status}` }; }
  if (!response.ok) throw new Error(body && body.error ? body.error : `HTTP ${response.status}`);
  return body;
}

function post(path, body) {
  return call(path, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
}

async function readPoints() {
  const file = $("live-points").files[0];
  if (!file) return null;
  return JSON.parse(await file.text());
}

async function start() {
  $("err-live-config").textContent = "";
  let config;
  try { config = JSON.parse($("live-config").value); } catch (error) {
    $("err-live-config").textContent = `the configuration is not JSON: ${error.message}`;
    return;
  }
  const body = { config };
  const starts = $("live-starts").value.trim();
  if (starts) body.starts = starts.split(",").map((s) => Number(s.trim()));
  try {
    const points = await readPoints();
    if (points) body.points = points;
    const made = await post("/api/live", body);
    await open(made.session);
  } catch (error) {
    $("err-live-config").textContent = error.message;
  }
}

async function open(id) {
  $("err-live-config").textContent = "";
  try {
    live.doc = await call(`/api/live/${encodeURIComponent(id)}`);
  } catch (error) {
    $("err-live-config").textContent = error.message;
    return;
  }
  live.id = id;
  if (location.hash !== `#${id}`) history.replaceState(null, "", `#${id}`);
  $("live-session").textContent = `session ${id} · ${live.doc.drones} drone(s), ${live.doc.cells.length} cells`;
  const select = $("reading-drone");
  if (select.options.length !== live.doc.drones) {
    select.innerHTML = "";
    for (let d = 0; d < live.doc.drones; d += 1) select.add(new Option(`${d}`, `${d}`));
  }
  render();
}

async function enter(drone, cell, reading, time) {
  $("err-reading").textContent = "";
  if (!live.id) { $("err-reading").textContent = "start or open a session first"; return; }
  const body = { drone, reading };
  if (cell !== null) body.cell = cell;
  if (time !== null) body.time_s = time;
  try {
    await post(`/api/live/${live.id}/readings`, body);
    await open(live.id);
  } catch (error) {
    $("err-reading").textContent = error.message;
  }
}

function formReading(event) {
  event.preventDefault();
  const drone = Number($("reading-drone").value);
  const cellText = $("reading-cell").value.trim();
  const timeText = $("reading-time").value.trim();
  const cell = cellText === "" ? nextCell(drone) : Number(cellText);
  const time = timeText === "" ? null : Number(timeText);
  if (!Number.isInteger(cell)) { $("err-reading").textContent = `cell must be a cell index, got ${cellText}`; return; }
  if (time !== null && !Number.isFinite(time)) { $("err-reading").textContent = `time must be seconds, got ${timeText}`; return; }
  const reading = $("reading-1").checked ? 1 : 0;
  enter(drone, cell, reading, time);
}

function nextCell(drone) {
  return live.doc ? live.doc.state.next_cells[drone] : null;
}

function onKey(event) {
  const tag = (event.target && event.target.tagName) || "";
  if (["INPUT", "TEXTAREA", "SELECT"].includes(tag) || event.ctrlKey || event.metaKey || event.altKey) return;
  if (!live.doc) return;
  const select = $("reading-drone");
  if (event.key === "1" || event.key === "0") {
    event.preventDefault();
    const drone = Number(select.value);
    enter(drone, nextCell(drone), Number(event.key), null);
  } else if (event.key === "d") {
    event.preventDefault();
    select.selectedIndex = (select.selectedIndex + 1) % select.options.length;
  }
}

function render() {
  const doc = live.doc;
  const state = doc.state;
  $("live-p").textContent = state.p_present.toFixed(4);
  const decision = $("live-decision");
  decision.textContent = state.decision;
  decision.className = state.decision;
  $("live-best").textContent = `${state.most_probable_cell}`;
  $("live-found").textContent = state.found.length ? state.found.join(", ") : "none";
  $("live-count").textContent = `${state.readings}`;
  const drones = $("live-drones").tBodies[0];
  drones.innerHTML = "";
  state.next_cells.forEach((cell, d) => {
    const row = drones.insertRow();
    const where = doc.next_latlon ? doc.next_latlon[d].map((v) => v.toFixed(6)).join(", ") : "–";
    for (const text of [d, state.positions[d], cell, where]) row.insertCell().textContent = `${text}`;
  });
  const log = $("live-log").tBodies[0];
  log.innerHTML = "";
  for (const entry of doc.log.slice(-50).reverse()) {
    const row = log.insertRow();
    for (const text of [entry.time_s, entry.drone, entry.cell, entry.reading]) row.insertCell().textContent = `${text}`;
  }
  const bottom = scaleBottom(doc.cells.length);
  drawColourbar(bottom);
  if (doc.map) drawTiles(doc, bottom); else drawMap(doc, bottom);
}

// --- the tile map (sessions on surveyed lat/lon points) --------------------------------------
function tileMap() {
  if (live.leaflet) return live.leaflet;
  const map = L.map("live-tiles", { maxZoom: 23 });
  L.control.scale({ imperial: false }).addTo(map);
  if (live.settings && live.settings.tiles) {
    L.tileLayer(live.settings.tiles, { maxZoom: 23, maxNativeZoom: 19 }).addTo(map);
  }
  const decision = L.control({ position: "topright" });
  decision.onAdd = () => Object.assign(L.DomUtil.create("div", "legend"), { id: "map-decision" });
  decision.addTo(map);
  const scale = L.control({ position: "bottomright" });
  scale.onAdd = () => $("live-scale");
  scale.addTo(map);
  live.leaflet = { map, cells: L.featureGroup().addTo(map), drones: L.featureGroup().addTo(map) };
  return live.leaflet;
}

function showTiles(on) {
  $("live-tiles").hidden = !on;
  $("live-map").style.display = on ? "none" : "";
  if (!on && $("live-scale").parentElement !== $("live-map-pane")) $("live-map-pane").append($("live-scale"));
}

// One rectangle per cell (its footprint), coloured on the fixed scale; each drone a dot at
// its cell, its next waypoint a cross, a dashed line between; the decision in a box.
function drawTiles(doc, bottom) {
  showTiles(true);
  const { map, cells, drones } = tileMap();
  if (!$("live-tiles").contains($("live-scale"))) map.getContainer().querySelector(".leaflet-bottom.leaflet-right").append($("live-scale"));
  const state = doc.state;
  const belief = state.belief.slice(0, doc.cells.length);
  if (live.fitted !== live.id) {  // a view first: Leaflet draws no layer before it has one
    map.invalidateSize();
    map.fitBounds(L.latLngBounds(doc.map.bounds.flat()), { padding: [30, 30] });
    live.fitted = live.id;
  }
  cells.clearLayers();
  drones.clearLayers();
  doc.map.bounds.forEach((box, i) => {
    const best = i === state.most_probable_cell;
    const rect = L.rectangle(box, { weight: best ? 3 : 0.5, color: best ? "#b00020" : "#999",
      fillColor: beliefColour(belief[i], bottom), fillOpacity: 0.75,
      className: best ? "belief-cell best" : "belief-cell" })
      .bindTooltip(`cell ${i}: ${belief[i].toPrecision(4)}`).addTo(cells);
    Object.assign(rect.getElement().dataset, { cell: `${i}`, belief: `${belief[i]}` });
  });
  const at = doc.map.latlon;
  state.positions.forEach((cell, d) => {
    const colour = COLOURS[d % COLOURS.length];
    const next = state.next_cells[d];
    const line = L.polyline([at[cell], at[next]], { color: colour, weight: 2, dashArray: "5 4",
      className: "to-next", interactive: false }).addTo(drones);
    line.getElement().dataset.drone = `${d}`;
    const dot = L.circleMarker(at[cell], { radius: 7, color: "#000", weight: 2, fillColor: colour,
      fillOpacity: 1, className: "drone" }).bindTooltip(`drone ${d} at cell ${cell}`).addTo(drones);
    Object.assign(dot.getElement().dataset, { drone: `${d}`, cell: `${cell}` });
    const cross = L.marker(at[next], { keyboard: false, icon: L.divIcon({ className: "next-waypoint",
      iconSize: [18, 18], html: `<div style="color: ${colour}">✕</div>` }) })
      .bindTooltip(`drone ${d}'s next waypoint: cell ${next}`).addTo(drones);
    Object.assign(cross.getElement().dataset, { drone: `${d}`, cell: `${next}` });
  });
  const box = $("map-decision");
  box.innerHTML = "";
  const word = Object.assign(document.createElement("strong"), { className: state.decision,
    textContent: state.decision });
  box.append("decision: ", word, ` · P(present) ${state.p_present.toFixed(4)}`);
}

// --- the lattice (sessions without points) ---------------------------------------------------
function drawMap(doc, bottom) {
  showTiles(false);
  const svg = $("live-map");
  const state = doc.state;
  const rows = Math.max(...doc.cells.map((c) => c[0])) + 1;
  const cols = Math.max(...doc.cells.map((c) => c[1])) + 1;
  svg.setAttribute("viewBox", `0 0 ${cols} ${rows}`);
  svg.innerHTML = "";
  const belief = state.belief.slice(0, doc.cells.length);
  const place = (i) => [doc.cells[i][1], rows - 1 - doc.cells[i][0]];  // row 0 at the bottom (south)
  doc.cells.forEach((_, i) => {
    const [x, y] = place(i);
    const rect = document.createElementNS(SVG, "rect");
    rect.setAttribute("x", x); rect.setAttribute("y", y);
    rect.setAttribute("width", 1); rect.setAttribute("height", 1);
    rect.setAttribute("fill", beliefColour(belief[i], bottom));
    rect.setAttribute("class", i === state.most_probable_cell ? "cell best" : "cell");
    rect.dataset.cell = `${i}`;
    rect.dataset.belief = `${belief[i]}`;
    const title = document.createElementNS(SVG, "title");
    title.textContent = `cell ${i}: ${belief[i].toFixed(4)}`;
    rect.appendChild(title);
    svg.appendChild(rect);
  });
  state.positions.forEach((cell, d) => {
    const [x, y] = place(cell);
    const ring = document.createElementNS(SVG, "circle");
    ring.setAttribute("cx", x + 0.5); ring.setAttribute("cy", y + 0.5); ring.setAttribute("r", 0.35);
    ring.setAttribute("class", "drone"); ring.dataset.drone = `${d}`;
    svg.appendChild(ring);
  });
  state.next_cells.forEach((cell, d) => {
    const [x, y] = place(cell);
    const mark = document.createElementNS(SVG, "path");
    mark.setAttribute("d", `M${x + 0.3} ${y + 0.3}L${x + 0.7} ${y + 0.7}M${x + 0.7} ${y + 0.3}L${x + 0.3} ${y + 0.7}`);
    mark.setAttribute("class", "next"); mark.dataset.drone = `${d}`; mark.dataset.cell = `${cell}`;
    svg.appendChild(mark);
    const label = document.createElementNS(SVG, "text");
    label.setAttribute("x", x + 0.05); label.setAttribute("y", y + 0.3 + 0.3 * d);
    label.textContent = `D${d}`;
    svg.appendChild(label);
  });
}

$("btn-live-start").addEventListener("click", start);
$("btn-live-open").addEventListener("click", () => open($("live-open-id").value.trim()));
$("reading-form").addEventListener("submit", formReading);
document.addEventListener("keydown", onKey);
// Ready once a session named in the address is shown (the browser tests wait for it).
call("/api/settings").then((settings) => { live.settings = settings; }).catch(() => {})
  .then(() => (location.hash.length > 1 ? open(location.hash.slice(1)) : null)).finally(() => {
  document.body.dataset.ready = "true";
});
