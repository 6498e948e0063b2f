// The 3D view's quality setting: full, low (a third of the resolution in each direction, scaled
// up, its drawing throttled to LOW_FPS) or paused (not drawn at all), so that without a GPU
// (software WebGL draws on the page's own thread) the page's controls stay responsive.
// Software WebGL is detected from the renderer's name: the page then starts at low unless a
// quality was chosen before, and suggests low while full is chosen.

const $ = (id) => document.getElementById(id);
export const LOW_FPS = 2;
const SOFTWARE = /swiftshader|llvmpipe|softpipe|software|basic render|mesa offscreen/i;
const STORE_KEY = "bimanual.view3d";

/** The WebGL renderer's name, e.g. "ANGLE (Google, Vulkan 1.3.0 (SwiftShader Device ...))". */
export function rendererName() {
  try {
    const gl = document.createElement("canvas").getContext("webgl");
    if (!gl) return "no WebGL";
    const ext = gl.getExtension("WEBGL_debug_renderer_info");
    return String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  } catch { return "unknown"; }
}

export class ViewQuality {
  /** @param {() => void} remount  mount the 3D view again (after a pause) */
  constructor(remount) {
    this.remount = remount;
    this.el = $("view3d");
    this.renderer = rendererName();
    this.software = SOFTWARE.test(this.renderer);
    this.drawn = 0;  // animation frames the 3D view drew (for the bench and tests)
    const saved = localStorage.getItem(STORE_KEY);
    if (saved && [...this.el.options].some((o) => o.value === saved)) this.el.value = saved;
    // No GPU and no choice made yet: start light. Full software 3D held the page's thread for
    // up to 5 s at a time, long enough to miss the driver seat's heartbeat (server/heartbeat.py)
    // and the websockets' pings: the seat was lost mid-run (2026-12-18). Not stored, so a later
    // visit with a GPU gets full; choosing full here is remembered (and the hint shows).
    else if (this.software) this.el.value = "low";
    this.el.addEventListener("change", () => this.set(this.el.value));
    $("viser").addEventListener("load", () => this.hook());
    const hint = $("gpuHint");
    hint.hidden = !(this.software && this.el.value === "full");
    hint.title = `WebGL renderer: ${this.renderer}`;
    $("gpuHintUse").addEventListener("click", () => { this.set("low"); });
    this.apply();
  }

  get mode() { return this.el.value; }

  /** The server runs no 3D view (`bimanual serve --no-ui`): nothing to make lighter. */
  viewAbsent() {
    $("gpuHint").hidden = true;
    this.el.disabled = true;
    this.el.title = "No 3D view: this server runs without it (--no-ui)";
  }

  set(mode) {
    this.el.value = mode;
    localStorage.setItem(STORE_KEY, mode);
    $("gpuHint").hidden = true;
    this.apply();
  }

  apply() {
    const paused = this.mode === "paused";
    document.body.classList.toggle("view-paused", paused);
    document.body.classList.toggle("view-low", this.mode === "low");
    const frame = $("viser");
    if (paused) { if (frame.src !== "about:blank") frame.src = "about:blank"; }
    else if (!frame.src || frame.src === "about:blank") this.remount();
    this.hook();
  }

  /** Wrap the 3D view's requestAnimationFrame: count frames and, in low mode, throttle them;
   * in low mode the view's own panels and notifications are zoomed back to their normal size. */
  hook() {
    // The frame may be mid-navigation (a remount: its new document has no <head> yet), blank,
    // or not an HTML page: then there is nothing to hook now; its load event calls this again.
    let w, doc;
    try {
      w = $("viser").contentWindow;
      if (!w || !w.requestAnimationFrame || w.location.href === "about:blank") return;
      doc = w.document;
    } catch { return; }
    if (!doc?.head) return;
    let style = doc.getElementById("bimanual-low");
    if (!style) {
      style = doc.createElement("style");
      style.id = "bimanual-low";
      doc.head.appendChild(style);
    }
    style.textContent = this.mode === "low"
      ? ".mantine-Notifications-root, .mantine-Paper-root { zoom: 0.3334; }" : "";
    if (!w.__bimanualRaf) w.__bimanualRaf = w.requestAnimationFrame.bind(w);
    const raf = w.__bimanualRaf;
    const low = this.mode === "low";
    w.requestAnimationFrame = (cb) => {
      const run = (t) => { this.drawn += 1; cb(t); };
      if (!low) return raf(run);
      return w.setTimeout(() => raf(run), 1000 / LOW_FPS);
    };
  }
}
