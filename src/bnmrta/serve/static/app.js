// The bnmrta console page: draws the state the server pushes over the websocket (a snapshot,
// then one delta per frame of the run, ten a second) and sends run-time requests to the REST
// API with the bearer token. No library, no build step: what the package ships is what runs.
//
// Drawing keeps up with 50 robots at ten updates a second by doing only what changed: the map's
// background (grid, obstacles) and the trails are layers drawn once and extended (a new trail
// point adds one segment), the animation frame only composes them and draws the robots and
// tasks, and only while something moves; table rows are built once and their cells updated
// when a delta carries that robot or task; the event log gets only the new events.
"use strict";

const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
  "#7f7f7f", "#bcbd22", "#17becf"];
const TASK_COLORS = {"pending": "#aaa", "released": "#1f77b4", "allocated": "#9467bd",
  "in progress": "#ff7f0e", "completed": "#2ca02c", "cancelled": "#222"};
const LOG_MAX = 400;
const LOG_SHOWN = 200;
const TRAIL_MAX = 4000;          // points kept per robot (cut back to 3000 when exceeded)
const TABLE_EVERY_MS = 250;      // the tables are updated at most four times a second
const GLIDE_MS = 33;             // between two samples, robots glide at about 30 frames a second
const GLIDE_TAU = 0.039;         // s: the glide's time constant (a robot is 90% there in 0.1 s)

const S = {
  mode: "", mission: null, t: 0, over: false, verdict: null, rev: 0,
  robots: new Map(), tasks: new Map(), obstacles: new Map(), processes: [], current: null,
  events: [], dirty: true, tablesAt: 0, shown: new Map(), order: new Map(),
  // what changed since the tables were last updated, and what the map must redraw
  changedRobots: new Set(), changedTasks: new Set(), newEvents: 0, rebuild: true,
  bgStale: true, trailsStale: true, newSegments: [], fresh: true, moving: false, drawnAt: 0,
};
// what the browser harness reads (bench/console.py, tests/serve/test_browser.py)
const stats = window.bnmrtaStats = {
  received: 0, lastSeq: -1, missed: 0, lags: [], renders: [], frames: 0, pending: [],
  longFrames: 0, lastFrame: 0, draws: 0,
};

const $ = (sel) => document.querySelector(sel);
const fmt = (v, d = 2) => (v === null || v === undefined) ? "" : Number(v).toFixed(d);

// ------------------------------------------------------------------ state
function applyRobots(list, replace) {
  for (const r of list) {
    const old = S.robots.get(r.id);
    if (!S.order.has(r.id)) S.order.set(r.id, S.order.size);
    S.changedRobots.add(r.id);
    if (old && !replace) {
      if (old.x !== r.x || old.y !== r.y) {
        S.newSegments.push([old.id, old.trail[old.trail.length - 1], [r.x, r.y]]);
        old.trail.push([r.x, r.y]);
        if (old.trail.length > TRAIL_MAX) {
          old.trail.splice(0, old.trail.length - 3000);
          S.trailsStale = true;            // the layer is redrawn from the points kept
        }
      }
      Object.assign(old, r, {trail: old.trail});
    } else {
      S.robots.set(r.id, Object.assign({}, r, {trail: r.trail || [[r.x, r.y]]}));
      if (!S.shown.has(r.id)) S.shown.set(r.id, {x: r.x, y: r.y});
      S.trailsStale = true;
    }
  }
}

function applyState(d, replace) {
  if (replace) {
    S.robots.clear(); S.tasks.clear(); S.obstacles.clear(); S.processes = []; S.events = [];
    S.rebuild = true; S.bgStale = true; S.trailsStale = true;
  }
  if (d.mission) { S.mission = d.mission; S.bgStale = true; S.trailsStale = true; }
  if (d.mode) S.mode = d.mode;
  S.t = d.t; S.over = d.over; S.verdict = d.verdict; S.rev = d.rev; S.current = d.current;
  applyRobots(d.robots || [], replace);
  for (const t of d.tasks || []) { S.tasks.set(t.id, t); S.changedTasks.add(t.id); }
  for (const o of d.obstacles || []) { S.obstacles.set(o.id, o); S.bgStale = true; }
  if (d.processes && d.processes.length) S.processes.push(...d.processes);
  if (d.events && d.events.length) {
    S.events.push(...d.events);
    S.newEvents += d.events.length;
    if (S.events.length > LOG_MAX) S.events.splice(0, S.events.length - LOG_MAX);
  }
  S.dirty = true;
  S.fresh = true;
}

