// ceci-planner viewer: draws a scene graph, its affordance estimates and a plan, as SVG.
// Plain browser JavaScript, no build step and nothing loaded from elsewhere. The page calls
// the service's own API: /taxonomy, /viewer/examples, /viewer/graph (the graph as the API
// reads it, in our shape), /affordance and /plan. With a token, every call sends
// `Authorization: Bearer <token>` (the token stays in this tab's sessionStorage).
//
// Drawing rules (shared with `ceci plan --png`, service/cli/plan_plot.py): rooms are labelled
// "id · label", candidates are coloured by p(affordance) on one scale with a legend, the route
// follows each leg's travel path (room_order[i].path), labels never overlap one another nor a
// marker (a greedy placement around each anchor; a label with no free spot is left out and
// shown on hover instead), and the axes are in metres.
"use strict";

(() => {
  const SVG_NS = "http://www.w3.org/2000/svg";
  const $ = (id) => document.getElementById(id);
  const VIRIDIS = [
    [68, 1, 84], [72, 40, 120], [62, 73, 137], [49, 104, 142], [38, 130, 142],
    [31, 158, 137], [53, 183, 121], [110, 206, 88], [181, 222, 43], [253, 231, 37],
  ];
  const TOKEN_KEY = "ceci-viewer-token";
  const state = {
    graphText: null, // the graph JSON as given (sent as it is)
    nodes: new Map(), // id -> node in our shape
    parent: new Map(),
    children: new Map(),
    positions: new Map(), // id -> [x, y] (rooms and places may be centroids)
    estimates: new Map(), // id -> /affordance node
    plan: null,
    planStart: null, // the start the plan was made from: {node} or {position}
    selected: null,
    hovered: null,
    lastDraw: null,
  };

  // ------------------------------------------------------------------ helpers
  function svg(tag, attrs, parent) {
    const el = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, String(v));
    if (parent) parent.appendChild(el);
    return el;
  }
  function html(tag, attrs, text) {
    const el = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, String(v));
    if (text !== undefined) el.textContent = text;
    return el;
  }
  function colour(p) {
    const t = Math.min(1, Math.max(0, Number(p) || 0)) * (VIRIDIS.length - 1);
    const i = Math.min(VIRIDIS.length - 2, Math.floor(t));
    const f = t - i;
    const c = VIRIDIS[i].map((v, k) => Math.round(v + (VIRIDIS[i + 1][k] - v) * f));
    return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
  }
  const fmt = (v, d = 2) => (typeof v === "number" && Number.isFinite(v) ? v.toFixed(d) : String(v));
  function setBusy(s) {
    document.body.dataset.state = s;
  }

  // ------------------------------------------------------------------ API
  class ApiError extends Error {
    constructor(status, problems, body) {
      super(problems.join("\n"));
      this.status = status;
      this.problems = problems;
      this.body = body;
    }
  }
  function authHeaders(json) {
    const h = {};
    if (json) h["Content-Type"] = "application/json";
    const token = $("token").value.trim();
    if (token) h.Authorization = "Bearer " + token;
    return h;
  }
  async function api(method, path, rawBody, asText = false) {
    let resp;
    try {
      resp = await fetch(path, {
        method,
        headers: authHeaders(rawBody !== undefined),
        body: rawBody,
        cache: "no-store",
      });
    } catch (err) {
      throw new ApiError(0, [`cannot reach the service at ${location.origin} (${err.message})`], null);
    }
    const text = await resp.text();
    if (resp.ok && asText) return text;
    let data = null;
    try {
      data = text ? JSON.parse(text) : null;
    } catch (_) {
      data = null;
    }
    if (!resp.ok) {
      const items = data && Array.isArray(data.detail) ? data.detail : [];
      const problems = items.length
        ? items.map((d) => `${(d.loc || []).join(".")}: ${d.msg}`)
        : [`HTTP ${resp.status}: ${text.slice(0, 300)}`];
      if (resp.status === 401) problems.push("This service needs its API token: enter it under “API token”.");
      throw new ApiError(resp.status, problems, data);
    }
    return data;
  }

  // ------------------------------------------------------------------ messages
  function showMessage(err) {
    const box = $("message");
    box.replaceChildren();
    if (!err) {
      box.hidden = true;
      return;
    }
    const problems = err instanceof ApiError ? err.problems : [String(err.message || err)];
    const list = html("ul");
    for (const p of problems) list.appendChild(html("li", {}, p));
    box.appendChild(list);
    const supported = err instanceof ApiError && err.body ? err.body.supported : null;
    if (supported) {
      box.appendChild(html("p", {}, "Supported tasks (category: affordance — example phrases):"));
      const ul = html("ul", { class: "supported" });
      for (const [cat, affs] of Object.entries(supported)) {
        for (const [aff, phrases] of Object.entries(affs)) {
          ul.appendChild(html("li", {}, `${cat}:${aff} — ${phrases.slice(0, 2).join("; ")}`));
        }
      }
      box.appendChild(ul);
    }
    box.hidden = false;
    if (err instanceof ApiError && err.status === 401) $("token").focus();
  }

  // ------------------------------------------------------------------ graph
  function setGraph(doc) {
    state.nodes = new Map();
    state.parent = new Map();
    state.children = new Map();
    state.positions = new Map();
    for (const n of doc.nodes) state.nodes.set(n.id, n);
    for (const e of doc.edges) {
      if (e.relation !== "contains") continue;
      state.parent.set(e.target, e.source);
      if (!state.children.has(e.source)) state.children.set(e.source, []);
      state.children.get(e.source).push(e.target);
    }
    state.adjacent = doc.edges.filter((e) => e.relation === "adjacent");
    for (const n of doc.nodes) if (Array.isArray(n.position)) state.positions.set(n.id, [n.position[0], n.position[1]]);
    // Rooms and places without a position: the centroid of their positioned objects, as the
    // planner's travel costs take it.
    for (const layer of ["place", "room"]) {
      for (const n of doc.nodes) {
        if (n.layer !== layer || state.positions.has(n.id)) continue;
        const pts = objectsUnder(n.id).map((o) => state.positions.get(o)).filter(Boolean);
        if (pts.length) {
          state.positions.set(n.id, [
            pts.reduce((s, p) => s + p[0], 0) / pts.length,
            pts.reduce((s, p) => s + p[1], 0) / pts.length,
          ]);
        }
      }
    }
    state.roomOf = new Map();
    for (const n of doc.nodes) {
      if (n.layer !== "object") continue;
      let cur = state.parent.get(n.id);
      while (cur !== undefined && state.nodes.get(cur) && state.nodes.get(cur).layer !== "room") cur = state.parent.get(cur);
      if (cur !== undefined) state.roomOf.set(n.id, cur);
    }
    fillStartChoices();
    fillObjectChoices();
  }
  function objectsUnder(id) {
    const out = [];
    const stack = [...(state.children.get(id) || [])];
    while (stack.length) {
      const c = stack.pop();
      const node = state.nodes.get(c);
      if (!node) continue;
      if (node.layer === "object") out.push(c);
      else stack.push(...(state.children.get(c) || []));
    }
    return out;
  }
  const layerNodes = (layer) => [...state.nodes.values()].filter((n) => n.layer === layer);
  // "id · label"; a generic label ("room") gives way to the metadata's region label.
  const GENERIC_ROOM_LABELS = new Set(["room", "region", "unknown", ""]);
  function roomName(n) {
    let label = n.label || "";
    const meta = n.metadata || {};
    if (GENERIC_ROOM_LABELS.has(label.trim().toLowerCase())) {
      const region = meta.mp3d_region_label || meta.region_label;
      if (typeof region === "string" && region.trim()) label = region.trim();
    }
    return label && label !== n.id ? `${n.id} · ${label}` : n.id;
  }
  // A room's floor box from its metadata (bbox_min, bbox_max), else null.
  function roomBox(n) {
    const meta = n.metadata || {};
    const ok = (v) => Array.isArray(v) && v.length >= 2 && v.slice(0, 2).every((c) => typeof c === "number" && Number.isFinite(c));
    return ok(meta.bbox_min) && ok(meta.bbox_max) ? [meta.bbox_min.slice(0, 2), meta.bbox_max.slice(0, 2)] : null;
  }
  function fillStartChoices() {
    const sel = $("start");
    const keep = sel.value;
    sel.replaceChildren();
    for (const layer of ["room", "place"]) {
      for (const n of layerNodes(layer)) {
        sel.appendChild(html("option", { value: n.id }, `${layer === "room" ? roomName(n) : n.id + " (place)"}`));
      }
    }
    if (keep && state.nodes.has(keep)) sel.value = keep;
  }
  function fillObjectChoices() {
    const sel = $("object-select");
    sel.replaceChildren(html("option", { value: "" }, "(none)"));
    const objs = layerNodes("object").sort((a, b) => a.id.localeCompare(b.id));
    for (const n of objs) sel.appendChild(html("option", { value: n.id }, `${n.id} (${n.label})`));
  }

  async function readGraph(text, name) {
    showMessage(null);
    try {
      JSON.parse(text);
    } catch (err) {
      showMessage(new Error(`${name} is not JSON: ${err.message}`));
      return false;
    }
    setBusy("loading");
    $("graph-status").textContent = `Reading ${name}…`;
    const body = `{"graph":${text}}`;
    try {
      const [read, est] = await Promise.all([
        api("POST", "/viewer/graph", body),
        api("POST", "/affordance", body),
      ]);
      state.graphText = text;
      state.plan = null;
      state.selected = null;
      setGraph(read.graph);
      state.estimates = new Map(est.nodes.map((n) => [n.id, n]));
      const rooms = layerNodes("room").length;
      $("graph-status").textContent = `${name}: ${read.graph.nodes.length} nodes, ${rooms} rooms, ${est.nodes.length} objects estimated.`;
      renderPlanLists();
      draw();
      setBusy("graph");
      return true;
    } catch (err) {
      $("graph-status").textContent = `Could not read ${name}.`;
      showMessage(err);
      setBusy("error");
      return false;
    }
  }

  async function loadExample(name) {
    if (!name) return false;
    try {
      const text = await api("GET", `/viewer/examples/${encodeURIComponent(name)}`, undefined, true);
      $("graph-text").value = text.length < 200000 ? text : "";
      return await readGraph(text, `example ${name}`);
    } catch (err) {
      showMessage(err);
      setBusy("error");
      return false;
    }
  }

  // ------------------------------------------------------------------ plan
  function parseTask(text) {
    const t = text.trim();
    const m = /^([^\s:]+):([^\s:]+)$/.exec(t);
    return m ? { category: m[1], affordance: m[2] } : t;
  }
  async function runPlan() {
    showMessage(null);
    if (!state.graphText) {
      showMessage(new Error("Load or paste a scene graph first."));
      return false;
    }
    const task = parseTask($("task").value);
    if (!task) {
      showMessage(new Error("Type a task, e.g. “fetch a chair to drag”."));
      $("task").focus();
      return false;
    }
    const start = { node: $("start").value };
    const options = {};
    const maxTargets = Number.parseInt($("max-targets").value, 10);
    if (Number.isFinite(maxTargets)) options.max_targets = maxTargets;
    const w = $("cost-weight").value.trim();
    if (w !== "") options.cost_weight = Number(w);
    setBusy("planning");
    const body = `{"graph":${state.graphText},"task":${JSON.stringify(task)},"start":${JSON.stringify(start)},"options":${JSON.stringify(options)}}`;
    try {
      state.plan = await api("POST", "/plan", body);
      state.planStart = start;
      for (const n of state.plan.affordances || []) {
        state.estimates.set(n.id, { ...(state.estimates.get(n.id) || {}), ...n });
      }
      renderPlanLists();
      draw();
      const ms = performance.now();
      document.body.dataset.drawnMs = ms.toFixed(1);
      performance.mark("ceci-plan-drawn");
      setBusy("drawn");
      return true;
    } catch (err) {
      showMessage(err);
      setBusy("error");
      return false;
    }
  }

  function costUnit() {
    const warnings = (state.plan && state.plan.warnings) || [];
    return warnings.some((w) => w.includes("hop counts")) ? "hops" : "m";
  }
  function renderPlanLists() {
    const plan = state.plan;
    const targets = $("targets");
    const rooms = $("rooms");
    const warnings = $("warnings");
    targets.replaceChildren();
    rooms.replaceChildren();
    warnings.replaceChildren();
    if (!plan) {
      $("summary").textContent = "No plan yet.";
      return;
    }
    const unit = costUnit();
    const aff = plan.task.affordance;
    $("summary").textContent =
      `${plan.task.category} → ${aff}: expected cost ${fmt(plan.expected_cost, 1)} ${unit}` +
      (plan.expected_cost_if_found == null
        ? ", "
        : ` (${fmt(plan.expected_cost_if_found, 1)} ${unit} if one is found), `) +
      `success probability ${fmt(plan.success_probability)}, ${plan.method} order.`;
    plan.targets.forEach((t, i) => {
      const li = html("li", { "data-node-id": t.id, "data-rank": i + 1 });
      const b = html(
        "button",
        { type: "button", "aria-pressed": String(state.selected === t.id) },
        `${t.id} · ${t.room} · p ${fmt(t.probability)} · ${fmt(t.travel_cost, 1)} ${unit}`,
      );
      b.title = `score ${fmt(t.score, 3)} = p / (1 + w · travel cost)`;
      b.addEventListener("click", () => select(t.id, true));
      b.addEventListener("focus", () => select(t.id, false));
      li.appendChild(b);
      targets.appendChild(li);
    });
    if (!plan.targets.length) targets.appendChild(html("li", {}, "(none)"));
    plan.room_order.forEach((r) => {
      let text = `${r.room} · p ${fmt(r.probability)} · at ${fmt(r.arrival_cost, 1)} ${unit}`;
      if (r.observed_candidates !== undefined) text += `, observed candidates ${fmtValue(r.observed_candidates)}`;
      rooms.appendChild(html("li", { "data-room": r.room }, text));
    });
    if (!plan.room_order.length) rooms.appendChild(html("li", {}, "(none)"));
    for (const w of plan.warnings || []) warnings.appendChild(html("li", {}, w));
    for (const u of plan.unreachable || []) warnings.appendChild(html("li", {}, `unreachable ${u.id}: ${u.reason}`));
  }

  // ------------------------------------------------------------------ details
  function fmtValue(v) {
    if (typeof v === "number") return fmt(v, 3);
    if (v === null || v === undefined) return "–";
    if (typeof v === "string") return v;
    if (Array.isArray(v)) return v.map(fmtValue).join(", ");
    return Object.entries(v).map(([k, x]) => `${k}: ${fmtValue(x)}`).join(", ");
  }
  function bars(dist) {
    const wrap = html("div");
    for (const [k, p] of Object.entries(dist).sort((a, b) => b[1] - a[1])) {
      const row = html("div", { class: "bar" });
      row.appendChild(html("span", { class: "val" }, fmt(p)));
      const fill = html("span", { class: "fill" });
      fill.style.width = `${Math.round(Math.max(0, Math.min(1, p)) * 90)}px`;
      row.appendChild(fill);
      row.appendChild(html("span", {}, k));
      wrap.appendChild(row);
    }
    return wrap;
  }
  function renderDetails(id) {
    const box = $("details");
    box.replaceChildren();
    const n = id ? state.nodes.get(id) : null;
    if (!n) {
      box.appendChild(html("p", {}, "Hover, focus or click an object."));
      return;
    }
    const table = html("table");
    const row = (k, v) => {
      const tr = html("tr");
      tr.appendChild(html("th", { scope: "row" }, k));
      const td = html("td");
      if (v instanceof Node) td.appendChild(v);
      else td.textContent = v;
      tr.appendChild(td);
      table.appendChild(tr);
    };
    row("id", n.id);
    row("label", n.label);
    if (n.raw_label) row("raw label", n.raw_label);
    const room = state.roomOf.get(n.id);
    if (room) row("room", roomName(state.nodes.get(room)));
    if (Array.isArray(n.position)) row("position", n.position.map((v) => fmt(v, 2)).join(", ") + " m");
    const est = state.estimates.get(n.id);
    if (est) {
      row("category", est.category);
      row("estimate", bars(est.affordances));
      if (est.source !== undefined) row("source", fmtValue(est.source));
      if (est.success !== undefined) row("success", fmtValue(est.success));
      if (est.explanation !== undefined) row("explanation", explanation(est.explanation));
      for (const [k, v] of Object.entries(est)) {
        if (!["id", "label", "category", "affordances", "source", "success", "explanation"].includes(k)) row(k, fmtValue(v));
      }
    } else {
      row("estimate", "none (its class has no affordance category)");
    }
    const plan = state.plan;
    if (plan) {
      const rank = plan.targets.findIndex((t) => t.id === n.id);
      if (rank >= 0) {
        const t = plan.targets[rank];
        row("target", `#${rank + 1}: p ${fmt(t.probability)}, travel ${fmt(t.travel_cost, 1)} ${costUnit()}, score ${fmt(t.score, 3)}`);
        for (const [k, v] of Object.entries(t)) {
          if (!["id", "room", "probability", "travel_cost", "score"].includes(k)) row(`target ${k}`, fmtValue(v));
        }
      }
    }
    box.appendChild(table);
  }
  function explanation(value) {
    if (!Array.isArray(value)) return fmtValue(value);
    const ol = html("ol");
    for (const item of value) ol.appendChild(html("li", {}, fmtValue(item)));
    return ol;
  }
  function select(id, pin) {
    if (pin) state.selected = id || null;
    state.hovered = pin ? null : id;
    const shown = state.hovered || state.selected;
    for (const el of document.querySelectorAll("#map .object.selected")) el.classList.remove("selected");
    if (shown) {
      const el = objectElements.get(shown);
      if (el) el.classList.add("selected");
    }
    for (const b of document.querySelectorAll("#targets li")) {
      const btn = b.querySelector("button");
      if (btn) btn.setAttribute("aria-pressed", String(b.dataset.nodeId === state.selected));
    }
    if (pin && $("object-select").value !== (id || "")) $("object-select").value = id || "";
    renderDetails(shown);
  }

  // ------------------------------------------------------------------ label placement
  class Placer {
    // Boxes (x, y, w, h) in screen pixels, in a grid of `cell` px buckets.
    constructor(width, height) {
      this.cell = 40;
      this.grid = new Map();
      this.width = width;
      this.height = height;
    }
    *cells(b) {
      const c = this.cell;
      for (let i = Math.floor(b.x / c); i <= Math.floor((b.x + b.w) / c); i++) {
        for (let j = Math.floor(b.y / c); j <= Math.floor((b.y + b.h) / c); j++) yield `${i},${j}`;
      }
    }
    add(b) {
      for (const k of this.cells(b)) {
        if (!this.grid.has(k)) this.grid.set(k, []);
        this.grid.get(k).push(b);
      }
    }
    free(b, ignore) {
      if (b.x < 2 || b.y < 2 || b.x + b.w > this.width - 2 || b.y + b.h > this.height - 2) return false;
      for (const k of this.cells(b)) {
        for (const o of this.grid.get(k) || []) {
          if (o.owner === ignore) continue;
          if (b.x < o.x + o.w && o.x < b.x + b.w && b.y < o.y + o.h && o.y < b.y + b.h) return false;
        }
      }
      return true;
    }
    // The first free spot around (x, y) for a w x h label beside a marker of radius r: clear of
    // every box but the anchor's own marker (`anchor`); the label's box is added as `owner`.
    place(x, y, w, h, r, anchor, owner, rings) {
      for (let ring = 0; ring < rings; ring++) {
        const g = r + 3 + ring * (h + 4);
        const spots = [
          [x + g, y - h / 2], [x - g - w, y - h / 2], [x - w / 2, y - g - h], [x - w / 2, y + g],
          [x + g * 0.7, y - g * 0.7 - h], [x + g * 0.7, y + g * 0.7], [x - g * 0.7 - w, y - g * 0.7 - h], [x - g * 0.7 - w, y + g * 0.7],
        ];
        for (const [bx, by] of spots) {
          const b = { x: bx, y: by, w, h, owner };
          if (this.free(b, anchor)) {
            this.add(b);
            return { box: b, far: ring > 0 };
          }
        }
      }
      return null;
    }
  }
  let measureCtx = null;
  function textWidth(text, font) {
    if (!measureCtx) measureCtx = document.createElement("canvas").getContext("2d");
    measureCtx.font = font;
    return measureCtx.measureText(text).width;
  }

  // ------------------------------------------------------------------ drawing
  const objectElements = new Map();
  function hull(points) {
    const pts = points.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
    if (pts.length < 3) return pts;
    const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    const lower = [];
    for (const p of pts) {
      while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], p) <= 0) lower.pop();
      lower.push(p);
    }
    const upper = [];
    for (const p of pts.reverse()) {
      while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], p) <= 0) upper.pop();
      upper.push(p);
    }
    return lower.slice(0, -1).concat(upper.slice(0, -1));
  }
  function padded(points, pad) {
    const out = [];
    for (const [x, y] of points) {
      for (let k = 0; k < 8; k++) {
        const a = (k * Math.PI) / 4;
        out.push([x + pad * Math.cos(a), y + pad * Math.sin(a)]);
      }
    }
    return hull(out);
  }
  function niceStep(span, target) {
    const raw = span / Math.max(1, target);
    const mag = 10 ** Math.floor(Math.log10(raw));
    for (const m of [1, 2, 5, 10]) if (m * mag >= raw) return m * mag;
    return 10 * mag;
  }

  function draw() {
    const map = $("map");
    map.replaceChildren();
    objectElements.clear();
    const plan = state.plan;
    const aff = plan ? plan.task.affordance : null;
    renderLegend(aff); // first: the legend's height changes the map's
    const W = map.clientWidth || 800;
    const H = map.clientHeight || 600;
    const probs = new Map();
    if (plan) for (const n of plan.affordances || []) probs.set(n.id, n.affordances[aff] ?? 0);
    const ranks = new Map();
    if (plan) plan.targets.forEach((t, i) => ranks.set(t.id, i + 1));

    let startXY = null;
    let startNode = null;
    if (plan && state.planStart) {
      if (state.planStart.node) {
        startNode = state.planStart.node;
        startXY = state.positions.get(startNode) || null;
      } else if (state.planStart.position) {
        startXY = [state.planStart.position[0], state.planStart.position[1]];
      }
    }
    const all = [...state.positions.values()];
    if (startXY) all.push(startXY);
    for (const room of layerNodes("room")) {
      const box = roomBox(room);
      if (box) all.push(box[0], box[1]);
    }
    if (!all.length) {
      svg("text", { x: 20, y: 30, class: "label" }, map).textContent = state.nodes.size
        ? "The graph has no positions to draw it by."
        : "Load a scene graph to draw it.";
      return;
    }
    let [minX, maxX, minY, maxY] = [Infinity, -Infinity, Infinity, -Infinity];
    for (const [x, y] of all) {
      minX = Math.min(minX, x); maxX = Math.max(maxX, x);
      minY = Math.min(minY, y); maxY = Math.max(maxY, y);
    }
    const spanX = Math.max(maxX - minX, 1);
    const spanY = Math.max(maxY - minY, 1);
    const margin = { left: 56, right: 40, top: 40, bottom: 44 };
    const scale = Math.min((W - margin.left - margin.right) / spanX, (H - margin.top - margin.bottom) / spanY);
    const offX = margin.left + (W - margin.left - margin.right - spanX * scale) / 2;
    const offY = margin.top + (H - margin.top - margin.bottom - spanY * scale) / 2;
    const sx = (x) => offX + (x - minX) * scale;
    const sy = (y) => offY + (maxY - y) * scale;
    const S = (p) => [sx(p[0]), sy(p[1])];

    const defs = svg("defs", {}, map);
    const marker = svg("marker", { id: "arrow", viewBox: "0 0 10 10", refX: 8, refY: 5, markerWidth: 7, markerHeight: 7, orient: "auto-start-reverse" }, defs);
    svg("path", { d: "M0,0 L10,5 L0,10 z", fill: "#c0392b" }, marker);
    drawAxes(map, W, H, margin, minX, maxX, minY, maxY, sx, sy);

    const gAreas = svg("g", { class: "areas" }, map);
    const gEdges = svg("g", { class: "edges" }, map);
    const gRoute = svg("g", { class: "route", id: "route" }, map);
    const gPlaces = svg("g", { class: "places" }, map);
    const gObjects = svg("g", { class: "objects" }, map);
    const gRooms = svg("g", { class: "rooms" }, map);
    const gMarks = svg("g", { class: "marks" }, map);
    const gLabels = svg("g", { class: "labels" }, map);
    const placer = new Placer(W, H);

    const rooms = layerNodes("room").filter((n) => state.positions.has(n.id));
    for (const room of rooms) {
      const box = roomBox(room);
      if (box) {
        const [[x0, y0], [x1, y1]] = [S(box[0]), S(box[1])];
        svg("rect", { class: "room-area", x: Math.min(x0, x1), y: Math.min(y0, y1), width: Math.abs(x1 - x0), height: Math.abs(y1 - y0) }, gAreas);
        continue;
      }
      const pts = objectsUnder(room.id).map((o) => state.positions.get(o)).filter(Boolean).map(S);
      pts.push(S(state.positions.get(room.id)));
      const poly = padded(hull(pts), 14);
      svg("polygon", { class: "room-area", points: poly.map((p) => p.join(",")).join(" ") }, gAreas);
    }
    for (const e of state.adjacent || []) {
      const a = state.positions.get(e.source);
      const b = state.positions.get(e.target);
      if (!a || !b) continue;
      const [x1, y1] = S(a);
      const [x2, y2] = S(b);
      svg("line", { class: "adjacent", x1, y1, x2, y2 }, gEdges);
    }
    for (const p of layerNodes("place")) {
      const xy = state.positions.get(p.id);
      if (!xy) continue;
      const [x, y] = S(xy);
      svg("rect", { class: "place-mark", x: x - 2.5, y: y - 2.5, width: 5, height: 5, "data-node-id": p.id }, gPlaces);
    }

    // Objects: others small and grey, candidates coloured by p, targets ringed.
    const objects = layerNodes("object").filter((n) => state.positions.has(n.id));
    const order = objects.slice().sort((a, b) => (probs.has(a.id) ? 1 : 0) - (probs.has(b.id) ? 1 : 0));
    for (const n of order) {
      const [x, y] = S(state.positions.get(n.id));
      const isCand = probs.has(n.id);
      const rank = ranks.get(n.id);
      const cls = ["object", isCand ? "candidate" : "other", rank ? "target" : ""].join(" ").trim();
      const g = svg("g", { class: cls, "data-node-id": n.id, transform: `translate(${x.toFixed(1)},${y.toFixed(1)})` }, gObjects);
      const r = rank ? 7 : isCand ? 6 : 3.5;
      if (isCand) {
        g.setAttribute("data-p", probs.get(n.id).toFixed(4));
        g.setAttribute("tabindex", "0");
        g.setAttribute("role", "button");
        g.setAttribute("aria-label", `${n.id} (${n.label}), p(${aff}) ${fmt(probs.get(n.id))}${rank ? `, target ${rank}` : ""}`);
      }
      if (rank) g.setAttribute("data-rank", rank);
      const dot = svg("circle", { class: "dot", r }, g);
      if (isCand) dot.setAttribute("fill", colour(probs.get(n.id)));
      svg("circle", { class: "ring", r: r + 3.5, fill: "none", stroke: "none" }, g);
      svg("title", {}, g).textContent = `${n.id} (${n.label})`;
      g.addEventListener("mouseenter", () => select(n.id, false));
      g.addEventListener("mouseleave", () => select(null, false));
      g.addEventListener("focus", () => select(n.id, false));
      g.addEventListener("blur", () => select(null, false));
      g.addEventListener("click", () => select(n.id, true));
      g.addEventListener("keydown", (ev) => {
        if (ev.key === "Enter" || ev.key === " ") {
          ev.preventDefault();
          select(n.id, true);
        }
      });
      objectElements.set(n.id, g);
      placer.add({ x: x - r - 1, y: y - r - 1, w: 2 * r + 2, h: 2 * r + 2, owner: n.id });
    }

    // Rooms: a square marker; click (or Enter) to start there.
    for (const room of rooms) {
      const [x, y] = S(state.positions.get(room.id));
      const g = svg("g", { class: "room" + (room.id === startNode ? " start" : ""), "data-node-id": room.id, tabindex: "0", role: "button", "aria-label": `room ${roomName(room)}: start here` }, gRooms);
      svg("rect", { class: "room-mark", x: x - 6, y: y - 6, width: 12, height: 12, rx: 2 }, g);
      svg("title", {}, g).textContent = `${roomName(room)}: click to start here`;
      const choose = () => {
        $("start").value = room.id;
        $("graph-status").textContent = `Start: ${roomName(room)}.`;
      };
      g.addEventListener("click", choose);
      g.addEventListener("keydown", (ev) => {
        if (ev.key === "Enter" || ev.key === " ") {
          ev.preventDefault();
          choose();
        }
      });
      placer.add({ x: x - 7, y: y - 7, w: 14, h: 14, owner: room.id });
    }

    // The route: each leg along its travel path, numbered.
    const legs = [];
    if (plan) {
      let prev = startNode;
      plan.room_order.forEach((visit, i) => {
        const path = Array.isArray(visit.path) && visit.path.length ? visit.path : prev ? [prev, visit.room] : [visit.room];
        const pts = path.map((id) => state.positions.get(id)).filter(Boolean).map(S);
        if (i === 0 && startXY && !startNode) pts.unshift(S(startXY));
        prev = visit.room;
        legs.push({ visit, path, pts });
      });
    }
    legs.forEach(({ visit, path, pts }, i) => {
      const line = svg("polyline", { class: "leg", "data-leg": i + 1, "data-room": visit.room, "data-nodes": JSON.stringify(path), points: pts.map((p) => p.map((v) => v.toFixed(1)).join(",")).join(" ") }, gRoute);
      if (pts.length >= 2) line.setAttribute("marker-end", "url(#arrow)");
    });
    if (startXY) {
      const [x, y] = S(startXY);
      const star = [];
      for (let k = 0; k < 10; k++) {
        const a = -Math.PI / 2 + (k * Math.PI) / 5;
        const rr = k % 2 ? 4.5 : 11;
        star.push(`${(x + rr * Math.cos(a)).toFixed(1)},${(y + rr * Math.sin(a)).toFixed(1)}`);
      }
      svg("polygon", { class: "start-mark", id: "start-mark", points: star.join(" ") }, gMarks);
      placer.add({ x: x - 11, y: y - 11, w: 22, h: 22, owner: "start" });
    }
    // Leg numbers part-way along each leg, where they cover nothing else.
    legs.forEach(({ pts }, i) => {
      const spot = alongFree(pts, placer, `leg${i}`);
      if (!spot) return;
      svg("circle", { class: "leg-num", cx: spot[0], cy: spot[1], r: 8 }, gMarks);
      svg("text", { class: "leg-num-text", x: spot[0], y: spot[1] }, gMarks).textContent = String(i + 1);
    });

    // The route's lines, sampled every 8 px: labels keep off them where they can.
    for (const { pts } of legs) {
      for (let i = 1; i < pts.length; i++) {
        const [x0, y0] = pts[i - 1];
        const [x1, y1] = pts[i];
        const steps = Math.ceil(Math.hypot(x1 - x0, y1 - y0) / 8);
        for (let k = 0; k <= steps; k++) {
          const t = steps ? k / steps : 0;
          placer.add({ x: x0 + (x1 - x0) * t - 2, y: y0 + (y1 - y0) * t - 2, w: 4, h: 4, owner: "route" });
        }
      }
    }
    // Labels, most important first: rooms, start, targets, arrival costs, candidates, others.
    const unit = costUnit();
    const labels = [];
    for (const room of rooms) labels.push({ text: roomName(room), at: room.id, cls: "room-label", r: 7, rings: 4, font: "600 12.5px system-ui, sans-serif" });
    if (startXY) labels.push({ text: "start", xy: S(startXY), owner: "start", cls: "arrival-label", r: 11, rings: 3, font: "11.5px system-ui, sans-serif" });
    if (plan) {
      plan.targets.forEach((t, i) => labels.push({ text: `#${i + 1} ${t.id}`, at: t.id, cls: "target-label", r: 8, rings: 3, font: "600 12px system-ui, sans-serif" }));
      plan.room_order.forEach((v, i) => labels.push({ text: `visit ${i + 1}: ${fmt(v.arrival_cost, 1)} ${unit}`, at: v.room, cls: "arrival-label", r: 7, rings: 4, font: "11.5px system-ui, sans-serif" }));
    }
    for (const n of objects) if (probs.has(n.id) && !ranks.has(n.id)) labels.push({ text: n.id, at: n.id, cls: "minor", r: 6, rings: 1, font: "11px system-ui, sans-serif" });
    for (const n of objects) if (!probs.has(n.id)) labels.push({ text: n.id, at: n.id, cls: "minor", r: 3.5, rings: 1, font: "11px system-ui, sans-serif" });
    const h = 15;
    let hidden = 0;
    labels.forEach((lab, i) => {
      const xy = lab.xy || S(state.positions.get(lab.at));
      const anchor = lab.owner || lab.at;
      const w = textWidth(lab.text, lab.font) + 6;
      const spot = placer.place(xy[0], xy[1], w, h, lab.r, anchor, `label:${i}`, lab.rings);
      if (!spot) {
        hidden++;
        return;
      }
      const b = spot.box;
      if (spot.far) {
        const cx = Math.max(b.x, Math.min(xy[0], b.x + b.w));
        const cy = Math.max(b.y, Math.min(xy[1], b.y + b.h));
        svg("line", { class: "leader", x1: xy[0], y1: xy[1], x2: cx, y2: cy }, gLabels);
      }
      const g = svg("g", { class: "placed", "data-for": anchor }, gLabels);
      svg("rect", { class: "label-bg", x: b.x.toFixed(1), y: b.y.toFixed(1), width: b.w.toFixed(1), height: b.h, rx: 3 }, g);
      svg("text", { class: `label ${lab.cls}`, x: (b.x + 3).toFixed(1), y: (b.y + h - 4).toFixed(1) }, g).textContent = lab.text;
    });
    map.dataset.hiddenLabels = String(hidden);
    select(state.selected, true);
  }

  // A free spot for a leg number, 40% (else 25%, 60%, 75%) of the way along the polyline.
  function alongFree(pts, placer, owner) {
    if (pts.length < 2) return null;
    const seg = [];
    let total = 0;
    for (let i = 1; i < pts.length; i++) {
      const d = Math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]);
      seg.push(d);
      total += d;
    }
    if (total < 24) return null;
    for (const f of [0.4, 0.25, 0.6, 0.75, 0.5]) {
      let left = total * f;
      for (let i = 0; i < seg.length; i++) {
        if (left <= seg[i] || i === seg.length - 1) {
          const t = seg[i] ? Math.min(1, left / seg[i]) : 0;
          const x = pts[i][0] + (pts[i + 1][0] - pts[i][0]) * t;
          const y = pts[i][1] + (pts[i + 1][1] - pts[i][1]) * t;
          const box = { x: x - 9, y: y - 9, w: 18, h: 18, owner };
          if (placer.free(box, owner)) {
            placer.add(box);
            return [x, y];
          }
          break;
        }
        left -= seg[i];
      }
    }
    return null;
  }

  function drawAxes(map, W, H, margin, minX, maxX, minY, maxY, sx, sy) {
    const g = svg("g", { class: "axis" }, map);
    const x0 = margin.left - 18;
    const y0 = H - margin.bottom + 18;
    const stepX = niceStep(maxX - minX || 1, 8);
    const stepY = niceStep(maxY - minY || 1, 6);
    svg("line", { x1: x0, y1: y0, x2: W - margin.right + 18, y2: y0 }, g);
    svg("line", { x1: x0, y1: margin.top - 18, x2: x0, y2: y0 }, g);
    for (let v = Math.ceil(minX / stepX) * stepX; v <= maxX + 1e-9; v += stepX) {
      const x = sx(v);
      svg("line", { x1: x, y1: y0, x2: x, y2: y0 + 4 }, g);
      svg("text", { x, y: y0 + 15, "text-anchor": "middle" }, g).textContent = String(Number(v.toFixed(6)));
    }
    for (let v = Math.ceil(minY / stepY) * stepY; v <= maxY + 1e-9; v += stepY) {
      const y = sy(v);
      svg("line", { x1: x0 - 4, y1: y, x2: x0, y2: y }, g);
      svg("text", { x: x0 - 6, y: y + 4, "text-anchor": "end" }, g).textContent = String(Number(v.toFixed(6)));
    }
    svg("text", { x: W - margin.right + 18, y: y0 - 6, "text-anchor": "end" }, g).textContent = "x (m)";
    svg("text", { x: x0 + 4, y: margin.top - 24, "text-anchor": "start" }, g).textContent = "y (m)";
  }

  function renderLegend(aff) {
    const box = $("legend");
    box.replaceChildren();
    const item = (draw, text) => {
      const span = html("span", { class: "item" });
      const s = svg("svg", { width: draw.w, height: 16, "aria-hidden": "true" }, span);
      draw.f(s);
      span.appendChild(html("span", {}, text));
      box.appendChild(span);
    };
    if (aff) {
      item({ w: 120, f: (s) => {
        const defs = svg("defs", {}, s);
        const grad = svg("linearGradient", { id: "pgrad", x1: 0, x2: 1, y1: 0, y2: 0 }, defs);
        VIRIDIS.forEach((_, i) => svg("stop", { offset: `${(i / (VIRIDIS.length - 1)) * 100}%`, "stop-color": colour(i / (VIRIDIS.length - 1)) }, grad));
        svg("rect", { x: 1, y: 3, width: 118, height: 10, fill: "url(#pgrad)", stroke: "#555", "stroke-width": 0.5 }, s);
      } }, `candidate p(${aff}): 0 → 1`);
      item({ w: 18, f: (s) => svg("circle", { cx: 9, cy: 8, r: 6, fill: colour(0.8), stroke: "#c0392b", "stroke-width": 2 }, s) }, "#k target");
      item({ w: 22, f: (s) => svg("line", { x1: 1, y1: 8, x2: 21, y2: 8, stroke: "#c0392b", "stroke-width": 2.6 }, s) }, "route along travel paths (legs numbered)");
      item({ w: 18, f: (s) => svg("polygon", { points: "9,1 11,6 16,6 12,10 13.5,15 9,12 4.5,15 6,10 2,6 7,6", fill: "#c0392b" }, s) }, "start");
    }
    item({ w: 16, f: (s) => svg("rect", { x: 2, y: 3, width: 10, height: 10, fill: "#fff", stroke: "#34495e", "stroke-width": 1.5 }, s) }, "room (id · label)");
    item({ w: 16, f: (s) => svg("circle", { cx: 8, cy: 8, r: 3.5, fill: "#a3acb5" }, s) }, "other object");
    item({ w: 22, f: (s) => svg("line", { x1: 1, y1: 8, x2: 21, y2: 8, class: "adjacent" }, s) }, "adjacent");
  }

  // ------------------------------------------------------------------ start-up
  async function loadTaxonomy() {
    try {
      const tax = await api("GET", "/taxonomy");
      const list = $("task-phrases");
      list.replaceChildren();
      for (const [cat, c] of Object.entries(tax.categories)) {
        for (const aff of c.affordances) {
          list.appendChild(html("option", { value: `${cat}:${aff}` }));
          for (const p of c.phrases[aff] || []) list.appendChild(html("option", { value: p }));
        }
      }
      return true;
    } catch (err) {
      showMessage(err);
      return false;
    }
  }
  async function loadExamples() {
    try {
      const data = await api("GET", "/viewer/examples");
      const sel = $("example");
      sel.replaceChildren(html("option", { value: "" }, data.examples.length ? "(choose)" : "(none on this server)"));
      for (const e of data.examples) sel.appendChild(html("option", { value: e.name }, `${e.name} (${e.nodes} nodes, ${e.format})`));
      return data.examples;
    } catch (err) {
      showMessage(err);
      return [];
    }
  }
  function keyboardOnMap(ev) {
    if (!["ArrowRight", "ArrowLeft", "ArrowDown", "ArrowUp"].includes(ev.key)) return;
    const items = [...document.querySelectorAll("#map .object.candidate")].sort(
      (a, b) => (Number(a.dataset.rank) || 1e9) - (Number(b.dataset.rank) || 1e9),
    );
    if (!items.length) return;
    ev.preventDefault();
    const at = items.indexOf(document.activeElement);
    const step = ev.key === "ArrowRight" || ev.key === "ArrowDown" ? 1 : -1;
    const next = items[(at + step + items.length) % items.length] || items[0];
    next.focus();
  }
  async function init() {
    const params = new URLSearchParams(location.search);
    const saved = sessionStorage.getItem(TOKEN_KEY);
    if (saved) $("token").value = saved;
    $("token").addEventListener("change", async () => {
      sessionStorage.setItem(TOKEN_KEY, $("token").value.trim());
      showMessage(null);
      const [ok, examples] = await Promise.all([loadTaxonomy(), loadExamples()]);
      if (ok && !state.graphText) await openFirst(params, examples);
    });
    $("controls").addEventListener("submit", (ev) => {
      ev.preventDefault();
      runPlan();
    });
    $("load-example").addEventListener("click", () => loadExample($("example").value));
    $("read-graph").addEventListener("click", () => readGraph($("graph-text").value, "the pasted graph"));
    $("graph-file").addEventListener("change", async () => {
      const f = $("graph-file").files[0];
      if (f) readGraph(await f.text(), f.name);
    });
    $("object-select").addEventListener("change", () => select($("object-select").value || null, true));
    $("map").addEventListener("keydown", keyboardOnMap);
    let resize = 0;
    window.addEventListener("resize", () => {
      clearTimeout(resize);
      resize = setTimeout(() => state.nodes.size && draw(), 150);
    });
    if (params.get("task")) $("task").value = params.get("task");
    if (document.body.dataset.tokenRequired === "true" && !$("token").value.trim()) {
      // Ask first: fetching without it would only be refused.
      showMessage(new ApiError(401, ["This service needs its API token: enter it under “API token”."], null));
      draw();
      return;
    }
    const [, examples] = await Promise.all([loadTaxonomy(), loadExamples()]);
    await openFirst(params, examples);
  }
  // Load the example the URL names (else office_floor, else the first) and, with run=1, plan.
  async function openFirst(params, examples) {
    const names = examples.map((e) => e.name);
    const wanted = params.get("example") || (names.includes("office_floor") ? "office_floor" : names[0] || "");
    if (!wanted) {
      draw();
      return;
    }
    $("example").value = wanted;
    if (await loadExample(wanted)) {
      if (params.get("start") && state.nodes.has(params.get("start"))) $("start").value = params.get("start");
      if (params.get("run") === "1") await runPlan();
    }
  }
  document.addEventListener("DOMContentLoaded", init);
})();
