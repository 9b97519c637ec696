// The bnmrta console page: draws the state the server pushes over the websocket (a snapshot,
// then coalesced deltas at most ten times a second) and sends run-time requests to the REST
// API with the bearer token. No library, no build step: what the package ships is what runs.
"use strict";

const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
  "#7f7f7f", "#bcbd22", "#17becf"];
const TASK_COLORS = {"pending": "#aaa", "released": "#1f77b4", "allocated": "#9467bd",
  "in progress": "#ff7f0e", "completed": "#2ca02c", "cancelled": "#222"};
const LOG_MAX = 400;
const TABLE_EVERY_MS = 250;      // the tables are redrawn at most four times a second

const S = {
  mode: "", mission: null, t: 0, over: false, verdict: null, rev: 0,
  robots: new Map(), tasks: new Map(), obstacles: new Map(), processes: [], current: null,
  events: [], dirty: true, tablesAt: 0, shown: new Map(), order: new Map(),
};
// what the browser harness reads (bench/console.py, tests/serve/test_browser.py)
const stats = window.bnmrtaStats = {
  received: 0, lastSeq: -1, missed: 0, lags: [], renders: [], frames: 0, pending: [],
  longFrames: 0, lastFrame: 0,
};

const $ = (sel) => document.querySelector(sel);
const fmt = (v, d = 2) => (v === null || v === undefined) ? "" : Number(v).toFixed(d);

// ------------------------------------------------------------------ state
function applyRobots(list, replace) {
  for (const r of list) {
    const old = S.robots.get(r.id);
    if (!S.order.has(r.id)) S.order.set(r.id, S.order.size);
    if (old && !replace) {
      if (old.x !== r.x || old.y !== r.y) {
        old.trail.push([r.x, r.y]);
        if (old.trail.length > 4000) old.trail.splice(0, old.trail.length - 4000);
      }
      Object.assign(old, r, {trail: old.trail});
    } else {
      S.robots.set(r.id, Object.assign({}, r, {trail: r.trail || [[r.x, r.y]]}));
      if (!S.shown.has(r.id)) S.shown.set(r.id, {x: r.x, y: r.y});
    }
  }
}

