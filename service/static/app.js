// corridor-planner operator page: a client of the public REST API (the same calls as curl or
// the CLI), drawing with plotly. Every request sends "Authorization: Bearer <token>" once the
// token is entered: writes always need it, reads too unless the server opens them
// (CORRIDOR_PUBLIC_READS=1). A server that wants it for reads puts the page in the
// "token needed" state (body[data-token="needed"]) until a token it accepts is entered.
"use strict";

const $ = (id) => document.getElementById(id);
const state = {
  maps: {}, mapId: null, voxels: null, points: [],   // points: [{kind, xyz}]
  plan: null, planSource: null, reference: null,
  flight: null, flightTimer: null, seriesBusy: false, flown: null, flownErr: null,
};

// ---------------------------------------------------------------------------------- API
function token() { return $("token").value.trim(); }

function authHeaders() { return token() ? { Authorization: "Bearer " + token() } : {}; }

async function api(method, path, body, opts = {}) {
  const headers = authHeaders();
  if (method !== "GET" && !token()) {
    throw new Error("enter the API token first (corridor serve printed it; or CORRIDOR_API_TOKEN)");
  }
  let payload = body;
  if (body !== undefined && !(body instanceof FormData)) {
    headers["Content-Type"] = "application/json";
    payload = JSON.stringify(body);
  }
  const r = await fetch(path, { method, headers, body: payload });
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (e) { data = text; }
  if (!r.ok) {
    const err = new Error(`${method} ${path}: HTTP ${r.status} ${describe(data)}`);
    err.status = r.status;
    throw err;
  }
  return data;
}

// Server-Sent Events with the token: EventSource cannot send headers, so the stream is read
// with fetch. onEvent(name, data) per event; onEnd() once when the stream ends or fails.
function openEvents(path, onEvent, onEnd) {
  const ctl = new AbortController();
  let closed = false;
  const finish = () => { if (!closed) { closed = true; onEnd(); } };
  (async () => {
    try {
      const r = await fetch(path, { headers: { ...authHeaders(), Accept: "text/event-stream" }, signal: ctl.signal });
      if (!r.ok || !r.body) throw new Error(`HTTP ${r.status}`);
      const reader = r.body.getReader(), dec = new TextDecoder();
      let buf = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf += dec.decode(value, { stream: true }).replace(/\r\n/g, "\n");
        let cut;
        while ((cut = buf.indexOf("\n\n")) >= 0) {
          const block = buf.slice(0, cut); buf = buf.slice(cut + 2);
          let name = "message"; const data = [];
          for (const line of block.split("\n")) {
            if (line.startsWith("event:")) name = line.slice(6).trim();
            else if (line.startsWith("data:")) data.push(line.slice(5).replace(/^ /, ""));
          }
          if (data.length && !closed) onEvent(name, data.join("\n"));
        }
      }
    } catch (e) { /* aborted or dropped: the plan is read once more in onEnd */ }
    finish();
  })();
  return { close() { closed = true; ctl.abort(); } };
}