// ------------------------------------------------------------------ the websocket
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${proto}://${location.host}/ws`);
  ws.onopen = () => setConn("live", "ok");
  ws.onclose = () => { setConn("disconnected", "bad"); if (!S.over) setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    const now = Date.now() / 1000;
    const msg = JSON.parse(ev.data);
    stats.received += 1;
    if (msg.type === "snapshot") {
      stats.lastSeq = msg.seq;
      applyState(msg, true);
      setup();
    } else {
      if (stats.lastSeq >= 0 && msg.seq > stats.lastSeq + 1) {
        stats.missed += msg.seq - stats.lastSeq - 1;
      }
      stats.lastSeq = msg.seq;
      applyState(msg, false);
    }
    stats.lags.push(now - msg.sent_at);
    stats.pending.push(msg.sent_at);
    if (stats.lags.length > 20000) stats.lags.splice(0, 10000);
  };
}

function setConn(text, cls) {
  const c = $("#conn");
  c.textContent = text;
  c.className = `badge ${cls}`;
}

// ------------------------------------------------------------------ drawing the map
function frame(now) {
  stats.frames += 1;
  if (stats.lastFrame && now - stats.lastFrame > 50) stats.longFrames += 1;
  stats.lastFrame = now;
  // new data is drawn at the next frame; a glide alone every GLIDE_MS; nothing when all is still
  if (S.fresh || S.bgStale || S.trailsStale || S.newSegments.length ||
      (S.moving && now - S.drawnAt >= GLIDE_MS)) draw(now);
  if (stats.pending.length) {       // server send -> drawn on the page
    const at = Date.now() / 1000;
    for (const sent of stats.pending) stats.renders.push(at - sent);
    stats.pending = [];
    if (stats.renders.length > 20000) stats.renders.splice(0, 10000);
  }
  if (performance.now() - S.tablesAt > TABLE_EVERY_MS && S.dirty) {
    S.tablesAt = performance.now();
    S.dirty = false;
    tables();
  }
  requestAnimationFrame(frame);
}

// the map's scale and the two layers under the robots: background (grid lines, obstacles) and
// trails, each an offscreen canvas of the map's size
const layers = {bg: null, trails: null, w: 0, h: 0};

function scale(cv) {
  const [[x0, y0], [x1, y1]] = S.mission.bounds;
  const k = Math.min(cv.width / (x1 - x0), cv.height / (y1 - y0));
  return {k, X: (x) => (x - x0) * k, Y: (y) => cv.height - (y - y0) * k, x0, y0, x1, y1};
}

function layer(cv) {
  const c = document.createElement("canvas");
  c.width = cv.width; c.height = cv.height;
  return c;
}

function drawBackground(cv, m) {
  if (!layers.bg || layers.w !== cv.width || layers.h !== cv.height) {
    layers.bg = layer(cv); layers.trails = layer(cv);
    layers.w = cv.width; layers.h = cv.height;
    S.trailsStale = true;
  }
  const g = layers.bg.getContext("2d");
  const {k, X, Y, x0, y0, x1, y1} = m;
  g.clearRect(0, 0, cv.width, cv.height);
  g.strokeStyle = "#eee";
  g.lineWidth = 1;
  const step = Math.max(1, Math.pow(10, Math.floor(Math.log10((x1 - x0) / 5))));
  for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) line(g, X(x), 0, X(x), cv.height);
  for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) line(g, 0, Y(y), cv.width, Y(y));
  for (const o of S.obstacles.values()) {
    if (!o.active) continue;
    const [[a, b], [c, d]] = o.box;
    const r = [X(a), Y(d), (c - a) * k, (d - b) * k];
    if (o.source === "sensed") {
      g.fillStyle = "rgba(255,140,0,0.55)"; g.fillRect(...r);
    } else if (o.known) {
      g.fillStyle = "#777"; g.fillRect(...r);
    } else {
      g.strokeStyle = "#d62728"; g.setLineDash([4, 3]); g.lineWidth = 1.5;
      g.strokeRect(...r); g.setLineDash([]);
    }
  }
  S.bgStale = false;
}

function drawTrails(m) {
  const g = layers.trails.getContext("2d");
  const {X, Y} = m;
  g.lineWidth = 1.5;
  if (S.trailsStale) {                 // every trail from its points
    g.clearRect(0, 0, layers.w, layers.h);
    for (const r of S.robots.values()) {
      g.strokeStyle = COLORS[S.order.get(r.id) % COLORS.length];
      g.beginPath();
      r.trail.forEach(([x, y], i) => (i ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y))));
      g.stroke();
    }
    S.trailsStale = false;
  } else {                             // only the segments added since the last frame
    for (const [id, a, b] of S.newSegments) {
      if (!a) continue;
      g.strokeStyle = COLORS[S.order.get(id) % COLORS.length];
      line(g, X(a[0]), Y(a[1]), X(b[0]), Y(b[1]));
    }
  }
  S.newSegments = [];
}

