// corridor-planner operator page: a client of the public REST API (the same calls as curl or
// the CLI), drawing with plotly. One state object; render functions draw parts of it; one
// live-update mechanism: the server's event streams of the plan being planned and the flight
// being flown (api.js follow(): GET /plans/{id}/events, GET /flights/{id}/events), no polling.
// Server strings reach the page only as text (el(), textContent), never as HTML.

import { $, api, ApiError, NeedsToken, download, fieldErrors, follow, forgetToken, keepToken, storedToken, token } from "./api.js";
import { clearXte, draw3d, drawConvergence, drawXte } from "./plots.js";

const state = {
  health: null, maps: {}, mapId: null, viewGeneration: 0, voxels: null, surroundings: null,
  points: [],                                   // [{kind: start | inspection | end, xyz, label}]
  plans: [], planId: null, planning: false, plan: null, reference: null, conv: { x: [], y: [] },
  vehicles: [], flight: null, flown: null, flownErr: null, places: null,
  streams: { plan: null, flight: null },       // stop() of the event stream followed for each
};

// ---------------------------------------------------------------------------------- DOM helpers
// el(): the page's one way to put text on it. Children and the "text" attribute become text
// nodes (escaped by construction), so a server string never reaches the page as HTML.
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === false || v == null) continue;
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v; else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}

const fmt = (v, d = 2) => (v === null || v === undefined || Number.isNaN(v)) ? "-" :
  (typeof v === "number" ? v.toFixed(d) : String(v));

function kvTable(table, rows) {
  table.replaceChildren(...rows.map(([k, v, cls]) => el("tr", {}, el("td", { text: k }), el("td", { class: cls || false, text: v }))));
}

function showMessage(text, kind = "error") {
  const m = $("message");
  m.textContent = text;
  m.className = kind === "error" ? "" : "info";
  m.hidden = !text;
}

function guard(fn) {
  return async (...a) => {
    try { await fn(...a); } catch (e) {
      if (e instanceof NeedsToken) { $("token").classList.add("needed"); showMessage(e.message, "info"); $("token").focus(); }
      else showMessage(e.message);
    }
  };
}

const redraw = () => draw3d(state);

// ---------------------------------------------------------------------------------- maps and points
async function loadMaps(select, points) {
  const data = await api("GET", "/maps");
  state.maps = Object.fromEntries(data.maps.map((m) => [m.id, m]));
  $("map-select").replaceChildren(...data.maps.map((m) =>
    el("option", { value: m.id, text: `${m.name}${m.name !== m.id ? ` (${m.id})` : ""} - ${m.kind}` })));
  const want = select || state.mapId || (data.maps[0] && data.maps[0].id);
  if (want) { $("map-select").value = want; await selectMap(want, points); }
}

async function selectMap(id, points) {
  state.mapId = id; state.viewGeneration += 1;        // a new map: the camera frames it afresh
  state.surroundings = null;
  const m = state.maps[id];
  $("map-info").textContent = `${m.shape.join(" x ")} voxels at ${m.resolution} m, ${m.occupied_cells.toLocaleString()} occupied; ` +
    `bounds ${m.bounds[0].map((v) => v.toFixed(1)).join(", ")} to ${m.bounds[1].map((v) => v.toFixed(1)).join(", ")} m`;
  if (points) setPoints(points); else await resetPoints();
  state.voxels = await api("GET", `/maps/${encodeURIComponent(id)}/voxels?max_points=8000`);
  await redraw();
}

// The map's own mission (a scene's), else a start and an end inside its tunnel (the server
// finds enclosed free space: a scan's bounding-box mid-line may run outside it).
async function resetPoints() {
  const m = state.maps[state.mapId];
  if (m.scene) { setPoints([m.scene.start, ...m.scene.inspection_points, m.scene.end]); return; }
  const s = await api("GET", `/maps/${encodeURIComponent(m.id)}/suggested-mission`);
  if (s.note) showMessage(`map ${m.name}: ${s.note}`, "info");
  setPoints([s.start, s.end]);
}

function setPoints(fixed) {
  state.points = fixed.map((xyz, i) => ({ kind: i === 0 ? "start" : i === fixed.length - 1 ? "end" : "inspection", xyz: [...xyz] }));
  renderPoints();
}

