// The REST API as the page uses it: the token, JSON and problem+json, downloads with the token.
// Every request sends "Authorization: Bearer <token>" once the token is entered: writes always
// need it, reads too unless the server opens them (GET /health says which).

export const $ = (id) => document.getElementById(id);

export function token() { return $("token").value.trim(); }

// Where the page keeps the token between loads. An operator's token should not outlive the tab
// on a shared console: sessionStorage (this tab only, gone when it closes) unless the operator
// ticks "remember on this device" (localStorage: every tab of this origin, until forgotten).
const TOKEN_KEY = "corridor-token";

export function storedToken() {
  const remembered = localStorage.getItem(TOKEN_KEY);
  return { value: sessionStorage.getItem(TOKEN_KEY) || remembered || "", remembered: remembered !== null };
}

export function keepToken(value, remember) {
  sessionStorage.setItem(TOKEN_KEY, value);
  if (remember) localStorage.setItem(TOKEN_KEY, value); else localStorage.removeItem(TOKEN_KEY);
}

export function forgetToken() {
  sessionStorage.removeItem(TOKEN_KEY);
  localStorage.removeItem(TOKEN_KEY);
}

export function authHeaders() { return token() ? { Authorization: "Bearer " + token() } : {}; }

// An error the API answered: status, the problem document (RFC 9457) and its sentence.
export class ApiError extends Error {
  constructor(method, path, status, body) {
    super(`${method} ${path}: HTTP ${status} ${describe(body)}`);
    this.status = status;
    this.body = body && typeof body === "object" ? body : {};
    this.detail = describe(body);
  }
}

export class NeedsToken extends Error {}

export async function api(method, path, body) {
  const headers = authHeaders();
  if (method !== "GET" && !token()) {
    throw new NeedsToken("enter the API token first (corridor serve printed it; or CORRIDOR_API_TOKEN)");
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
  if (!r.ok) throw new ApiError(method, path, r.status, data);
  return data;
}

// A download link whose file needs the token: fetched with it and saved from a blob (a plain
// link cannot send the header). The href stays the API path (what curl would fetch).
export async function download(ev) {
  ev.preventDefault();
  const a = ev.currentTarget;
  const r = await fetch(a.getAttribute("href"), { headers: authHeaders() });
  if (!r.ok) throw new ApiError("GET", a.getAttribute("href"), r.status, await r.text());
  const url = URL.createObjectURL(await r.blob());
  const tmp = document.createElement("a");
  tmp.href = url; tmp.download = a.dataset.filename || a.getAttribute("download") || "download";
  document.body.appendChild(tmp); tmp.click(); tmp.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

export function describe(data) {
  if (data == null) return "";
  if (typeof data === "string") return data.slice(0, 300);
  const d = data.detail !== undefined ? data.detail : (data.title || data);
  if (Array.isArray(d)) return d.map((e) => `${(e.loc || []).join(".")}: ${e.msg}`).join("; ");
  return typeof d === "string" ? d : JSON.stringify(d);
}

// The request fields a problem names: [{field: "population" | "points.2" | ..., msg}].
// Validation errors carry loc (body.population, body.inspection_points.1); the planner's say
// "start [...] is outside the map", "inspection point 2 [...] lies in an occupied voxel", the
// map's "point 2 [...]" (the index in the mission's fixed points).
export function fieldErrors(err) {
  const out = [];
  for (const e of (err.body && err.body.errors) || []) {
    const loc = (e.loc || []).filter((x) => x !== "body");
    if (!loc.length) continue;
    const [name, i] = loc;
    if (name === "start") out.push({ field: "points.start", msg: e.msg });
    else if (name === "end") out.push({ field: "points.end", msg: e.msg });
    else if (name === "inspection_points") out.push({ field: Number.isInteger(i) ? `points.${i + 1}` : "points", msg: e.msg });
    else out.push({ field: String(name), msg: e.msg });
  }
  const d = err.detail || "";
  const named = /^(start|end|inspection point (\d+)) \[/.exec(d);
  const indexed = /\bpoint (\d+) \[/.exec(d);
  if (!out.length && named) out.push({ field: named[2] ? `points.${named[2]}` : `points.${named[1]}`, msg: d });
  else if (!out.length && indexed) out.push({ field: `points.${indexed[1]}`, msg: d });
  return out;
}

// A Server-Sent Events stream (GET /plans/{id}/events, /flights/{id}/events) followed until it
// is over: the page's one live-update mechanism. Read with fetch because EventSource cannot send
// the Authorization header. on.event(name, data) handles each event in order (awaited: one at a
// time) and returns true when the state is final: the stream is then closed and not reopened.
// A dropped connection or an idle end is reconnected (1 s, doubling to 10 s): the server sends
// the current state first, so nothing is missed. A 401, 403 or 404 ends it with on.error(err).
// Returns stop(), which closes it for good.
export function follow(path, on) {
  const ctl = new AbortController();
  let over = false;
  const stop = () => { over = true; ctl.abort(); };
  (async () => {
    let wait = 1000;
    while (!over) {
      try {
        const r = await fetch(path, { headers: { ...authHeaders(), Accept: "text/event-stream" }, signal: ctl.signal });
        if (!r.ok) {
          const text = await r.text();
          let body = text;
          try { body = JSON.parse(text); } catch (e) { /* not JSON: said as text */ }
          throw new ApiError("GET", path, r.status, body);
        }
        for await (const ev of sseEvents(r.body)) {
          wait = 1000;
          if (over) break;
          if (await on.event(ev.event, ev.data)) { stop(); break; }
        }
      } catch (e) {
        if (over) break;
        if (e instanceof ApiError && [401, 403, 404].includes(e.status)) { stop(); if (on.error) on.error(e); break; }
      }
      if (over) break;
      await new Promise((res) => setTimeout(res, wait));
      wait = Math.min(2 * wait, 10000);
    }
  })();
  return stop;
}

// The events of an SSE body: {event, data} with data parsed as JSON; comments (pings) skipped.
async function* sseEvents(body) {
  const reader = body.pipeThrough(new TextDecoderStream()).getReader();
  let buf = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buf = (buf + value).replace(/\r\n/g, "\n");   // a chunk may end between \r and \n: joined first
    let end;
    while ((end = buf.indexOf("\n\n")) >= 0) {
      const block = buf.slice(0, end);
      buf = buf.slice(end + 2);
      let event = "message";
      const data = [];
      for (const line of block.split("\n")) {
        if (line.startsWith("event:")) event = line.slice(6).trim();
        else if (line.startsWith("data:")) data.push(line.slice(5).replace(/^ /, ""));
      }
      if (data.length) yield { event, data: JSON.parse(data.join("\n")) };
    }
  }
}
