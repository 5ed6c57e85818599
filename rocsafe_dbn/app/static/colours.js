// What the mission designer and the live page draw alike: the drones' colours, SVG elements,
// and the belief's colour scale with its colourbar. Loaded before each page's own script.
"use strict";

const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
const SVG = "http://www.w3.org/2000/svg";

function svgElement(name, attributes, text) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attributes)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

// The belief's colours: white (no belief) to dark red (the top of the scale), through the
// stops of a sequential map, so that equal beliefs always have equal colours. Each page maps
// a belief to its place ``t`` on the scale, 0 to 1.
const BELIEF_STOPS = [[255, 255, 255], [252, 187, 161], [251, 106, 74], [203, 24, 29], [103, 0, 13]];

function scaleColour(t) {
  const s = Math.min(1, Math.max(0, t)) * (BELIEF_STOPS.length - 1);
  const i = Math.min(BELIEF_STOPS.length - 2, Math.floor(s));
  const [a, b] = [BELIEF_STOPS[i], BELIEF_STOPS[i + 1]];
  const mix = a.map((v, k) => Math.round(v + (b[k] - v) * (s - i)));
  return `rgb(${mix.join(", ")})`;
}

// A colourbar's gradient bar in ``svg`` (emptied and sized first), ``left`` and ``right``
// pixels left free for the ticks' labels; returns the bar's length in pixels. The page adds
// its ticks under the bar (y 14 and below) and the "belief" label right of it.
function drawScaleBar(svg, width, height, left, right) {
  svg.setAttribute("width", width);
  svg.setAttribute("height", height);
  svg.innerHTML = "";
  const gradient = svgElement("linearGradient", {id: `${svg.id}-gradient`});
  BELIEF_STOPS.forEach((c, i) => gradient.append(svgElement("stop",
    {offset: `${(100 * i / (BELIEF_STOPS.length - 1)).toFixed(1)}%`, "stop-color": `rgb(${c.join(", ")})`})));
  const defs = svgElement("defs", {});
  defs.append(gradient);
  svg.append(defs);
  const span = width - left - right;
  svg.append(svgElement("rect", {x: left, y: 2, width: span, height: 12, fill: `url(#${svg.id}-gradient)`,
    stroke: "#999", "stroke-width": 0.5}));
  return span;
}