function renderPoints() {
  let k = 0;
  for (const p of state.points) p.label = p.kind === "inspection" ? `P${++k}` : p.kind;
  $("points-table").querySelector("tbody").replaceChildren(...state.points.map((p, i) => el("tr", { "data-i": i },
    el("th", { scope: "row", text: p.label }),
    ...p.xyz.map((v, j) => el("td", {}, pointInput(p, i, j, v))),
    el("td", {}, p.kind === "inspection" ? removeButton(p, i) : ""))));
}

function pointInput(p, i, j, v) {
  const inp = el("input", { type: "number", step: "0.1", value: (+v).toFixed(2), "aria-label": `${p.label} ${"xyz"[j]} (m)`,
    "data-i": i, "data-j": j, required: true });
  inp.addEventListener("change", () => {
    const x = parseFloat(inp.value);
    if (Number.isFinite(x)) { state.points[i].xyz[j] = x; redraw(); }
  });
  return inp;
}

function removeButton(p, i) {
  const b = el("button", { type: "button", "aria-label": `remove ${p.label}`, title: `remove ${p.label}`, text: "x" });
  b.addEventListener("click", () => { state.points.splice(i, 1); renderPoints(); redraw(); $("add-point-btn").focus(); });
  return b;
}

function addPoint() {
  const endIdx = state.points.findIndex((p) => p.kind === "end");
  const a = state.points[endIdx - 1].xyz, b = state.points[endIdx].xyz;
  state.points.splice(endIdx, 0, { kind: "inspection", xyz: a.map((v, i) => (v + b[i]) / 2) });
  renderPoints(); redraw();
}

async function upload() {
  const f = $("upload-file").files[0];
  if (!f) throw new Error("choose a point-cloud file (PLY, PCD, XYZ, PTS or NPY) first");
  const fd = new FormData();
  fd.append("file", f);
  fd.append("resolution", $("upload-res").value);
  showMessage(`uploading ${f.name} ...`, "info");
  const m = await api("POST", "/maps", fd);
  showMessage(`map ${m.name} (${m.id}) created: ${m.occupied_cells.toLocaleString()} occupied voxels`, "info");
  await loadMaps(m.id);
}

// ---------------------------------------------------------------------------------- field errors
const PLAN_FIELDS = ["algorithm", "seed", "population", "iterations", "waypoints"];

function clearFieldErrors() {
  for (const f of PLAN_FIELDS) { $(`${f}-error`).hidden = true; $(f).removeAttribute("aria-invalid"); $(f).removeAttribute("aria-describedby"); }
  $("points-error").hidden = true;
  for (const inp of $("points-table").querySelectorAll("input")) inp.removeAttribute("aria-invalid");
}

// errs: [{field: "population" | "points.<i>" | "points.start" | "points.end" | "points", msg}]
function showFieldErrors(errs) {
  const pointLines = [];
  for (const { field, msg } of errs) {
    if (field.startsWith("points")) {
      const key = field.split(".")[1];
      const i = key === "start" ? 0 : key === "end" ? state.points.length - 1 : key === undefined ? null : +key;
      const p = i != null ? state.points[i] : null;
      pointLines.push(p ? `${p.label}: ${msg}` : msg);
      if (p) for (const inp of $("points-table").querySelectorAll(`input[data-i="${i}"]`)) inp.setAttribute("aria-invalid", "true");
    } else if (PLAN_FIELDS.includes(field)) {
      const e = $(`${field}-error`);
      e.textContent = msg; e.hidden = false;
      $(field).setAttribute("aria-invalid", "true"); $(field).setAttribute("aria-describedby", `${field}-error`);
    } else pointLines.push(`${field}: ${msg}`);
  }
  if (pointLines.length) { $("points-error").textContent = pointLines.join("\n"); $("points-error").hidden = false; }
  const first = document.querySelector("[aria-invalid=true]");
  if (first) first.focus();
}

