// The page's three plots as pure functions of the state: the 3-D scene (map, mission, paths,
// flown track), the convergence curve and the cross-track error over time. Axis titles are
// {text: ...} objects (plotly ignores plain strings there), every axis says its unit.

/* global Plotly */

// plotly (4.8 MB, ~2-3 s of script evaluation here) is loaded on the first draw, not in the
// page's head: a page that first asks for the API token shows the question at once and never
// evaluates plotly until it has something to draw.
const PLOTLY_URL = "/ui/vendor/plotly.min.js";
let plotlyLoaded = null;
export function loadPlotly() {
  plotlyLoaded ||= new Promise((resolve, reject) => {
    const s = document.createElement("script");
    s.src = PLOTLY_URL;
    s.onload = () => resolve();
    s.onerror = () => { plotlyLoaded = null; reject(new Error(`the page could not load its plotting library (${PLOTLY_URL})`)); };
    document.head.append(s);
  });
  return plotlyLoaded;
}

const CONFIG = { displaylogo: false, responsive: true };
const TITLE = (text) => ({ text, font: { size: 13 }, x: 0.01, xanchor: "left" });  // left: the modebar sits right
export const EYE = { x: -0.6, y: -1.6, z: 1.0 };
const POINT_COLOUR = { start: "#2e7d32", inspection: "#f9a825", end: "#c62828" };

// Plotly's toolbars add several tab stops per plot: keyboard users reach the page's own
// controls without them (the toolbar stays usable with the mouse).
function untab(div) {
  for (const b of document.getElementById(div).querySelectorAll(".modebar-btn, .modebar a")) b.setAttribute("tabindex", "-1");
}

async function react(div, traces, layout) {
  await loadPlotly();
  await Plotly.react(div, traces, layout, CONFIG);
  untab(div);
}

// Axis scaling: true proportions when the map's extents are within 5:1, else each short axis
// stretched to a fifth of the longest and the stretch said in the title.
export function scaling(bounds) {
  const ext = [0, 1, 2].map((i) => Math.max(bounds[1][i] - bounds[0][i], 1e-3));
  const mx = Math.max(...ext);
  if (Math.min(...ext) * 5 >= mx) return { mode: "data", ratio: null, stretch: [1, 1, 1], note: "axes to scale" };
  const r = ext.map((e) => Math.max(e / mx, 0.2));
  const stretch = r.map((v, i) => v / (ext[i] / mx));
  const names = ["x", "y", "z"].filter((_, i) => stretch[i] > 1.01);
  return { mode: "manual", ratio: { x: 2.2 * r[0], y: 2.2 * r[1], z: 2.2 * r[2] }, stretch,
    note: "not to scale: " + names.map((n) => `${n} stretched x${stretch["xyz".indexOf(n)].toFixed(1)}`).join(", ") };
}

export function layout3d(state) {
  const m = state.maps[state.mapId];
  const b = m ? m.bounds : [[0, 0, 0], [1, 1, 1]];
  const sc = scaling(b);
  const axis = (i, name) => ({ title: { text: name }, range: [b[0][i], b[1][i]] });
  return {
    margin: { l: 0, r: 0, t: 30, b: 0 }, title: TITLE(`map, mission and path (map frame, m; ${sc.note})`),
    legend: { x: 0, y: 0.95, bgcolor: "rgba(255,255,255,0.7)" }, uirevision: `${state.mapId}/${state.viewGeneration}`,
    scene: { aspectmode: sc.mode, ...(sc.ratio ? { aspectratio: sc.ratio } : {}),
      xaxis: axis(0, "x east (m)"), yaxis: axis(1, "y north (m)"), zaxis: axis(2, "z up (m)"),
      camera: { eye: { ...EYE }, center: { x: 0, y: 0, z: 0 }, up: { x: 0, y: 0, z: 1 } } },
  };
}

function line3d(pts, name, color, width, dash) {
  return { type: "scatter3d", mode: "lines", name, x: pts.map((p) => p[0]), y: pts.map((p) => p[1]),
    z: pts.map((p) => p[2]), line: { color, width, dash: dash || "solid" } };
}