function draw(now) {
  const cv = $("#map");
  const g = cv.getContext("2d");
  if (!S.mission) { g.clearRect(0, 0, cv.width, cv.height); return; }
  stats.draws += 1;
  const m = scale(cv);
  const {X, Y} = m;
  if (S.bgStale || !layers.bg || layers.w !== cv.width || layers.h !== cv.height) {
    drawBackground(cv, m);
  }
  drawTrails(m);
  g.clearRect(0, 0, cv.width, cv.height);
  g.drawImage(layers.bg, 0, 0);
  g.font = "11px sans-serif";
  for (const t of S.tasks.values()) {
    g.fillStyle = TASK_COLORS[t.status] || "#aaa";
    star(g, X(t.target[0]), Y(t.target[1]), 7);
    g.fillStyle = "#333";
    g.fillText(t.id, X(t.target[0]) + 7, Y(t.target[1]) - 6);
    if (t.deliver_to && t.status !== "pending") {
      g.strokeStyle = "#999"; g.lineWidth = 1; g.setLineDash([3, 3]);
      line(g, X(t.target[0]), Y(t.target[1]), X(t.deliver_to[0]), Y(t.deliver_to[1]));
      g.setLineDash([]);
    }
  }
  g.drawImage(layers.trails, 0, 0);
  let moving = false;
  const dt = S.drawnAt ? Math.min(0.2, (now - S.drawnAt) / 1000) : 0.2;
  const glide = 1 - Math.exp(-dt / GLIDE_TAU);    // glide between the server's samples
  S.drawnAt = now;
  g.font = "bold 11px sans-serif";
  for (const r of S.robots.values()) {
    const c = COLORS[S.order.get(r.id) % COLORS.length];
    const shown = S.shown.get(r.id) || {x: r.x, y: r.y};
    shown.x += (r.x - shown.x) * glide;
    shown.y += (r.y - shown.y) * glide;
    if (Math.abs(r.x - shown.x) + Math.abs(r.y - shown.y) > 0.2 / m.k) moving = true;
    else { shown.x = r.x; shown.y = r.y; }
    S.shown.set(r.id, shown);
    const px = X(shown.x), py = Y(shown.y);
    g.fillStyle = r.status === "failed" || r.status === "crashed" ? "#fff" : c;
    g.strokeStyle = c; g.lineWidth = 2;
    g.beginPath(); g.arc(px, py, 6, 0, 2 * Math.PI); g.fill(); g.stroke();
    if (r.status === "failed" || r.status === "crashed") {
      line(g, px - 5, py - 5, px + 5, py + 5); line(g, px - 5, py + 5, px + 5, py - 5);
    }
    g.fillStyle = "#111";
    g.fillText(r.id, px + 8, py + 4);
  }
  S.moving = moving;     // nothing glides any more: the next frames draw nothing
  S.fresh = false;
}

function line(g, a, b, c, d) { g.beginPath(); g.moveTo(a, b); g.lineTo(c, d); g.stroke(); }

function star(g, x, y, r) {
  g.beginPath();
  for (let i = 0; i < 10; i++) {
    const a = -Math.PI / 2 + i * Math.PI / 5, q = i % 2 ? r * 0.45 : r;
    g.lineTo(x + q * Math.cos(a), y + q * Math.sin(a));
  }
  g.closePath(); g.fill();
}

// ------------------------------------------------------------------ tables and lists
// one row per robot and per task, built once; a cell is written only when its text changed
const rows = {robots: new Map(), tasks: new Map()};

function cells(tr, names) {
  const out = {};
  for (const n of names) {
    const td = document.createElement("td");
    if (n.cls) td.className = n.cls;
    tr.appendChild(td);
    out[n.key] = td;
  }
  return out;
}

function setText(td, text) {
  if (td.textContent !== text) td.textContent = text;
}