// The browser's own checks of the number fields (min, max, step) and of the points, said at the field.
function localErrors() {
  const errs = [];
  for (const f of ["seed", "population", "iterations", "waypoints"]) {
    const inp = $(f);
    if (!inp.checkValidity() || inp.value === "") errs.push({ field: f, msg: inp.validationMessage || "a number is needed here" });
  }
  state.points.forEach((p, i) => {
    if (!p.xyz.every(Number.isFinite)) errs.push({ field: `points.${i}`, msg: "x, y and z must be numbers" });
  });
  for (const inp of $("points-table").querySelectorAll("input")) {
    if (inp.value === "" || !Number.isFinite(parseFloat(inp.value))) errs.push({ field: `points.${inp.dataset.i}`, msg: "x, y and z must be numbers" });
  }
  return errs;
}

// ---------------------------------------------------------------------------------- planning
function planRequest() {
  const num = (id) => parseInt($(id).value, 10);
  return { map_id: state.mapId, algorithm: $("algorithm").value, population: num("population"),
    iterations: num("iterations"), waypoints: num("waypoints"), seed: num("seed"),
    start: state.points[0].xyz, end: state.points[state.points.length - 1].xyz,
    inspection_points: state.points.filter((p) => p.kind === "inspection").map((p) => p.xyz) };
}

// A request the server refuses leaves the previous plan (and its Fly) as it was: the error is
// said at the field it is about.
async function startPlan(ev) {
  if (ev) ev.preventDefault();
  if (state.planning) return;
  clearFieldErrors();
  const local = localErrors();
  if (local.length) { showFieldErrors(local); setPlanNote("not planned: correct the marked field"); return; }
  let acc;
  try {
    acc = await api("POST", "/plans", planRequest());
  } catch (e) {
    const errs = e instanceof ApiError ? fieldErrors(e) : [];
    if (!errs.length) throw e;
    showFieldErrors(errs); setPlanNote("not planned: correct the marked field");
    return;
  }
  showMessage("");
  Object.assign(state, { plan: null, reference: null, surroundings: null, flown: null, flownErr: null, places: null,
    planId: acc.id, planning: true, conv: { x: [], y: [] } });
  renderPlaces();
  $("cost-table").replaceChildren(); $("downloads").hidden = true; $("plan-flights").hidden = true;
  $("plan-status").textContent = `plan ${acc.id}: ${acc.status}`;
  followPlan(acc.id);
  renderButtons();
  $("cancel-plan-btn").focus();                    // Plan is disabled while it runs: focus stays on a control
  await drawConvergence(state.conv);
  await redraw();
}

function setPlanNote(note) {
  const base = $("plan-status").textContent.split(" \u2014 ")[0];
  $("plan-status").textContent = `${base} \u2014 ${note}`;
}

// ---------------------------------------------------------------------------------- live updates
// One stream per kind at a time: following a new plan (or flight) closes the previous one's.
function followStream(kind, path, onEvent) {
  if (state.streams[kind]) state.streams[kind]();
  state.streams[kind] = follow(path, { event: guardedEvent(onEvent), error: (e) => showMessage(e.message) });
}

// An event handler's error is said on the page and ends nothing: the next event is handled.
function guardedEvent(fn) {
  return async (name, data) => {
    try { return await fn(name, data); } catch (e) { showMessage(e.message); return false; }
  };
}

function followPlan(id) {
  followStream("plan", `/plans/${encodeURIComponent(id)}/events`, (name, p) => planEvent(id, name, p));
}

// A plan's status event (progress, best cost); the final one: the plan's document, drawn.
async function planEvent(id, name, p) {
  if (id !== state.planId || !state.planning) return true;       // another plan is shown now
  if (name !== "status") return false;                           // idle: follow() reconnects
  $("plan-progress").value = p.progress;
  if (["queued", "running"].includes(p.status)) {
    $("plan-status").textContent = `plan ${id}: ${p.status} ${(100 * p.progress).toFixed(0)} %` +
      (p.best_cost != null ? `, best cost ${p.best_cost.toFixed(2)}` : "");
    if (p.best_cost != null && p.status === "running" && state.conv.y[state.conv.y.length - 1] !== p.best_cost) {
      state.conv.x.push(100 * p.progress); state.conv.y.push(p.best_cost); await drawConvergence(state.conv);
    }
    return false;
  }
  const doc = await api("GET", `/plans/${encodeURIComponent(id)}`);
  if (id === state.planId && state.planning) await planFinished(doc);
  return true;
}

