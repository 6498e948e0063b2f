// Alignment aids: camera presets (buttons, keys 1–5), the bracket-to-peg offset readout, and the
// frame pad and key input is read in (camera: screen-right moves the bracket screen-right; world).

import { api, toast } from "./api.js";
import { Freshness } from "./fresh.js";
import { typing } from "./spacemouse.js";

const $ = (id) => document.getElementById(id);
export const PRESET_KEYS = { 1: "start", 2: "top", 3: "front", 4: "side", 5: "follow" };
const CAMERA_POLL_MS = 1000;

/** Rotate world vector v (3) into the frame of unit quaternion q = [w, x, y, z]: R(q)ᵀ v. */
export function toBody(q, v) {
  const [w, x, y, z] = q;
  const R = [
    [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
    [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
    [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ];
  return [0, 1, 2].map((j) => R[0][j] * v[0] + R[1][j] * v[1] + R[2][j] * v[2]);
}


export class Alignment {
  /** @param {() => object|null} frameOf  the latest telemetry frame */
  constructor(frameOf) {
    this.frameOf = frameOf;
    this.right = [1, 0];  // world xy of screen-right in the 3D view (server's answer)
    this.preset = "start";
    this.fresh = new Freshness();  // a stale poll would put back the old camera's axes
    this.frameEl = $("axesFrame");
    for (const b of document.querySelectorAll("[data-camera]")) {
      b.addEventListener("click", () => this.setPreset(b.dataset.camera));
    }
    window.addEventListener("keydown", (ev) => {
      if (ev.repeat || ev.ctrlKey || ev.metaKey || ev.altKey || (ev.target && typing(ev.target))) return;
      const preset = PRESET_KEYS[ev.key];
      if (!preset) return;
      ev.preventDefault();
      this.setPreset(preset);
    });
    this.poll();
    setInterval(() => { if (!document.hidden) this.poll(); }, CAMERA_POLL_MS);
  }

  get frame() { return this.frameEl.value; }  // "camera" | "world" | "bracket"

  async setPreset(preset) {
    const r = await this.fresh.change(() => api("PUT", "/api/view/camera", { preset }).catch(() => null));
    if (r) { this.take(r); if (!r.live) toast(`Camera: ${preset} (the 3D view is not running)`); }
  }

  async poll() {
    const r = await this.fresh.poll(() => api("GET", "/api/view/camera", undefined, { quiet: true }).catch(() => null));
    if (r) this.take(r);
  }

  take(r) {
    this.right = r.screen_right;
    this.preset = r.preset;
    for (const b of document.querySelectorAll("[data-camera]")) b.classList.toggle("active", b.dataset.camera === r.preset);
  }

  /**
   * Linear input axes a = [away, left, up] (each in [-1, 1]; "away" is pad-up / W) → bracket
   * frame, through the camera's screen axes (or world: away = +x, left = +y; or the bracket's
   * own x, y, z), then scaled so no component exceeds 1.
   */
  mapLinear(a) {
    if (this.frame === "bracket") return a;  // the bracket's own axes: away = x_b, left = y_b
    const f = this.frameOf();
    const q = Array.isArray(f?.bracket) && f.bracket.length === 7 ? f.bracket.slice(3) : [1, 0, 0, 0];
    let away = [1, 0];
    let left = [0, 1];
    if (this.frame === "camera") {
      const [rx, ry] = this.right;
      left = [-rx, -ry];
      away = [-ry, rx];  // ẑ × right
    }
    const v = [a[0] * away[0] + a[1] * left[0], a[0] * away[1] + a[1] * left[1], a[2]];
    const b = toBody(q, v);
    const m = Math.max(1, ...b.map(Math.abs));
    return b.map((x) => x / m);
  }

  /** The offset readout (over the 3D view) for one frame. */
  render(f) {
    const el = $("offsetOut");
    const a = f?.alignment;
    if (!a) { el.textContent = "offset –"; el.dataset.state = ""; return; }
    const mm = (x) => `${x >= 0 ? "+" : "−"}${Math.abs(x).toFixed(1)}`;
    el.textContent = `Δx ${mm(a.x_mm)} Δy ${mm(a.y_mm)} z ${a.z_mm.toFixed(1)} mm · yaw ${mm(a.yaw_deg)}°`;
    el.dataset.state = f.inserted ? "seated" : a.aligned ? "aligned" : "";
    el.title = a.aligned ? `every grommet within ±${a.clearance_mm} mm of its peg: go down`
      : `bring every grommet within ±${a.clearance_mm} mm of its peg (x, y, yaw)`;
  }
}