function robotRow(r) {
  let row = rows.robots.get(r.id);
  if (!row) {
    const tr = document.createElement("tr");
    tr.dataset.id = r.id;
    row = {tr, c: cells(tr, [{key: "id"}, {key: "pos", cls: "pos num"},
      {key: "battery", cls: "num"}, {key: "status", cls: "status"}, {key: "task", cls: "task"}])};
    rows.robots.set(r.id, row);
    $("#robots tbody").appendChild(tr);
  }
  const cls = r.status.replace(/ /g, "-");
  if (row.tr.className !== cls) row.tr.className = cls;
  setText(row.c.id, r.id);
  setText(row.c.pos, `${fmt(r.x)}, ${fmt(r.y)}`);
  setText(row.c.battery, fmt(r.battery, 3));
  setText(row.c.status, r.status);
  setText(row.c.task, r.task || "");
}

function taskRow(t) {
  let row = rows.tasks.get(t.id);
  if (!row) {
    const tr = document.createElement("tr");
    tr.dataset.id = t.id;
    row = {tr, c: cells(tr, [{key: "id"}, {key: "status"}, {key: "holders", cls: "holders"},
      {key: "priority", cls: "priority"}, {key: "skills"}])};
    rows.tasks.set(t.id, row);
    $("#tasks tbody").appendChild(tr);
  }
  const cls = `status status-${t.status.replace(/ /g, "-")}`;
  if (row.c.status.className !== cls) row.c.status.className = cls;
  setText(row.c.id, t.id);
  setText(row.c.status, t.status);
  setText(row.c.holders, t.holders.join(" "));
  setText(row.c.priority, t.priority);
  setText(row.c.skills, t.skills.join(", "));
}

function tables() {
  setText($("#clock"), fmt(S.t));
  setText($("#verdict"), S.over ? `over: ${S.verdict || ""}` : "");
  if (S.rebuild) {                  // a new snapshot: every row again
    $("#robots tbody").innerHTML = ""; rows.robots.clear();
    $("#tasks tbody").innerHTML = ""; rows.tasks.clear();
    $("#log").innerHTML = "";
    S.changedRobots = new Set(S.robots.keys());
    S.changedTasks = new Set(S.tasks.keys());
    S.newEvents = S.events.length;
  }
  for (const id of S.changedRobots) { const r = S.robots.get(id); if (r) robotRow(r); }
  for (const id of S.changedTasks) { const t = S.tasks.get(id); if (t) taskRow(t); }
  options($("#task-request select[name=task]"), [...S.tasks.keys()]);
  options($("#robot-request select[name=robot]"), [...S.robots.keys()]);
  S.changedRobots.clear(); S.changedTasks.clear();
  const cur = S.current;
  setText($("#current"), cur ? `process ${cur.process} announced at ${fmt(cur.t)} s ` +
    `by ${cur.auctioneer}: ${cur.tasks.join(", ")} (${cur.reasons.join("; ")})` : "");
  const sel = $("#process");
  const had = sel.options.length, follow = sel.selectedIndex === had - 1 || had === 0;
  if (S.processes.length < had) sel.innerHTML = "";
  const from = sel.options.length;
  for (let i = from; i < S.processes.length; i++) {
    const p = S.processes[i];
    sel.add(new Option(`${i + 1}. ${p.process} at ${fmt(p.t)} s (${p.reasons.join("; ")})`, i));
  }
  if (follow && S.processes.length) sel.selectedIndex = S.processes.length - 1;
  if (sel.options.length !== had || (follow && S.rebuild)) rates();
  log();
  S.rebuild = false;
}

function log() {                    // the newest first; only the new events are added
  const ol = $("#log");
  const fresh = S.events.slice(-Math.min(S.newEvents, LOG_SHOWN));
  S.newEvents = 0;
  if (!fresh.length) return;
  const frag = document.createDocumentFragment();
  for (let i = fresh.length - 1; i >= 0; i--) {
    const e = fresh[i];
    const li = document.createElement("li");
    li.textContent = `${fmt(e.t)} ${e.kind} ${e.robot || ""} ${e.task || ""}`;
    frag.appendChild(li);
  }
  ol.insertBefore(frag, ol.firstChild);
  while (ol.childElementCount > LOG_SHOWN) ol.lastElementChild.remove();
}

function options(sel, values) {
  const cur = sel.value;
  if ([...sel.options].map((o) => o.value).join() === values.join()) return;
  sel.innerHTML = values.map((v) => `<option>${v}</option>`).join("");
  if (values.includes(cur)) sel.value = cur;
}