async function planFinished(p) {
  const id = p.id;
  state.planning = false;
  $("plan-progress").value = p.progress;
  const focusWasParked = [document.body, $("cancel-plan-btn"), $("plan-btn")].includes(document.activeElement);
  if (p.status !== "done") {
    $("plan-status").textContent = `plan ${id}: ${p.status}${p.error ? " - " + p.error : ""}`;
    if (p.status === "failed") showMessage(`plan ${id} failed: ${p.error}`);
    renderButtons();
    if (focusWasParked) $("plan-btn").focus();
    return;
  }
  state.plan = p;
  $("plan-status").textContent = `plan ${id}: done, cost ${fmt(p.result.cost)}`;
  renderCosts(p.result);
  for (const [a, f, ext] of [["dl-plan", "plan", "plan"], ["dl-wpl", "wpl", "waypoints"]]) {
    $(a).href = `/plans/${encodeURIComponent(id)}/mission?format=${f}`;
    $(a).download = `${id}.${ext}`;
  }
  $("downloads").hidden = false;
  renderButtons();
  if (focusWasParked) ($("fly-btn").disabled ? $("plan-btn") : $("fly-btn")).focus();
  await drawConvergence(state.conv, p.result.curve || []);
  await redraw();
  loadPlans().catch(() => {});   // the list shows this plan's status and cost
  await Promise.all([loadPlanFlights(id), loadGeometry(id)]);
}

async function loadGeometry(id) {
  try {
    const [ref, sur] = await Promise.all([api("GET", `/plans/${encodeURIComponent(id)}/reference`),
      api("GET", `/plans/${encodeURIComponent(id)}/surroundings?within_m=1.0`)]);
    if (state.plan && state.plan.id === id) { state.reference = ref; state.surroundings = sur; await redraw(); }
  } catch (e) { showMessage(`the plan's geometry could not be read: ${e.message}`); }
}

function renderCosts(r) {
  const b = r.breakdown || {};
  const feasible = b.feasible === true;
  const cl = r.min_clearance, safety = r.safety_distance, radius = r.uav_radius;
  // below the UAV radius: a collision (red); below the safety distance: closer than asked (warning)
  const clCls = cl == null ? "" : cl < (radius || 0) ? "bad" : (safety != null && cl < safety) ? "warn" : "ok";
  const clText = `${fmt(cl, 3)} (safety ${fmt(safety, 2)}, UAV radius ${fmt(radius, 2)})` +
    (clCls === "warn" ? " \u2014 below the safety distance" : clCls === "bad" ? " \u2014 below the UAV radius" : "");
  kvTable($("cost-table"), [
    ["cost F = F1 + F2 + F3", fmt(r.cost)], ["F1 length term", fmt(b.F1)], ["F2 threat (clearance) term", fmt(b.F2)],
    ["F3 smoothness term", fmt(b.F3)], ["path length (m)", fmt(b.length)],
    ["grid reference length (m)", fmt(r.lower_bound)],
    ["length / reference", r.lower_bound ? fmt(b.length / r.lower_bound, 3) : "-"],
    ["min clearance (m)", clText, clCls],
    ["feasible", feasible ? "yes" : "NO", feasible ? "ok" : "bad"],
    ["evaluations, wall time", `${(r.evaluations || 0).toLocaleString()}, ${fmt(r.wall_s, 1)} s`],
  ]);
  $("cost-table").rows[7].dataset.row = "clearance";
}

async function loadPlans() {
  const data = await api("GET", "/plans?limit=20");
  state.plans = data.plans;
  const name = (id) => (state.maps[id] ? state.maps[id].name : id);
  $("plan-select").replaceChildren(el("option", { value: "", text: data.plans.length ? "open a recent plan ..." : "no plans yet" }),
    ...data.plans.map((p) => el("option", { value: p.id, text: `${p.id} - ${name(p.map_id)}, ${p.status}` +
      `${p.best_cost != null ? ", cost " + p.best_cost.toFixed(2) : ""}` })));
}

// A stored plan as it was asked for: its map, its fixed points (start, inspection points,
// end, as the server kept them) and its parameters, so Plan re-plans the same mission.
function planPoints(p) {
  const rq = p.request || {};
  return rq.fixed_points || (rq.start && rq.end ? [rq.start, ...(rq.inspection_points || []), rq.end] : null);
}

