// Read-only DSR viewer: draws /api/graph and redraws on each server-sent event from /api/events.
"use strict";
const NS = "http://www.w3.org/2000/svg";
const COLORS = { person: "#d33", chair: "#27c", table: "#a6c", object: "#888", root: "#222",
                 omnirobot: "#2a2", differentialrobot: "#2a2" };
let current = null;

function el(tag, attrs, parent) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}
function color(type) { return COLORS[type] || "#c80"; }
function showDetails(obj) { document.getElementById("details").textContent = JSON.stringify(obj, null, 2); }

const MAX_GRAPH_NODES = 300;  // beyond this the graph view shows the first levels only

function drawGraph(view) {
  const svg = document.getElementById("graph-view");
  svg.replaceChildren();
  const w = svg.clientWidth || 600, h = svg.clientHeight || 400;
  const byId = new Map(view.nodes.map(n => [n.id, n]));
  const children = new Map();
  for (const e of view.edges) {
    if (!children.has(e.src)) children.set(e.src, []);
    children.get(e.src).push(e.dst);
  }
  // levels: breadth first from the root along every edge; unreached nodes go on a last row
  const level = new Map();
  const start = view.root && byId.has(view.root) ? [view.root] : [];
  for (const r of start) level.set(r, 0);
  const queue = [...start];
  while (queue.length) {
    const id = queue.shift();
    for (const c of children.get(id) || []) if (!level.has(c)) { level.set(c, level.get(id) + 1); queue.push(c); }
  }
  const maxLevel = Math.max(0, ...level.values());
  for (const n of view.nodes) if (!level.has(n.id)) level.set(n.id, maxLevel + 1);
  let nodes = view.nodes;
  if (nodes.length > MAX_GRAPH_NODES) {
    nodes = [...nodes].sort((a, b) => level.get(a.id) - level.get(b.id)).slice(0, MAX_GRAPH_NODES);
    el("text", { x: 8, y: h - 8, class: "note" }, svg).textContent =
      `showing ${MAX_GRAPH_NODES} of ${view.nodes.length} nodes (the top levels)`;
  }
  const rows = new Map();
  for (const n of nodes) {
    const l = level.get(n.id);
    if (!rows.has(l)) rows.set(l, []);
    rows.get(l).push(n.id);
  }
  const nRows = Math.max(1, rows.size);
  const pos = new Map();
  [...rows.keys()].sort((a, b) => a - b).forEach((l, i) => {
    const ids = rows.get(l);
    ids.forEach((id, j) => pos.set(id, [(j + 1) * w / (ids.length + 1), 30 + i * (h - 60) / Math.max(1, nRows - 1)]));
  });
  const gEdges = el("g", {}, svg), gNodes = el("g", {}, svg);
  for (const e of view.edges) {
    const a = pos.get(e.src), b = pos.get(e.dst);
    if (!a || !b) continue;
    const g = el("g", { class: "edge", "data-src": e.src, "data-dst": e.dst, "data-type": e.type }, gEdges);
    el("line", { x1: a[0], y1: a[1], x2: b[0], y2: b[1] }, g);
    el("text", { x: (a[0] + b[0]) / 2 + 3, y: (a[1] + b[1]) / 2 }, g).textContent = e.type;
    g.addEventListener("click", () => showDetails(e));
  }
  for (const n of nodes) {
    const [x, y] = pos.get(n.id);
    const g = el("g", { class: "node", "data-id": n.id, "data-name": n.name, "data-type": n.type }, gNodes);
    el("circle", { cx: x, cy: y, r: 8, fill: color(n.type) }, g);
    el("text", { x: x + 10, y: y + 4 }, g).textContent = n.name;
    g.addEventListener("click", () => showDetails(n));
  }
}