function walls(v) {
  const c = v.centres;
  return { type: "scatter3d", mode: "markers", name: `walls and floor (${c.length.toLocaleString()} of ` +
      `${v.total_occupied.toLocaleString()} voxels, 1 per ${v.step}\u00b3 block)`,
    x: c.map((p) => p[0]), y: c.map((p) => p[1]), z: c.map((p) => p[2]), hoverinfo: "skip",
    marker: { size: 1.5, color: "#9aa0a6", opacity: 0.25 } };
}

// Every occupied voxel near the path, coloured by its distance to it: what the path avoids.
function surroundings(s) {
  const c = s.centres;
  return { type: "scatter3d", mode: "markers", name: `obstacles within ${s.within_m.toFixed(1)} m of the path (all ${s.total.toLocaleString()})`,
    x: c.map((p) => p[0]), y: c.map((p) => p[1]), z: c.map((p) => p[2]),
    text: s.distance.map((d) => `${d.toFixed(2)} m from the path`), hoverinfo: "text",
    marker: { size: 2.4, color: s.distance, cmin: 0, cmax: s.within_m, colorscale: "YlOrRd", reversescale: true,
      opacity: 0.85 } };
}

// The flown track coloured by its error (cm). Its legend entry is a separate one-colour trace:
// plotly draws a colour array's legend swatch black (and logs "Invalid color specifier").
function flownByError(f) {
  const w = f.window, cm = f.xte.map((e) => 100 * e);
  const top = Math.max(...cm, 0.5);
  return [{ type: "scatter3d", mode: "lines", name: "flown track", showlegend: false, legendgroup: "flown",
    x: w.map((p) => p[0]), y: w.map((p) => p[1]), z: w.map((p) => p[2]),
    text: cm.map((c) => `${f.live ? "off the path" : "cross-track"} ${c.toFixed(1)} cm`), hoverinfo: "text",
    line: { width: 6, color: cm, colorscale: "Viridis", cmin: 0, cmax: top, showscale: true,
      colorbar: { title: { text: "error (cm)" }, len: 0.6, thickness: 14 } } },
  { type: "scatter3d", mode: "lines", name: `flown track (coloured by ${f.live ? "distance to the path" : "cross-track error"})`,
    legendgroup: "flown", x: [w[0][0]], y: [w[0][1]], z: [w[0][2]], line: { color: "#21918c", width: 6 }, hoverinfo: "skip" }];
}

function places3d(places) {
  const xs = [], ys = [], zs = [], text = [];
  for (const p of places) {
    for (const q of [p.start, p.end].filter(Array.isArray)) {
      xs.push(q[0]); ys.push(q[1]); zs.push(q[2]);
      text.push(`segment ${p.segment}: clearance ${(+p.clearance_m).toFixed(2)} m < ${(+p.required_m).toFixed(2)} m`);
    }
    xs.push(null); ys.push(null); zs.push(null); text.push("");
  }
  return { type: "scatter3d", mode: "lines+markers", name: "narrow places", x: xs, y: ys, z: zs, text, hoverinfo: "text",
    line: { color: "#d50000", width: 10 }, marker: { size: 6, color: "#d50000", symbol: "x" } };
}

export function traces3d(state) {
  const out = [];
  if (state.voxels && state.voxels.centres.length) out.push(walls(state.voxels));
  if (state.surroundings && state.surroundings.centres.length) out.push(surroundings(state.surroundings));
  if (state.reference) out.push(line3d(state.reference.legs.flatMap((l) => l.path), "grid reference path", "#8e24aa", 3, "dash"));
  if (state.plan && state.plan.result) out.push(line3d(state.plan.result.waypoints, "planned path", "#1f6feb", 5));
  if (state.places && state.places.length) out.push(places3d(state.places));
  if (state.flownErr && state.flownErr.window.length) out.push(...flownByError(state.flownErr));
  else if (state.flown && state.flown.length) out.push(line3d(state.flown, "flown track", "#e65100", 4));
  for (const kind of ["start", "inspection", "end"]) {
    const ps = state.points.filter((p) => p.kind === kind);
    if (!ps.length) continue;
    out.push({ type: "scatter3d", mode: "markers+text", name: kind === "inspection" ? "inspection points" : kind,
      x: ps.map((p) => p.xyz[0]), y: ps.map((p) => p.xyz[1]), z: ps.map((p) => p.xyz[2]),
      text: ps.map((p) => p.label), textposition: "top center",
      marker: { size: 5, color: POINT_COLOUR[kind], symbol: kind === "inspection" ? "diamond" : "circle" } });
  }
  return out;
}