async function openPlan(id, doc) {
  if (!id) return;
  const p = doc || await api("GET", `/plans/${encodeURIComponent(id)}`);
  const rq = p.request || {};
  const fixed = planPoints(p);
  if (p.map_id !== state.mapId && state.maps[p.map_id]) { $("map-select").value = p.map_id; await selectMap(p.map_id, fixed); }
  else if (fixed) setPoints(fixed);
  for (const f of ["algorithm", "population", "iterations", "seed"]) if (rq[f] != null) $(f).value = rq[f];
  if (rq.n_waypoints != null || rq.waypoints != null) $("waypoints").value = rq.n_waypoints ?? rq.waypoints;
  clearFieldErrors();
  Object.assign(state, { planId: id, plan: null, reference: null, surroundings: null, flown: null, flownErr: null,
    conv: { x: [], y: [] } });
  if (["queued", "running"].includes(p.status)) { state.planning = true; followPlan(id); renderButtons(); }
  else await planFinished(p);
}

async function cancelPlan() {
  if (state.planId && state.planning) await api("DELETE", `/plans/${encodeURIComponent(state.planId)}`);
}

async function loadPlanFlights(planId) {
  const data = await api("GET", `/flights?plan_id=${encodeURIComponent(planId)}&limit=20`);
  $("plan-flights-list").replaceChildren(...data.flights.map((f) => {
    const b = el("button", { type: "button", "data-flight": f.id, text: "show" });
    b.addEventListener("click", guard(() => showFlight(f.id)));
    return el("li", {}, `${f.id} on ${f.vehicle}: ${statusWord(f.status)} `, b);
  }));
  $("plan-flights").hidden = !data.flights.length;
}

async function showFlight(id) {
  const d = await api("GET", `/flights/${encodeURIComponent(id)}`);
  if (["queued", "running"].includes(d.status)) { attachFlight(d); return; }
  $("flight-status").textContent = flightLine(d);
  await flightEnded(d);
}

// ---------------------------------------------------------------------------------- flying
async function loadVehicles() {
  const data = await api("GET", "/vehicles");
  state.vehicles = data.vehicles;
  const sel = $("vehicle-select"), keep = sel.value;
  sel.replaceChildren(...data.vehicles.map((v) => el("option", { value: v.name, text: `${v.name} (${v.kind}${v.busy ? ", busy" : ""})` })));
  if (keep && data.vehicles.some((v) => v.name === keep)) sel.value = keep;
}

function renderButtons() {
  const flying = !!state.flight;
  $("plan-btn").disabled = state.planning;
  $("cancel-plan-btn").disabled = !state.planning;
  $("fly-btn").disabled = flying || state.planning || !state.plan;
  $("stop-btn").disabled = !flying;
  $("accept-places-btn").disabled = flying;
}

async function fly(acceptPlaces) {
  if (!state.plan) throw new Error("plan first: there is no finished plan to fly");
  const body = { plan_id: state.plan.id, vehicle: $("vehicle-select").value };
  if (acceptPlaces) body.accept_places = acceptPlaces;
  let acc;
  try {
    acc = await api("POST", "/flights", body);
  } catch (e) {
    if (e instanceof ApiError && e.status === 409 && Array.isArray(e.body.places)) {
      state.places = e.body.places; renderPlaces(e.detail); await redraw(); return;
    }
    throw e;
  }
  showMessage("");
  state.places = null; renderPlaces();
  attachFlight({ id: acc.id, status: acc.status, plan_id: state.plan.id });
  loadVehicles().catch(() => {});
}

// The server refused to fly because the plan keeps less clearance than it needs somewhere:
// the places are listed (and drawn) and the operator may accept them one by one, then fly.
function renderPlaces(why) {
  const places = state.places || [];
  $("places-section").hidden = !places.length;
  if (!places.length) return;
  $("places-why").textContent = why || "the plan passes closer to obstacles than this vehicle needs:";
  $("places-list").replaceChildren(...places.map((p, i) => {
    const cb = el("input", { type: "checkbox", id: `place-${i}`, "data-segment": p.segment });
    return el("li", {}, cb, " ", el("label", { for: `place-${i}`, text: `segment ${p.segment}: clearance ${fmt(+p.clearance_m)} m, ` +
      `needs ${fmt(+p.required_m)} m${p.narrow ? " (the corridor is narrower than that)" : ""}` }));
  }));
  renderButtons();
  $("places-list").querySelector("input").focus();
}

