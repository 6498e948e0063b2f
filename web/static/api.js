// REST calls, toasts and self-reconnecting websockets. Everything talks to the page's own origin.

const toastBox = () => document.getElementById("toasts");

/** Show a short message; kind is "info" | "error" | "ok". */
export function toast(message, kind = "info", ms = kind === "error" ? 7000 : 3500) {
  const el = document.createElement("div");
  el.className = `toast ${kind}`;
  el.setAttribute("role", kind === "error" ? "alert" : "status");
  el.textContent = message;
  toastBox().appendChild(el);
  // Keep the stack short: the oldest message goes first.
  while (toastBox().children.length > 5) toastBox().firstChild.remove();
  setTimeout(() => el.remove(), ms);
  return el;
}

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.name = "ApiError";
    this.status = status;
  }
}

function errorText(status, body) {
  if (body && typeof body === "object") {
    const d = body.detail ?? body.message ?? body.error;
    if (typeof d === "string") return d;
    if (Array.isArray(d)) return d.map((x) => x.msg ?? JSON.stringify(x)).join("; ");
    if (d) return JSON.stringify(d);
  }
  return typeof body === "string" && body ? body.slice(0, 200) : `HTTP ${status}`;
}

// This page's secret seat key (its control hello's view_key): while someone drives, the server
// lets only the driver's requests change the session (server/seat_gate.py).
let seatKey = null;
/** Send `key` as X-Bimanual-Seat on every later request (null: none). */
export function setSeatKey(key) { seatKey = key || null; }

/** `headers` plus this page's seat key when it has one. */
export function withSeat(headers = {}) {
  return seatKey ? { ...headers, "X-Bimanual-Seat": seatKey } : headers;
}

/** JSON request; on failure shows a toast (unless quiet) and throws ApiError. */
export async function api(method, path, body = undefined, { quiet = false } = {}) {
  let resp;
  const headers = withSeat(body === undefined ? {} : { "Content-Type": "application/json" });
  try {
    resp = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (err) {
    const e = new ApiError(0, `server unreachable (${err.message})`);
    if (!quiet) toast(`${method} ${path}: ${e.message}`, "error");
    throw e;
  }
  const text = await resp.text();
  let data = text;
  try { data = text ? JSON.parse(text) : null; } catch { /* plain text */ }
  if (!resp.ok) {
    const e = new ApiError(resp.status, errorText(resp.status, data));
    if (!quiet) toast(e.message, "error");
    throw e;
  }
  return data;
}

/** POST a file's bytes to `path` (`?name=` tells the server what to call it in messages). */
export async function upload(path, file) {
  const resp = await fetch(`${path}?name=${encodeURIComponent(file.name)}`, {
    method: "POST", headers: withSeat({ "Content-Type": "application/octet-stream" }), body: file,
  }).catch((err) => { throw new ApiError(0, `server unreachable (${err.message})`); });
  const text = await resp.text();
  let data = text;
  try { data = text ? JSON.parse(text) : null; } catch { /* plain text */ }
  if (!resp.ok) throw new ApiError(resp.status, errorText(resp.status, data));
  return data;
}

/** Save `blob` as a download named `name`. */
export function saveBlob(blob, name) {
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob);
  a.download = name;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

/** Accept either a bare list or {items|demos|models|runs: [...]} from list endpoints. */
export function asList(data, key) {
  if (Array.isArray(data)) return data;
  if (data && Array.isArray(data[key])) return data[key];
  if (data && Array.isArray(data.items)) return data.items;
  return [];
}

export function wsUrl(path) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}${path}`;
}

/**
 * A websocket that reconnects with back-off. onMessage gets parsed JSON; onState(open: bool).
 * send() drops messages while disconnected (commands are only meaningful live).
 */
export class LiveSocket {
  constructor(path, { onMessage, onState = () => {} }) {
    this.path = path;
    this.onMessage = onMessage;
    this.onState = onState;
    this.delay = 250;
    this.ws = null;
    this.closed = false;
    this.connect();
  }

  connect() {
    if (this.closed) return;
    const ws = new WebSocket(wsUrl(this.path));
    this.ws = ws;
    ws.onopen = () => { this.delay = 250; this.onState(true); };
    ws.onmessage = (ev) => {
      let msg;
      try { msg = JSON.parse(ev.data); } catch { return; }
      this.onMessage(msg);
    };
    ws.onclose = () => {
      this.onState(false);
      if (this.closed) return;
      setTimeout(() => this.connect(), this.delay);
      this.delay = Math.min(this.delay * 2, 4000);
    };
    ws.onerror = () => ws.close();
  }

  get open() { return this.ws !== null && this.ws.readyState === WebSocket.OPEN; }

  send(obj) {
    if (!this.open) return false;
    this.ws.send(JSON.stringify(obj));
    return true;
  }

  close() { this.closed = true; if (this.ws) this.ws.close(); }
}
