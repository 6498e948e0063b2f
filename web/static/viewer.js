// The 3D view's frame: viser through the same origin. Its client derives the websocket URL from
// the page URL; we pass it explicitly so the sub-path and a trailing slash can never confuse it.
// The URL carries this page's secret view key (from the control `hello`): the server lets a gizmo
// drag through only from the driver's own 3D view. Without a key the view is watch-only.
//
// A load that failed (the proxy answered 5xx: the internal viser server was busy or restarting)
// is retried with a growing delay, and the header says so, instead of leaving a blank view.

const $ = (id) => document.getElementById(id);
export const RETRY_FIRST_S = 1;
export const RETRY_MAX_S = 8;

export class ViewerFrame {
  /** @param {() => boolean} paused  is the 3D view paused (then it is not mounted) */
  constructor(paused) {
    this.paused = paused;
    this.el = $("viser");
    this.status = $("viewStatus");
    this.key = undefined;  // undefined: never mounted; null: watch-only; string: the view key
    this.fallback = null;
    this.retry = null;
    this.delayS = RETRY_FIRST_S;
    this.failedLoads = 0;  // loads the proxy answered with an error (for tests)
    this.mounts = 0;  // times the frame was pointed at the view (for tests)
    this.el.addEventListener("load", () => this.checkLoad());
  }

  /** Mount with ``viewKey`` (null: watch-only); ``again`` mounts even with the same key. */
  mount(viewKey, { again = false } = {}) {
    if (this.key === viewKey && !again) return;
    this.key = viewKey;
    clearTimeout(this.fallback);
    clearTimeout(this.retry);
    if (this.paused()) return;  // no-GPU mode: not drawn until resumed
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const query = viewKey ? `?view_key=${encodeURIComponent(viewKey)}` : "";
    const ws = encodeURIComponent(`${proto}//${location.host}/viser/${query}`);
    this.el.src = `/viser/?websocket=${ws}&hideViserLogo`;
    this.mounts += 1;
  }

  /** Mount watch-only after ``ms`` unless a key came first (a slow control `hello`). */
  mountLater(ms) {
    this.fallback = setTimeout(() => { if (this.key === undefined) this.mount(null); }, ms);
  }

  /** The HTTP status of the frame's document (0 when unknown or not loaded from /viser/). */
  loadStatus() {
    try {
      const w = this.el.contentWindow;
      if (!w || !w.location.pathname.startsWith("/viser")) return 0;
      const nav = w.performance.getEntriesByType("navigation")[0];
      return Number(nav?.responseStatus ?? 0);
    } catch { return 0; }
  }

  checkLoad() {
    const code = this.loadStatus();
    if (code < 500) {
      if (code >= 200) { this.delayS = RETRY_FIRST_S; this.status.hidden = true; }
      return;
    }
    this.failedLoads += 1;
    const wait = this.delayS;
    this.delayS = Math.min(2 * this.delayS, RETRY_MAX_S);
    this.status.hidden = false;
    this.status.textContent = `3D view did not load (HTTP ${code}): retrying in ${wait} s`;
    clearTimeout(this.retry);
    this.retry = setTimeout(() => {
      if (this.key !== undefined) this.mount(this.key, { again: true });
    }, wait * 1000);
  }
}