async function acceptPlaces() {
  const segs = [...$("places-list").querySelectorAll("input:checked")].map((c) => +c.dataset.segment);
  if (!segs.length) { $("places-why").textContent = "check each place you accept first (nothing is flown otherwise)"; return; }
  await fly(segs);
}

function attachFlight(f) {
  state.flight = { id: f.id, status: f.status, planId: f.plan_id };
  state.flown = null; state.flownErr = null;
  document.body.dataset.liveTrack = "0";  // live track updates drawn during this flight
  $("flight-status").textContent = `flight ${f.id}: ${f.status}`;
  $("report-summary").replaceChildren(); $("legs-table").tBodies[0].replaceChildren(); $("report-links").hidden = true;
  $("report-note").textContent = "";
  renderButtons();
  clearXte();
  const flight = state.flight;
  followStream("flight", `/flights/${encodeURIComponent(f.id)}/events`, (name, d) => flightEvent(flight, name, d));
}

async function stopFlight() {
  const f = state.flight;
  if (!f) return;
  await api("DELETE", `/flights/${encodeURIComponent(f.id)}`);
  $("flight-status").textContent = `flight ${f.id}: stop requested, the vehicle lands where it is`;
  showMessage(`stop sent to flight ${f.id}`, "info");
}

function statusWord(s) { return s === "cancelled" ? "stopped" : s; }

function flightLine(d) {
  const pr = d.progress || {};
  let step = "";
  if (d.status === "running" && pr.event === "reached") {
    step = pr.of != null && pr.seq > pr.of ? `, past the last waypoint (t=${fmt(pr.t, 1)} s)`
      : `, reached item ${pr.seq} of ${pr.of} at t=${fmt(pr.t, 1)} s`;
  } else if (pr.phase && !["done", "stopped", d.status].includes(pr.phase)) step = `, ${pr.phase}`;
  return `flight ${d.id}: ${statusWord(d.status)}${step}${d.error ? " - " + d.error : ""}`;
}

// The flight's events: its status line; "track" (its log has grown, at most every 3 s): the live
// track and its distance to the planned path; the final status: its report (GET /flights/{id}).
async function flightEvent(f, name, d) {
  if (state.flight !== f) return true;                           // another flight is shown now
  if (name === "track") { await readSeries(f.id); return false; }
  if (name !== "status") return false;                           // idle: follow() reconnects
  f.status = d.status;
  if (["queued", "running"].includes(d.status)) {
    if (!$("flight-status").textContent.includes("stop requested")) $("flight-status").textContent = flightLine(d);
    return false;
  }
  const doc = await api("GET", `/flights/${encodeURIComponent(f.id)}`);
  if (state.flight !== f) return true;
  state.flight = null;
  $("flight-status").textContent = flightLine(doc);
  await flightEnded(doc);
  renderButtons();
  await Promise.all([loadVehicles(), loadPlanFlights(doc.plan_id)]);   // the vehicle is free again
  return true;
}

async function readSeries(id) {
  const s = await api("GET", `/flights/${encodeURIComponent(id)}/series?max_points=2000`);
  if (s.complete && s.window && s.window.length === s.xte.length) state.flownErr = { window: s.window, xte: s.xte, live: false };
  else if (s.flown.length && s.xte.length === s.flown.length) state.flownErr = { window: s.flown, xte: s.xte, live: true };
  else state.flownErr = null;
  state.flown = s.flown;
  if (s.flown.length) {
    await redraw();
    if (!s.complete) document.body.dataset.liveTrack = String((+document.body.dataset.liveTrack || 0) + 1);
  }
  if (s.t.length) await drawXte(s, pointLabeller(s));
  return s;
}

// A finished flight: its report (partial when it was stopped or failed), the downloads, the
// series. A deliberate Stop is information, not an error.
async function flightEnded(d) {
  try { await readSeries(d.id); } catch (e) { showMessage(`the flown track could not be read: ${e.message}`); }
  if (d.report) showReport(d);
  if (d.status === "cancelled") {
    showMessage(`flight ${d.id} was stopped by request: the vehicle landed where it was.` +
      (d.report ? " The report below covers what was flown." : ""), "info");
  } else if (d.status === "failed") showMessage(`flight ${d.id} failed: ${d.error || ""}`);
}