function drawTop(view) {
  const svg = document.getElementById("top-view");
  svg.replaceChildren();
  const w = svg.clientWidth || 600, h = svg.clientHeight || 400;
  const pts = view.objects.map(o => [o.x, o.y, o.ex, o.ey]);
  if (view.robot) pts.push([view.robot.x, view.robot.y, 0.3, 0.3]);
  let xmin = -1, xmax = 1, ymin = -1, ymax = 1;
  for (const [x, y, ex, ey] of pts) {
    xmin = Math.min(xmin, x - ex); xmax = Math.max(xmax, x + ex);
    ymin = Math.min(ymin, y - ey); ymax = Math.max(ymax, y + ey);
  }
  const pad = 0.5; xmin -= pad; xmax += pad; ymin -= 2.5 * pad; ymax += pad;  // labels go right (-y)
  // REP-103 seen from above: x forward drawn up, y left drawn left
  const s = Math.min(w / (ymax - ymin), h / (xmax - xmin));
  const px = (x, y) => [w / 2 - (y - (ymin + ymax) / 2) * s, h / 2 - (x - (xmin + xmax) / 2) * s];
  const grid = el("g", { class: "grid" }, svg);
  for (let x = Math.ceil(xmin); x <= xmax; x++) { const a = px(x, ymin), b = px(x, ymax); el("line", { x1: a[0], y1: a[1], x2: b[0], y2: b[1] }, grid); }
  for (let y = Math.ceil(ymin); y <= ymax; y++) { const a = px(xmin, y), b = px(xmax, y); el("line", { x1: a[0], y1: a[1], x2: b[0], y2: b[1] }, grid); }
  el("text", { x: 6, y: h - 6, fill: "#999" }, svg).textContent = "grid 1 m; x (red) forward, y (green) left";
  const o0 = px(0, 0), ox = px(1, 0), oy = px(0, 1);
  el("line", { class: "axis", x1: o0[0], y1: o0[1], x2: ox[0], y2: ox[1], stroke: "#c33" }, svg);
  el("line", { class: "axis", x1: o0[0], y1: o0[1], x2: oy[0], y2: oy[1], stroke: "#3a3" }, svg);
  if (view.robot) {
    const r = view.robot, [cx, cy] = px(r.x, r.y), k = 0.25 * s;
    const tip = px(r.x + 0.35 * Math.cos(r.yaw), r.y + 0.35 * Math.sin(r.yaw));
    const g = el("g", { class: "robot", "data-name": r.name, "data-x": r.x.toFixed(3), "data-y": r.y.toFixed(3) }, svg);
    el("circle", { cx, cy, r: k, fill: "#2a2", "fill-opacity": 0.3, stroke: "#2a2" }, g);
    el("line", { x1: cx, y1: cy, x2: tip[0], y2: tip[1], stroke: "#2a2", "stroke-width": 2 }, g);
    el("text", { x: cx + k + 2, y: cy }, g).textContent = r.name;
  }
  for (const o of view.objects) {
    const [cx, cy] = px(o.x, o.y);
    const bw = Math.max(2, 2 * o.ey * s), bh = Math.max(2, 2 * o.ex * s);
    const g = el("g", { class: "obj", "data-name": o.name, "data-type": o.type,
                        "data-x": o.x.toFixed(3), "data-y": o.y.toFixed(3) }, svg);
    el("rect", { class: "uncertainty", x: cx - bw / 2, y: cy - bh / 2, width: bw, height: bh,
                 fill: color(o.type), stroke: color(o.type) }, g);
    el("circle", { cx, cy, r: 3, fill: color(o.type) }, g);
    const who = o.obj_id && o.obj_id !== "unknown" ? " " + o.obj_id : "";
    const label = `${o.obj_type}${who} #${o.uid} (${Number(o.c_type).toFixed(2)})`;
    const right = cx + bw / 2 + 3 + 6.5 * label.length < w;  // else the label goes left of the box
    el("text", { class: "label", x: right ? cx + bw / 2 + 3 : cx - bw / 2 - 3, y: cy + 4,
                 "text-anchor": right ? "start" : "end" }, g).textContent = label;
    g.addEventListener("click", () => showDetails(o));
  }
}

function render(view) {
  current = view;
  document.getElementById("graph-name").textContent = view.graph;
  document.getElementById("n-nodes").textContent = view.nodes.length;
  document.getElementById("n-objects").textContent = view.objects.length;
  document.getElementById("version").textContent = view.version;
  drawGraph(view);
  drawTop(view);
}

function connect() {
  const es = new EventSource("api/events");
  es.onopen = () => { document.getElementById("status").textContent = "live"; };
  es.onmessage = (ev) => render(JSON.parse(ev.data));
  es.onerror = () => { document.getElementById("status").textContent = "reconnecting..."; };
}

fetch("api/graph").then(r => r.json()).then(render).finally(connect);
window.addEventListener("resize", () => current && render(current));