function rates() {
  const p = S.processes[$("#process").value];
  if (!p) { $("#rates").innerHTML = ""; return; }
  const held = {};
  for (const [t, rs] of Object.entries(p.assignments)) for (const r of rs) held[r] = t;
  let h = `<table><tr><th>robot</th>${p.tasks.map((t) => `<th>${t}</th>`).join("")}` +
    "<th>takes</th></tr>";
  p.robots.forEach((r, i) => {
    h += `<tr><td>${r}</td>` + p.tasks.map((t, j) =>
      `<td class="num${held[r] === t ? " held" : ""}">${fmt(p.rates[i][j], 4)}</td>`).join("") +
      `<td>${held[r] || "-"}</td></tr>`;
  });
  $("#rates").innerHTML = h + "</table>" +
    (p.missing.length ? `<p>missing bids: ${p.missing.join(", ")}</p>` : "");
}

// ------------------------------------------------------------------ requests
async function request(method, path, body) {
  const ans = $("#answer");
  const token = $("#token").value.trim();
  sessionStorage.setItem("bnmrta-token", token);
  const headers = {"Content-Type": "application/json"};
  if (token) headers.Authorization = `Bearer ${token}`;
  try {
    const res = await fetch(path, {method, headers,
      body: body === undefined ? undefined : JSON.stringify(body)});
    const doc = await res.json().catch(() => ({}));
    ans.className = res.ok ? "ok" : "bad";
    ans.textContent = res.ok ? `sent: ${method} ${path}` : `${res.status}: ${doc.detail || ""}`;
  } catch (e) {
    ans.className = "bad";
    ans.textContent = String(e);
  }
}

function numberOr(v, dflt) { return v === "" || v === undefined ? dflt : Number(v); }

function setup() {
  if (S.setupDone) return;
  S.setupDone = true;
  $("#title").textContent = S.mission ? S.mission.name : "bnmrta console";
  document.title = `bnmrta: ${$("#title").textContent}`;
  $("#mode").textContent = S.mode;
  if (S.mode === "replay") replaySetup();
}

$("#add-task").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  const task = {id: f.get("id").trim(), priority: f.get("priority"),
    skills: f.get("skills").split(",").map((s) => s.trim()).filter(Boolean),
    target: [numberOr(f.get("x"), NaN), numberOr(f.get("y"), NaN)]};
  const robots = f.get("robots").trim();
  if (robots) task.robots = /^\d+$/.test(robots) ? Number(robots) : robots;
  const wt = f.get("work_time").trim();
  if (wt) task.work_time = Number(wt);
  request("POST", "/api/tasks", task);
});

$("#task-request").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  const tid = encodeURIComponent(f.get("task"));
  if (ev.submitter.value === "cancel") request("POST", `/api/tasks/${tid}/cancel`);
  else request("PUT", `/api/tasks/${tid}/priority`, {priority: f.get("priority")});
});

$("#robot-request").addEventListener("submit", (ev) => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  request("POST", `/api/robots/${encodeURIComponent(f.get("robot"))}/${ev.submitter.value}`);
});

$("#process").addEventListener("change", rates);

// ------------------------------------------------------------------ replay of a report
let playing = null;

async function seek(t) {
  const res = await fetch(`/api/state?t=${t}`);
  const d = await res.json();
  applyState(d, true);
  for (const r of S.robots.values()) S.shown.set(r.id, {x: r.x, y: r.y});
}

function replaySetup() {
  $("#replay").hidden = false;
  $("#requests").hidden = true;
  const sl = $("#slider");
  sl.max = S.mission.end_time || S.t;
  sl.value = S.t;
  sl.addEventListener("input", () => seek(Number(sl.value)));
  $("#play").addEventListener("click", () => {
    if (playing) { clearInterval(playing); playing = null; $("#play").textContent = "play"; return; }
    $("#play").textContent = "pause";
    if (Number(sl.value) >= Number(sl.max)) sl.value = 0;
    playing = setInterval(() => {
      const next = Math.min(Number(sl.max), Number(sl.value) + 0.1 * Number($("#rate").value));
      sl.value = next;
      seek(next);
      if (next >= Number(sl.max)) $("#play").click();
    }, 100);
  });
}

// ------------------------------------------------------------------ start
(function start() {
  const m = /token=([^&]+)/.exec(location.hash);
  $("#token").value = m ? decodeURIComponent(m[1]) : (sessionStorage.getItem("bnmrta-token") || "");
  if (m) history.replaceState(null, "", location.pathname);
  fetch("/api/state").then((r) => r.json()).then((d) => {
    if (d.mode === "replay") {
      applyState(d, true);
      setup();
      setConn("replay", "ok");
      seek(0);
    } else {
      connect();
    }
  });
  requestAnimationFrame(frame);
})();