// The report's legs by the page's point names: after the ground/takeoff leg, leg k runs from
// fixed point k to k + 1 (start, P1.., end); the report numbers its own vertices instead.
function legNames(legs) {
  const n = ((state.plan && state.plan.result && state.plan.result.fixed_index) || []).length;
  const label = (k) => (k === 0 ? "start" : k === n - 1 ? "end" : `P${k}`);
  const mission = legs.filter((l) => !/^(ground|takeoff point) ->/.test(String(l.name)));
  const out = {};
  legs.forEach((l) => { out[l.name] = l.name; });
  if (n && mission.length === n - 1) mission.forEach((l, k) => { out[l.name] = `${label(k)} -> ${label(k + 1)}`; });
  return out;
}

function pointLabeller(s) {
  const insp = (s.inspection || []).filter((p) => p.kind === "inspection");
  return (p) => (p.kind === "inspection" ? `P${insp.indexOf(p) + 1}` : p.kind);
}

function showReport(d) {
  const r = d.report, ct = r.cross_track || {}, tg = r.targets || {}, cl = r.clearance || {}, w = r.worst || {};
  const names = legNames(r.legs || []);
  const missed = r.inspection_points_missed || [];
  kvTable($("report-summary"), [
    ["targets", tg.all_met ? "met" : "MISSED", tg.all_met ? "ok" : "bad"],
    ["cross-track max / RMS / p95 (m)", `${fmt(ct.max_m)} / ${fmt(ct.rms_m)} / ${fmt(ct.p95_m)}`,
      ct.max_m < (tg.max_xte_limit_m || 0.5) ? "ok" : "bad"],
    ["worst at", w.t_s != null ? `t=${fmt(w.t_s, 1)} s on ${names[w.leg_name] || w.leg_name}` : "-"],
    ["inspection points reached", r.inspection_points_reached ? "all" : `MISSED ${missed.join(", ")}`,
      r.inspection_points_reached ? "ok" : "bad"],
    ["min clearance of the flown track (m)", cl.min_m != null ? `${fmt(cl.min_m, 3)} (UAV radius ${fmt(cl.uav_radius_m, 2)})` : "-",
      cl.ok === false ? "bad" : "ok"],
    ["mission / flight time (s)", `${fmt(r.mission_time_s, 1)} / ${fmt(r.flight_time_s, 1)}`],
    ["flown / planned length (m)", `${fmt(r.flown_length_m, 1)} / ${fmt(r.planned_length_m, 1)}`],
  ]);
  $("report-note").textContent = d.status === "done" ? `flight ${d.id}` :
    `flight ${d.id} (${statusWord(d.status)}): a partial report of what was flown`;
  $("legs-table").tBodies[0].replaceChildren(...(r.legs || []).map((l) => el("tr", {}, el("td", { text: names[l.name] }),
    el("td", { text: l.samples }), el("td", { text: fmt(l.max_m) }), el("td", { text: fmt(l.rms_m) }), el("td", { text: fmt(l.p95_m) }))));
  const id = encodeURIComponent(d.id);
  for (const [a, path, name] of [["report-png", "report.png", `${d.id}-report.png`], ["track-csv", "track", `${d.id}-track.csv`],
    ["tlog", "tlog", `${d.id}.tlog`]]) { $(a).href = `/flights/${id}/${path}`; $(a).dataset.filename = name; }
  $("report-links").hidden = false;
}

// A flight running on the server (this page was reloaded, or another one started it): found
// first, so its Stop is usable before the map and the plan are drawn.
async function runningFlight() {
  for (const status of ["running", "queued"]) {
    const data = await api("GET", `/flights?status=${status}&limit=1`);
    if (data.flights.length) return data.flights[0];
  }
  return null;
}

function reattach(f) {
  attachFlight(f);
  if ($("vehicle-select").querySelector(`option[value="${CSS.escape(f.vehicle)}"]`)) $("vehicle-select").value = f.vehicle;
  showMessage(`flight ${f.id} is ${f.status} on ${f.vehicle}: shown here with its Stop`, "info");
}