function applyState(d, replace) {
  if (replace) {
    S.robots.clear(); S.tasks.clear(); S.obstacles.clear(); S.processes = []; S.events = [];
  }
  if (d.mission) S.mission = d.mission;
  if (d.mode) S.mode = d.mode;
  S.t = d.t; S.over = d.over; S.verdict = d.verdict; S.rev = d.rev; S.current = d.current;
  applyRobots(d.robots || [], replace);
  for (const t of d.tasks || []) S.tasks.set(t.id, t);
  for (const o of d.obstacles || []) S.obstacles.set(o.id, o);
  if (d.processes && d.processes.length) S.processes.push(...d.processes);
  if (d.events && d.events.length) {
    S.events.push(...d.events);
    if (S.events.length > LOG_MAX) S.events.splice(0, S.events.length - LOG_MAX);
  }
  S.dirty = true;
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
  draw();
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

function draw() {
  const cv = $("#map");
  const g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  if (!S.mission) return;
  const [[x0, y0], [x1, y1]] = S.mission.bounds;
  const k = Math.min(cv.width / (x1 - x0), cv.height / (y1 - y0));
  const X = (x) => (x - x0) * k;
  const Y = (y) => cv.height - (y - y0) * k;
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
  for (const t of S.tasks.values()) {
    g.fillStyle = TASK_COLORS[t.status] || "#aaa";
    star(g, X(t.target[0]), Y(t.target[1]), 7);
    g.fillStyle = "#333";
    g.font = "11px sans-serif";
    g.fillText(t.id, X(t.target[0]) + 7, Y(t.target[1]) - 6);
    if (t.deliver_to && t.status !== "pending") {
      g.strokeStyle = "#999"; g.setLineDash([3, 3]);
      line(g, X(t.target[0]), Y(t.target[1]), X(t.deliver_to[0]), Y(t.deliver_to[1]));
      g.setLineDash([]);
    }
  }
  for (const r of S.robots.values()) {
    const c = COLORS[S.order.get(r.id) % COLORS.length];
    g.strokeStyle = c; g.lineWidth = 1.5;
    g.beginPath();
    r.trail.forEach(([x, y], i) => (i ? g.lineTo(X(x), Y(y)) : g.moveTo(X(x), Y(y))));
    g.stroke();
  }
  for (const r of S.robots.values()) {
    const c = COLORS[S.order.get(r.id) % COLORS.length];
    const shown = S.shown.get(r.id) || {x: r.x, y: r.y};
    shown.x += (r.x - shown.x) * 0.35;          // glide between the server's samples
    shown.y += (r.y - shown.y) * 0.35;
    S.shown.set(r.id, shown);
    const px = X(shown.x), py = Y(shown.y);
    g.fillStyle = r.status === "failed" || r.status === "crashed" ? "#fff" : c;
    g.strokeStyle = c; g.lineWidth = 2;
    g.beginPath(); g.arc(px, py, 6, 0, 2 * Math.PI); g.fill(); g.stroke();
    if (r.status === "failed" || r.status === "crashed") {
      line(g, px - 5, py - 5, px + 5, py + 5); line(g, px - 5, py + 5, px + 5, py - 5);
    }
    g.fillStyle = "#111"; g.font = "bold 11px sans-serif";
    g.fillText(r.id, px + 8, py + 4);
  }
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
function tables() {
  $("#clock").textContent = fmt(S.t);
  $("#verdict").textContent = S.over ? `over: ${S.verdict || ""}` : "";
  const rows = [];
  for (const r of S.robots.values()) {
    rows.push(`<tr data-id="${r.id}" class="${r.status.replace(/ /g, "-")}"><td>${r.id}</td>` +
      `<td class="pos num">${fmt(r.x)}, ${fmt(r.y)}</td><td class="num">${fmt(r.battery, 3)}</td>` +
      `<td class="status">${r.status}</td><td class="task">${r.task || ""}</td></tr>`);
  }
  $("#robots tbody").innerHTML = rows.join("");
  const trs = [];
  for (const t of S.tasks.values()) {
    trs.push(`<tr data-id="${t.id}"><td>${t.id}</td>` +
      `<td class="status status-${t.status.replace(/ /g, "-")}">${t.status}</td>` +
      `<td class="holders">${t.holders.join(" ")}</td><td class="priority">${t.priority}</td>` +
      `<td>${t.skills.join(", ")}</td></tr>`);
  }
  $("#tasks tbody").innerHTML = trs.join("");
  options($("#task-request select[name=task]"), [...S.tasks.keys()]);
  options($("#robot-request select[name=robot]"), [...S.robots.keys()]);
  const cur = S.current;
  $("#current").textContent = cur ? `process ${cur.process} announced at ${fmt(cur.t)} s ` +
    `by ${cur.auctioneer}: ${cur.tasks.join(", ")} (${cur.reasons.join("; ")})` : "";
  const sel = $("#process");
  const had = sel.options.length, follow = sel.selectedIndex === had - 1 || had === 0;
  for (let i = had; i < S.processes.length; i++) {
    const p = S.processes[i];
    sel.add(new Option(`${i + 1}. ${p.process} at ${fmt(p.t)} s (${p.reasons.join("; ")})`, i));
  }
  if (S.processes.length < had) { sel.innerHTML = ""; tables(); return; }
  if (follow && S.processes.length) sel.selectedIndex = S.processes.length - 1;
  if (sel.options.length !== had || follow) rates();
  $("#log").innerHTML = S.events.slice().reverse().slice(0, 200).map((e) =>
    `<li>${fmt(e.t)} ${e.kind} ${e.robot || ""} ${e.task || ""}</li>`).join("");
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