// A new map (or a new view of it) puts the camera back where the layout says: plotly keeps a
// camera the operator turned even across a changed uirevision, so it is set explicitly once.
let framed = null;
export async function draw3d(state) {
  const lay = layout3d(state);
  await react("scene3d", traces3d(state), lay);
  if (framed !== lay.uirevision) {
    framed = lay.uirevision;
    await Plotly.relayout("scene3d", { "scene.camera": lay.scene.camera });
  }
}

export function drawConvergence(conv, final) {
  let traces = [{ x: conv.x, y: conv.y, mode: "lines+markers", name: "live best cost", marker: { size: 4 },
    line: { color: "#1f6feb" } }];
  let xaxis = { title: { text: "progress (%)" } };
  if (final && final.length) {
    traces = [{ x: final.map((_, i) => i + 1), y: final, mode: "lines", name: "best cost per iteration", line: { color: "#1f6feb" } }];
    xaxis = { title: { text: "iteration (count)" } };
  }
  return react("convergence", traces, { title: TITLE("convergence"), margin: { l: 60, r: 10, t: 35, b: 45 }, modebar: { orientation: "v" },
    xaxis, yaxis: { title: { text: "cost F (dimensionless, log)" }, type: "log" }, showlegend: false });
}

// The error axis' top (cm): scaled to the errors, stretched to the threshold only when it is
// within twice the largest error (as flight/report.py's picture: error_axis_top_cm)
export function errorAxisTop(maxCm, thrCm) {
  let top = Math.max(maxCm, 0.5);
  if (thrCm != null && thrCm <= 2 * top) top = Math.max(top, thrCm);
  return 1.12 * top;
}

// s: a GET /flights/{id}/series answer (live: distance to the planned path; complete: the report's)
export function drawXte(s, labelOf) {
  const thr = s.threshold_m != null ? 100 * s.threshold_m : null;
  const cm = s.xte.map((e) => 100 * e);
  const top = errorAxisTop(cm.length ? Math.max(...cm) : 0, thr);
  const tMax = s.t.length ? s.t[s.t.length - 1] : 1;
  const shapes = [], notes = [];
  if (thr != null && thr <= top) shapes.push({ type: "line", xref: "x", yref: "y", x0: s.t[0] || 0, x1: tMax, y0: thr, y1: thr,
    line: { color: "#c62828", dash: "dash" } });
  else if (thr != null) notes.push({ xref: "paper", yref: "paper", x: 1, y: 1, xanchor: "right", yanchor: "top", showarrow: false,
    text: `threshold ${thr.toFixed(0)} cm (above this axis)`, font: { color: "#c62828", size: 11 } });
  const marks = (s.inspection || []).filter((p) => p.t_closest_s != null);
  for (const p of marks) shapes.push({ type: "line", xref: "x", yref: "paper", x0: p.t_closest_s, x1: p.t_closest_s, y0: 0, y1: 1,
    line: { color: "#f9a825", width: 1 } });
  const traces = [{ x: s.t, y: cm, mode: "lines", name: "cross-track error", line: { color: "#e65100" } },
    { x: marks.map((p) => p.t_closest_s), y: marks.map((p) => Math.min(100 * p.closest_3d_m, 0.95 * top)), mode: "markers+text",
      name: "points", text: marks.map((p) => labelOf(p)), textposition: "top center",
      marker: { color: "#f9a825", size: 8, symbol: "diamond" } }];
  const what = s.complete ? "cross-track error" : "live: distance to the planned path";
  return react("xte", traces, { title: TITLE(`${what} (target < ${thr != null ? thr.toFixed(0) : "-"} cm)`),
    margin: { l: 60, r: 10, t: 35, b: 45 }, modebar: { orientation: "v" }, xaxis: { title: { text: "t since arming (s)" } },
    yaxis: { title: { text: "XTE (cm)" }, range: [0, top] }, shapes, annotations: notes, showlegend: false });
}

export function clearXte() { return react("xte", [], { title: TITLE("cross-track error (cm) over time (s)"), modebar: { orientation: "v" },
  margin: { l: 60, r: 10, t: 35, b: 45 }, xaxis: { title: { text: "t since arming (s)" } },
  yaxis: { title: { text: "XTE (cm)" } } }); }