// ---------------------------------------------------------------------------------- start-up
async function algorithms() {
  try {
    const spec = await api("GET", "/openapi.json");
    const p = spec.components.schemas.PlanRequest.properties.algorithm;
    return p.enum || (p.anyOf || []).flatMap((x) => x.enum || []) || ["gspsode"];
  } catch (e) { return ["gspsode"]; }
}

function askForToken(refused) {
  document.body.dataset.token = "needed";
  $("token").classList.add("needed");
  $("token").focus();
  showMessage(refused ? "The server refused this API token (HTTP 401): check it and enter it again above."
    : "This server needs the API token to show maps, plans and flights: enter it in the API token field above " +
      "(corridor serve printed it, or CORRIDOR_API_TOKEN) and press Enter.", "info");
}

// Reads the server's data. /health says whether reads need the token: without one the page
// asks for it and sends nothing that would be refused.
async function connect() {
  if (state.health.reads_need_token && !token()) { askForToken(false); return; }
  let flying = null, plan = null;
  drawConvergence(state.conv);   // the first draws load plotly (plots.js): not before the token is known
  clearXte();
  try {
    await loadVehicles();
    flying = await runningFlight();
    if (flying) {
      reattach(flying);
      plan = await api("GET", `/plans/${encodeURIComponent(flying.plan_id)}`);
    }
    await loadMaps(plan ? plan.map_id : undefined, plan ? planPoints(plan) : undefined);
    await loadPlans();
  } catch (e) {
    if (e.status !== 401) throw e;
    askForToken(true);
    return;
  }
  if (document.body.dataset.token === "needed") showMessage("");
  document.body.dataset.token = token() ? "given" : "not needed for reads";
  $("token").classList.remove("needed");
  if (plan) await openPlan(plan.id, plan);
  document.body.dataset.ready = "1";
}

async function tokenChanged() {
  keepToken(token(), $("token-remember").checked);
  $("token").classList.remove("needed");
  if (document.body.dataset.token === "needed") await connect();
}

// Ticking or unticking "remember" moves the token in or out of localStorage at once.
function rememberChanged() {
  if (token()) keepToken(token(), $("token-remember").checked);
}

// Forgotten in both stores; the field is emptied, so later requests go without it (the next
// write, or every read on a server whose reads need it, asks for it again).
function forget() {
  forgetToken();
  $("token").value = "";
  $("token-remember").checked = false;
  showMessage("the API token is forgotten on this device: enter it again to plan or fly", "info");
  $("token").focus();
}

async function init() {
  const kept = storedToken();
  $("token").value = kept.value;
  $("token-remember").checked = kept.remembered;
  $("token").addEventListener("change", guard(tokenChanged));
  $("token-remember").addEventListener("change", rememberChanged);
  $("token-forget").addEventListener("click", forget);
  $("plan-select").addEventListener("change", guard((e) => openPlan(e.target.value)));
  for (const id of ["dl-plan", "dl-wpl", "report-png", "track-csv", "tlog"]) $(id).addEventListener("click", guard(download));
  $("map-select").addEventListener("change", guard((e) => selectMap(e.target.value)));
  $("upload-btn").addEventListener("click", guard(upload));
  $("add-point-btn").addEventListener("click", () => { addPoint(); });
  $("reset-points-btn").addEventListener("click", guard(async () => { await resetPoints(); await redraw(); }));
  $("plan-form").addEventListener("submit", guard(startPlan));   // the Plan button and Enter in any field
  $("cancel-plan-btn").addEventListener("click", guard(cancelPlan));
  $("fly-btn").addEventListener("click", guard(() => fly()));
  $("accept-places-btn").addEventListener("click", guard(acceptPlaces));
  $("stop-btn").addEventListener("click", guard(stopFlight));
  state.health = await api("GET", "/health");
  const h = state.health;
  $("server-info").textContent = `server ${h.version}, ${h.backend} backend, ${h.workers} workers`;
  const algs = await algorithms();   // /openapi.json is public
  $("algorithm").replaceChildren(...algs.map((a) => el("option", { value: a, text: a })));
  await connect();
}

guard(init)();