// A download link whose file needs the token: fetched with it and saved from a blob (a plain
// link cannot send the header). The href stays the API path (what curl would fetch).
async function download(ev) {
  ev.preventDefault();
  const a = ev.currentTarget;
  const r = await fetch(a.getAttribute("href"), { headers: authHeaders() });
  if (!r.ok) throw new Error(`GET ${a.getAttribute("href")}: HTTP ${r.status} ${describe(await r.text())}`);
  const url = URL.createObjectURL(await r.blob());
  const tmp = document.createElement("a");
  tmp.href = url; tmp.download = a.dataset.filename || a.getAttribute("download") || "download";
  document.body.appendChild(tmp); tmp.click(); tmp.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

function describe(data) {
  if (data == null) return "";
  if (typeof data === "string") return data.slice(0, 300);
  const d = data.detail !== undefined ? data.detail : (data.title || data);
  if (Array.isArray(d)) return d.map((e) => `${(e.loc || []).join(".")}: ${e.msg}`).join("; ");
  return typeof d === "string" ? d : JSON.stringify(d);
}

function showMessage(text, kind = "error") {
  const m = $("message");
  m.textContent = text;
  m.className = kind === "error" ? "" : "info";
  m.hidden = !text;
}

function guard(fn) {
  return async (...a) => {
    try { await fn(...a); } catch (e) { showMessage(e.message); }
  };
}

const fmt = (v, d = 2) => (v === null || v === undefined || Number.isNaN(v)) ? "-" :
  (typeof v === "number" ? v.toFixed(d) : String(v));

function kvTable(el, rows) {
  el.innerHTML = rows.map(([k, v, cls]) =>
    `<tr><td>${k}</td><td${cls ? ` class="${cls}"` : ""}>${v}</td></tr>`).join("");
}

// ---------------------------------------------------------------------------------- 3D view
const layout3d = () => ({
  margin: { l: 0, r: 0, t: 30, b: 0 }, title: { text: "map, mission and path (map frame, m)", font: { size: 13 } },
  legend: { x: 0, y: 1 }, uirevision: state.mapId,
  scene: { aspectmode: "manual", aspectratio: aspect(), xaxis: { title: "x east" }, yaxis: { title: "y north" },
           zaxis: { title: "z up" }, camera: { eye: { x: -0.6, y: -1.6, z: 1.0 } } },
});

function aspect() {
  const b = state.maps[state.mapId] ? state.maps[state.mapId].bounds : [[0, 0, 0], [1, 1, 1]];
  const ext = [0, 1, 2].map((i) => Math.max(b[1][i] - b[0][i], 1e-3));
  const mx = Math.max(...ext);
  // true proportions, but no axis thinner than a fifth of the longest (a 120 m tunnel is 3.5 m wide)
  const r = ext.map((e) => Math.max(e / mx, 0.2) * 2.2);
  return { x: r[0], y: r[1], z: r[2] };
}

function traces3d() {
  const out = [];
  if (state.voxels && state.voxels.centres.length) {
    const c = state.voxels.centres;
    out.push({ type: "scatter3d", mode: "markers", name: `occupied voxels (${c.length} of ${state.voxels.total_occupied})`,
      x: c.map((p) => p[0]), y: c.map((p) => p[1]), z: c.map((p) => p[2]), hoverinfo: "skip",
      marker: { size: 1.6, color: c.map((p) => p[2]), colorscale: "Greys", opacity: 0.35 } });
  }
  if (state.reference) {
    const pts = state.reference.legs.flatMap((l) => l.path);
    out.push(line3d(pts, "grid reference path", "#8e24aa", 3, "dash"));
  }
  if (state.plan && state.plan.result) {
    out.push(line3d(state.plan.result.waypoints, "planned path", "#1f6feb", 5));
  }
  if (state.flownErr && state.flownErr.window.length) {
    // the report's samples, coloured by their cross-track error (cm): centimetres show as colour
    // where the 3-D view cannot separate the two lines
    const w = state.flownErr.window, cm = state.flownErr.xte.map((e) => 100 * e);
    out.push({ type: "scatter3d", mode: "lines", name: "flown track", x: w.map((p) => p[0]), y: w.map((p) => p[1]),
      z: w.map((p) => p[2]), text: cm.map((c) => `cross-track ${c.toFixed(1)} cm`), hoverinfo: "text",
      line: { width: 6, color: cm, colorscale: "Viridis", cmin: 0, cmax: Math.max(...cm, 0.5), showscale: true,
        colorbar: { title: { text: "cross-track<br>error (cm)" }, len: 0.6, thickness: 14 } } });
  } else if (state.flown && state.flown.length) {
    out.push(line3d(state.flown, "flown track", "#e65100", 4));
  }
  const colour = { start: "#2e7d32", inspection: "#f9a825", end: "#c62828" };
  for (const kind of ["start", "inspection", "end"]) {
    const ps = state.points.filter((p) => p.kind === kind);
    if (!ps.length) continue;
    out.push({ type: "scatter3d", mode: "markers+text", name: kind === "inspection" ? "inspection points" : kind,
      x: ps.map((p) => p.xyz[0]), y: ps.map((p) => p.xyz[1]), z: ps.map((p) => p.xyz[2]),
      text: ps.map((p) => p.label), textposition: "top center",
      marker: { size: 5, color: colour[kind], symbol: kind === "inspection" ? "diamond" : "circle" } });
  }
  return out;
}

function line3d(pts, name, color, width, dash) {
  return { type: "scatter3d", mode: "lines", name, x: pts.map((p) => p[0]), y: pts.map((p) => p[1]),
    z: pts.map((p) => p[2]), line: { color, width, dash: dash || "solid" } };
}

function draw3d() { Plotly.react("scene3d", traces3d(), layout3d(), { responsive: true, displaylogo: false }); }

// ---------------------------------------------------------------------------------- maps and points
async function loadMaps(select) {
  const data = await api("GET", "/maps");
  state.maps = Object.fromEntries(data.maps.map((m) => [m.id, m]));
  const sel = $("map-select");
  sel.innerHTML = data.maps.map((m) => `<option value="${m.id}">${m.id}${m.name !== m.id ? " - " + m.name : ""} (${m.kind})</option>`).join("");
  const want = select || state.mapId || (data.maps[0] && data.maps[0].id);
  if (want) { sel.value = want; await selectMap(want); }
}

async function selectMap(id) {
  state.mapId = id;
  const m = state.maps[id];
  $("map-info").textContent = `${m.shape.join(" x ")} voxels at ${m.resolution} m, ${m.occupied_cells.toLocaleString()} occupied; ` +
    `bounds ${m.bounds[0].map((v) => v.toFixed(1)).join(", ")} to ${m.bounds[1].map((v) => v.toFixed(1)).join(", ")} m`;
  resetPoints();
  state.voxels = await api("GET", `/maps/${encodeURIComponent(id)}/voxels?max_points=8000`);
  draw3d();
}

function resetPoints() {
  const m = state.maps[state.mapId];
  const sc = m && m.scene;
  if (sc) {
    state.points = [{ kind: "start", xyz: sc.start }, ...sc.inspection_points.map((p) => ({ kind: "inspection", xyz: p })),
      { kind: "end", xyz: sc.end }];
  } else {
    const b = m.bounds, mid = [0, 1, 2].map((i) => (b[0][i] + b[1][i]) / 2);
    state.points = [{ kind: "start", xyz: [b[0][0] + 1, mid[1], mid[2]] }, { kind: "end", xyz: [b[1][0] - 1, mid[1], mid[2]] }];
  }
  state.points = state.points.map((p) => ({ ...p, xyz: [...p.xyz] }));
  renderPoints();
}

function renderPoints() {
  let k = 0;
  for (const p of state.points) p.label = p.kind === "inspection" ? `P${++k}` : p.kind;
  const tb = $("points-table").querySelector("tbody");
  tb.innerHTML = state.points.map((p, i) => `<tr data-i="${i}"><td>${p.label}</td>` +
    p.xyz.map((v, j) => `<td><input type="number" step="0.1" data-i="${i}" data-j="${j}" value="${(+v).toFixed(2)}"></td>`).join("") +
    `<td>${p.kind === "inspection" ? `<button type="button" data-del="${i}" title="remove">x</button>` : ""}</td></tr>`).join("");
  tb.querySelectorAll("input").forEach((inp) => inp.addEventListener("change", () => {
    const v = parseFloat(inp.value);
    if (Number.isFinite(v)) { state.points[+inp.dataset.i].xyz[+inp.dataset.j] = v; draw3d(); }
  }));
  tb.querySelectorAll("button[data-del]").forEach((b) => b.addEventListener("click", () => {
    state.points.splice(+b.dataset.del, 1); renderPoints(); draw3d();
  }));
}

function addPoint() {
  const endIdx = state.points.findIndex((p) => p.kind === "end");
  const a = state.points[endIdx - 1].xyz, b = state.points[endIdx].xyz;
  state.points.splice(endIdx, 0, { kind: "inspection", xyz: a.map((v, i) => (v + b[i]) / 2) });
  renderPoints(); draw3d();
}

async function upload() {
  const f = $("upload-file").files[0];
  if (!f) throw new Error("choose a point-cloud file (PLY, PCD, XYZ, PTS or NPY) first");
  const fd = new FormData();
  fd.append("file", f);
  fd.append("resolution", $("upload-res").value);
  showMessage(`uploading ${f.name} ...`, "info");
  const m = await api("POST", "/maps", fd);
  showMessage(`map ${m.id} created: ${m.occupied_cells.toLocaleString()} occupied voxels`, "info");
  await loadMaps(m.id);
}

// ---------------------------------------------------------------------------------- planning
function planRequest() {
  const num = (id) => parseInt($(id).value, 10);
  const m = state.maps[state.mapId];
  const req = { map_id: state.mapId, algorithm: $("algorithm").value, population: num("population"),
    iterations: num("iterations"), waypoints: num("waypoints"), seed: num("seed"),
    start: state.points[0].xyz, end: state.points[state.points.length - 1].xyz,
    inspection_points: state.points.filter((p) => p.kind === "inspection").map((p) => p.xyz) };
  if (!m) throw new Error("choose a map first");
  return req;
}

let convergence = { x: [], y: [] };

function drawConvergence(final) {
  const traces = [{ x: convergence.x, y: convergence.y, mode: "lines+markers", name: "live best cost (sum of legs)",
    marker: { size: 4 }, line: { color: "#1f6feb" } }];
  let xaxis = { title: "progress (%)" };
  if (final && final.length) {
    traces.length = 0;
    traces.push({ x: final.map((_, i) => i + 1), y: final, mode: "lines", name: "best cost per iteration", line: { color: "#1f6feb" } });
    xaxis = { title: "iteration" };
  }
  Plotly.react("convergence", traces, { title: { text: "convergence", font: { size: 13 } }, margin: { l: 55, r: 10, t: 35, b: 45 },
    xaxis, yaxis: { title: "cost F", type: "log" }, showlegend: false }, { displaylogo: false, responsive: true });
}

async function startPlan() {
  const req = planRequest();
  state.plan = null; state.reference = null; state.flown = null; state.flownErr = null;
  $("cost-table").innerHTML = ""; $("downloads").hidden = true; $("fly-btn").disabled = true;
  convergence = { x: [], y: [] };
  drawConvergence();
  draw3d();
  const acc = await api("POST", "/plans", req);
  showMessage("");
  state.planId = acc.id;
  $("plan-status").textContent = `plan ${acc.id}: ${acc.status}`;
  $("cancel-plan-btn").disabled = false;
  $("plan-btn").disabled = true;
  watchPlan(acc.id);
}

function watchPlan(id) {
  if (state.planSource) state.planSource.close();
  let es = null;
  const ended = () => {
    // the stream ends when the plan ends (the server closes it): read the plan once then
    if (state.planSource === es) { state.planSource = null; guard(() => planFinished(id))(); }
  };
  es = openEvents(`/plans/${encodeURIComponent(id)}/events`, (name, data) => {
    if (name !== "status") return;
    const d = JSON.parse(data);
    $("plan-progress").value = d.progress;
    $("plan-status").textContent = `plan ${id}: ${d.status} ${(100 * d.progress).toFixed(0)} %` +
      (d.best_cost != null ? `, best cost ${d.best_cost.toFixed(2)}` : "") + (d.error ? ` - ${d.error}` : "");
    if (d.best_cost != null && d.status === "running") {
      convergence.x.push(100 * d.progress); convergence.y.push(d.best_cost); drawConvergence();
    }
    if (["done", "failed", "cancelled"].includes(d.status)) {
      es.close(); ended();
    }
  }, ended);
  state.planSource = es;
}

async function planFinished(id) {
  const p = await api("GET", `/plans/${encodeURIComponent(id)}`);
  $("cancel-plan-btn").disabled = true;
  $("plan-btn").disabled = false;
  $("plan-progress").value = p.progress;
  if (p.status !== "done") {
    $("plan-status").textContent = `plan ${id}: ${p.status}${p.error ? " - " + p.error : ""}`;
    if (p.status === "failed") showMessage(`plan ${id} failed: ${p.error}`);
    return;
  }
  state.plan = p;
  const r = p.result, b = r.breakdown || {};
  $("plan-status").textContent = `plan ${id}: done, cost ${fmt(r.cost)}`;
  const feasible = b.feasible === true;
  kvTable($("cost-table"), [
    ["cost F = F1 + F2 + F3", fmt(r.cost)], ["F1 length term", fmt(b.F1)], ["F2 threat (clearance) term", fmt(b.F2)],
    ["F3 smoothness term", fmt(b.F3)], ["path length (m)", fmt(b.length)],
    ["grid reference length (m)", fmt(r.lower_bound)],
    ["length / reference", r.lower_bound ? fmt(b.length / r.lower_bound, 3) : "-"],
    ["min clearance (m)", `${fmt(r.min_clearance, 3)} (safety ${fmt(r.safety_distance, 2)}, UAV radius ${fmt(r.uav_radius, 2)})`],
    ["feasible", feasible ? "yes" : "NO", feasible ? "ok" : "bad"],
    ["evaluations, wall time", `${(r.evaluations || 0).toLocaleString()}, ${fmt(r.wall_s, 1)} s`],
  ]);
  $("dl-plan").href = `/plans/${encodeURIComponent(id)}/mission?format=plan`;
  $("dl-plan").download = `${id}.plan`;
  $("dl-wpl").href = `/plans/${encodeURIComponent(id)}/mission?format=wpl`;
  $("dl-wpl").download = `${id}.waypoints`;
  $("downloads").hidden = false;
  $("fly-btn").disabled = false;
  drawConvergence(r.curve || []);
  draw3d();
  loadPlans().catch(() => {});   // the list shows this plan's status and cost
  try { state.reference = await api("GET", `/plans/${encodeURIComponent(id)}/reference`); draw3d(); }
  catch (e) { showMessage(`reference path: ${e.message}`); }
}

async function loadPlans() {
  const data = await api("GET", "/plans?limit=20");
  $("plan-select").innerHTML = `<option value="">${data.plans.length ? "open a recent plan ..." : "no plans yet"}</option>` +
    data.plans.map((p) => `<option value="${p.id}">${p.id} - ${p.map_id}, ${p.status}` +
      `${p.best_cost != null ? ", cost " + p.best_cost.toFixed(2) : ""}</option>`).join("");
}

async function openPlan(id) {
  if (!id) return;
  const p = await api("GET", `/plans/${encodeURIComponent(id)}`);
  if (p.map_id !== state.mapId && state.maps[p.map_id]) { $("map-select").value = p.map_id; await selectMap(p.map_id); }
  const rq = p.request || {};
  if (rq.start && rq.end) {
    state.points = [{ kind: "start", xyz: [...rq.start] }, ...(rq.inspection_points || []).map((q) => ({ kind: "inspection", xyz: [...q] })),
      { kind: "end", xyz: [...rq.end] }];
    renderPoints();
  }
  state.planId = id; state.plan = null; state.reference = null; state.flown = null; state.flownErr = null;
  if (["queued", "running"].includes(p.status)) {
    $("cancel-plan-btn").disabled = false; $("plan-btn").disabled = true; watchPlan(id);
  } else await planFinished(id);
}

async function cancelPlan() {
  if (!state.planId) return;
  await api("DELETE", `/plans/${encodeURIComponent(state.planId)}`);
}

// ---------------------------------------------------------------------------------- flying
async function loadVehicles() {
  const data = await api("GET", "/vehicles");
  $("vehicle-select").innerHTML = data.vehicles.map((v) =>
    `<option value="${v.name}">${v.name} (${v.kind}${v.busy ? ", busy" : ""})</option>`).join("");
}

async function fly() {
  if (!state.plan) throw new Error("plan first: there is no finished plan to fly");
  state.flown = null; state.flownErr = null;
  document.body.dataset.liveTrack = "0";  // live track updates drawn during this flight
  draw3d();
  const acc = await api("POST", "/flights", { plan_id: state.plan.id, vehicle: $("vehicle-select").value });
  showMessage("");
  state.flight = { id: acc.id, status: acc.status };
  $("flight-status").textContent = `flight ${acc.id}: ${acc.status}`;
  $("fly-btn").disabled = true;
  $("stop-btn").disabled = false;
  $("report-summary").innerHTML = ""; $("legs-table").querySelector("tbody").innerHTML = ""; $("report-links").hidden = true;
  Plotly.purge("xte");
  clearInterval(state.flightTimer);
  state.flightTimer = setInterval(guard(pollFlight), 1000);
}

async function stopFlight() {
  if (!state.flight) return;
  try {
    const r = await api("DELETE", `/flights/${encodeURIComponent(state.flight.id)}`);
    $("flight-status").textContent = `flight ${state.flight.id}: stop requested (${(r && r.status) || "ok"})`;
    showMessage(`stop sent to flight ${state.flight.id}`, "info");
  } catch (e) {
    showMessage(`Stop failed: ${e.message}` + ((e.status === 405 || e.status === 404) ?
      "\n(this server does not support stopping a flight over the API)" : ""));
  }
}

async function pollFlight() {
  const f = state.flight;
  if (!f || f.polling) return;
  f.polling = true;
  try { await pollOnce(f); } finally { f.polling = false; }
}

async function pollOnce(f) {
  const d = await api("GET", `/flights/${encodeURIComponent(f.id)}`);
  f.status = d.status;
  const pr = d.progress || {};
  const step = pr.event === "reached" ? `, reached item ${pr.seq} of ${pr.of} at t=${fmt(pr.t, 1)} s` : (pr.phase ? `, ${pr.phase}` : "");
  $("flight-status").textContent = `flight ${f.id}: ${d.status}${step}${d.error ? " - " + d.error : ""}`;
  const terminal = !["queued", "running"].includes(d.status);
  const now = Date.now();
  // the live track is read from the flight's tlog on the server: every 3 s while flying, and
  // once more (waited for) when the flight has ended, which gives the report's series
  if (terminal || (d.status === "running" && !state.seriesBusy && now - (state.seriesAt || 0) > 3000)) {
    if (terminal) { clearInterval(state.flightTimer); state.flightTimer = null; state.flight = null; }
    while (terminal && state.seriesBusy) await new Promise((res) => setTimeout(res, 200));
    state.seriesBusy = true; state.seriesAt = now;
    try {
      const s = await api("GET", `/flights/${encodeURIComponent(f.id)}/series?max_points=2000`);
      if (s.flown.length) {
        state.flown = s.flown;
        state.flownErr = s.complete && s.window && s.window.length === s.xte.length ? { window: s.window, xte: s.xte } : null;
        draw3d();
        if (!s.complete) document.body.dataset.liveTrack = String((+document.body.dataset.liveTrack || 0) + 1);
      }
      if (s.complete) drawXte(s);
    } catch (e) {
      if (!terminal) throw e;
      showMessage(`the flown track could not be read: ${e.message}`);   // the report below still shows
    } finally { state.seriesBusy = false; }
  }
  if (terminal) {
    $("stop-btn").disabled = true; $("fly-btn").disabled = !state.plan;
    if (d.status === "done") showReport(d); else showMessage(`flight ${f.id} ${d.status}: ${d.error || ""}`);
  }
}

function showReport(d) {
  const r = d.report, ct = r.cross_track, tg = r.targets || {}, cl = r.clearance || {};
  kvTable($("report-summary"), [
    ["targets", tg.all_met ? "met" : "MISSED", tg.all_met ? "ok" : "bad"],
    ["cross-track max / RMS / p95 (m)", `${fmt(ct.max_m)} / ${fmt(ct.rms_m)} / ${fmt(ct.p95_m)}`,
      ct.max_m < (tg.max_xte_limit_m || 0.5) ? "ok" : "bad"],
    ["worst at", `t=${fmt(r.worst.t_s, 1)} s on ${r.worst.leg_name}`],
    ["inspection points reached", r.inspection_points_reached ? "all" : `MISSED ${r.inspection_points_missed.join(", ")}`,
      r.inspection_points_reached ? "ok" : "bad"],
    ["min clearance of the flown track (m)", cl.min_m != null ? `${fmt(cl.min_m, 3)} (UAV radius ${fmt(cl.uav_radius_m, 2)})` : "-",
      cl.ok === false ? "bad" : "ok"],
    ["mission / flight time (s)", `${fmt(r.mission_time_s, 1)} / ${fmt(r.flight_time_s, 1)}`],
    ["flown / planned length (m)", `${fmt(r.flown_length_m, 1)} / ${fmt(r.planned_length_m, 1)}`],
  ]);
  $("legs-table").querySelector("tbody").innerHTML = r.legs.map((l) =>
    `<tr><td>${l.name}</td><td>${l.samples}</td><td>${fmt(l.max_m)}</td><td>${fmt(l.rms_m)}</td><td>${fmt(l.p95_m)}</td></tr>`).join("");
  const id = encodeURIComponent(d.id);
  $("report-png").href = `/flights/${id}/report.png`; $("track-csv").href = `/flights/${id}/track`; $("tlog").href = `/flights/${id}/tlog`;
  $("report-png").dataset.filename = `${d.id}-report.png`; $("track-csv").dataset.filename = `${d.id}-track.csv`;
  $("tlog").dataset.filename = `${d.id}.tlog`;
  $("report-links").hidden = false;
}

// The error axis' top (cm): scaled to the errors, stretched to the threshold only when it is
// within twice the largest error (as flight/report.py's picture: error_axis_top_cm)
function errorAxisTop(maxCm, thrCm) {
  let top = Math.max(maxCm, 0.5);
  if (thrCm != null && thrCm <= 2 * top) top = Math.max(top, thrCm);
  return 1.12 * top;
}

function drawXte(s) {
  const thr = s.threshold_m != null ? 100 * s.threshold_m : null;
  const cm = s.xte.map((e) => 100 * e);
  const top = errorAxisTop(cm.length ? Math.max(...cm) : 0, thr);
  const tMax = s.t.length ? s.t[s.t.length - 1] : 1;
  const shapes = [], notes = [];
  if (thr != null && thr <= top) shapes.push({ type: "line", xref: "x", yref: "y", x0: s.t[0] || 0, x1: tMax, y0: thr, y1: thr,
    line: { color: "#c62828", dash: "dash" } });
  else if (thr != null) notes.push({ xref: "paper", yref: "paper", x: 1, y: 1, xanchor: "right", yanchor: "top", showarrow: false,
    text: `threshold ${thr.toFixed(0)} cm (above this axis)`, font: { color: "#c62828", size: 11 } });
  const marks = s.inspection.filter((p) => p.t_closest_s != null);
  for (const p of marks) shapes.push({ type: "line", xref: "x", yref: "paper", x0: p.t_closest_s, x1: p.t_closest_s, y0: 0, y1: 1,
    line: { color: "#f9a825", width: 1 } });
  const traces = [{ x: s.t, y: cm, mode: "lines", name: "cross-track error", line: { color: "#e65100" } },
    { x: marks.map((p) => p.t_closest_s), y: marks.map((p) => Math.min(100 * p.closest_3d_m, 0.95 * top)), mode: "markers+text", name: "points",
      text: marks.map((p) => p.kind === "inspection" ? `P${marks.filter((q) => q.kind === "inspection").indexOf(p) + 1}` : p.kind), textposition: "top center",
      marker: { color: "#f9a825", size: 8, symbol: "diamond" } }];
  Plotly.react("xte", traces, { title: { text: `cross-track error over time (target < ${thr != null ? thr.toFixed(0) : "-"} cm)`, font: { size: 13 } },
    margin: { l: 55, r: 10, t: 35, b: 45 }, xaxis: { title: "t since arming (s)" }, yaxis: { title: "XTE (cm)", range: [0, top] },
    shapes, annotations: notes, showlegend: false }, { displaylogo: false, responsive: true });
}

// ---------------------------------------------------------------------------------- start-up
async function algorithms() {
  try {
    const spec = await api("GET", "/openapi.json");
    const p = spec.components.schemas.PlanRequest.properties.algorithm;
    return p.enum || (p.anyOf || []).flatMap((x) => x.enum || []) || ["gspsode"];
  } catch (e) { return ["gspsode"]; }
}

// Reads the server's data; a 401 means this server wants the token for reads too: the page
// says so and waits for one (tokenChanged retries).
async function connect() {
  try {
    await Promise.all([loadMaps(), loadVehicles(), loadPlans()]);
  } catch (e) {
    if (e.status !== 401) throw e;
    document.body.dataset.token = "needed";
    $("token").classList.add("needed");
    $("token").focus();
    showMessage(token() ? "The server refused this API token (HTTP 401): check it and enter it again above."
      : "This server needs the API token to show maps, plans and flights: enter it in the API token field above " +
        "(corridor serve printed it, or CORRIDOR_API_TOKEN) and press Enter.", "info");
    return;
  }
  if (document.body.dataset.token === "needed") showMessage("");
  document.body.dataset.token = token() ? "given" : "not needed for reads";
  $("token").classList.remove("needed");
  document.body.dataset.ready = "1";
}

async function tokenChanged() {
  localStorage.setItem("corridor-token", token());
  if (document.body.dataset.token === "needed") await connect();
}

async function init() {
  $("token").value = localStorage.getItem("corridor-token") || "";
  $("token").addEventListener("change", guard(tokenChanged));
  $("plan-select").addEventListener("change", guard((e) => openPlan(e.target.value)));
  for (const id of ["dl-plan", "dl-wpl", "report-png", "track-csv", "tlog"]) $(id).addEventListener("click", guard(download));
  $("map-select").addEventListener("change", guard((e) => selectMap(e.target.value)));
  $("upload-btn").addEventListener("click", guard(upload));
  $("add-point-btn").addEventListener("click", () => { addPoint(); });
  $("reset-points-btn").addEventListener("click", () => { resetPoints(); draw3d(); });
  $("plan-btn").addEventListener("click", guard(startPlan));
  $("cancel-plan-btn").addEventListener("click", guard(cancelPlan));
  $("fly-btn").addEventListener("click", guard(fly));
  $("stop-btn").addEventListener("click", guard(stopFlight));
  const algs = await algorithms();
  $("algorithm").innerHTML = algs.map((a) => `<option>${a}</option>`).join("");
  const h = await api("GET", "/health");
  $("server-info").textContent = `server ${h.version}, ${h.backend} backend, ${h.workers} workers`;
  drawConvergence();
  await connect();
}

guard(init)();
