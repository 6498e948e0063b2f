// Virtual 6-DoF space-mouse: two pads, two spring sliders and keyboard bindings.
// Produces a bracket-frame twist [vx, vy, vz, wx, wy, wz] (m/s, rad/s), scaled by the speed slider,
// sent at a steady rate while any input is held and once as zero on release.

// The one definition is sim/teleop.py (PAGE_*); tests/sim/test_teleop.py checks these copies.
export const MAX_LINEAR = 0.08;  // m/s at 100 % speed
export const MAX_ANGULAR = 0.4;  // rad/s at 100 % speed
export const SEND_HZ = 20;

// key -> [axis index, sign]; axes 0..2 linear away/left/up (W/pad-up is "away": screen-up in the
// camera frame, +x in the world frame; see alignment.js), 3..5 roll/pitch/yaw
const KEYS = {
  w: [0, 1], s: [0, -1], a: [1, 1], d: [1, -1], r: [2, 1], f: [2, -1],
  q: [5, 1], e: [5, -1], arrowup: [4, 1], arrowdown: [4, -1], arrowleft: [3, -1], arrowright: [3, 1],
};

const clamp = (x, lo, hi) => Math.min(hi, Math.max(lo, x));
const NON_TEXT_INPUTS = new Set(["range", "checkbox", "radio", "button", "submit"]);
/** True when keys typed at this element are text, not space-mouse commands. */
export const typing = (t) => (t.tagName === "INPUT" && !NON_TEXT_INPUTS.has(t.type))
  || t.tagName === "SELECT" || t.tagName === "TEXTAREA" || t.isContentEditable;

/** A square pad whose knob follows the pointer and springs back to the centre on release. */
class Pad {
  constructor(el, onChange) {
    this.el = el;
    this.knob = el.querySelector(".knob");
    this.onChange = onChange;
    this.value = [0, 0];  // [right, up] in [-1, 1]
    el.addEventListener("pointerdown", (ev) => {
      el.setPointerCapture(ev.pointerId);
      el.classList.add("live");
      this.move(ev);
    });
    el.addEventListener("pointermove", (ev) => { if (el.hasPointerCapture(ev.pointerId)) this.move(ev); });
    const release = () => { el.classList.remove("live"); this.set(0, 0); };
    el.addEventListener("pointerup", release);
    el.addEventListener("pointercancel", release);
    el.addEventListener("lostpointercapture", release);
  }

  move(ev) {
    const r = this.el.getBoundingClientRect();
    const half = r.width / 2 - 15;
    let x = (ev.clientX - r.left - r.width / 2) / half;
    let y = -(ev.clientY - r.top - r.height / 2) / half;
    const n = Math.hypot(x, y);
    if (n > 1) { x /= n; y /= n; }
    this.set(x, y);
  }

  set(x, y) {
    this.value = [x, y];
    const half = this.el.clientWidth / 2 - 15;
    this.knob.style.transform = `translate(${x * half}px, ${-y * half}px)`;
    this.onChange();
  }
}

/** A range input that returns to zero when released. */
function springSlider(el, onChange) {
  el.addEventListener("input", onChange);
  const back = () => { el.value = "0"; onChange(); };
  el.addEventListener("pointerup", back);
  el.addEventListener("pointercancel", back);
  el.addEventListener("change", back);
  el.addEventListener("blur", back);
  el.addEventListener("keyup", back);
}

export class SpaceMouse {
  /**
   * @param {object} opts
   * @param {(v: number[]) => boolean} opts.send  send one twist; false if it could not be sent
   * @param {() => boolean} opts.onActivate  called when input starts; false blocks sending
   * @param {(v: number[]) => void} opts.onTwist  display hook
   * @param {(a: number[]) => number[]} [opts.mapLinear]  linear axes [away, left, up] → bracket
   *   frame (default: as they are, the bracket's own x, y, z)
   */
  constructor({ send, onActivate, onTwist, mapLinear = (a) => a }) {
    this.send = send;
    this.mapLinear = mapLinear;
    this.onActivate = onActivate;
    this.onTwist = onTwist;
    this.keys = new Set();
    this.wasActive = false;
    this.allowed = false;
    this.speedEl = document.getElementById("speed");
    this.zEl = document.getElementById("zSlider");
    this.yawEl = document.getElementById("yawSlider");
    const changed = () => this.tick(false);
    this.trans = new Pad(document.getElementById("padTrans"), changed);
    this.rot = new Pad(document.getElementById("padRot"), changed);
    springSlider(this.zEl, changed);
    springSlider(this.yawEl, changed);
    const speedOut = document.getElementById("speedOut");
    const showSpeed = () => { speedOut.textContent = `${Math.round(this.speedEl.value * 100)} %`; };
    this.speedEl.addEventListener("input", showSpeed);
    showSpeed();
    window.addEventListener("keydown", (ev) => this.key(ev, true));
    window.addEventListener("keyup", (ev) => this.key(ev, false));
    window.addEventListener("blur", () => { this.keys.clear(); this.tick(false); });
    setInterval(() => this.tick(true), 1000 / SEND_HZ);
  }

  key(ev, down) {
    const t = ev.target;
    if (t && typing(t)) return;
    if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const k = ev.key.toLowerCase();
    if (!(k in KEYS)) return;
    ev.preventDefault();
    if (down) this.keys.add(k); else this.keys.delete(k);
    this.tick(false);
  }

  /** Normalised axes in [-1, 1] from pads, sliders and keys. */
  axes() {
    const a = [0, 0, 0, 0, 0, 0];
    const [tx, ty] = this.trans.value;
    const [rx, ry] = this.rot.value;
    a[0] += ty; a[1] -= tx; a[2] += Number(this.zEl.value);
    a[3] += rx; a[4] += ry; a[5] += Number(this.yawEl.value);
    for (const k of this.keys) { const [i, s] = KEYS[k]; a[i] += s; }
    const c = a.map((x) => clamp(x, -1, 1));
    return [...this.mapLinear(c.slice(0, 3)), ...c.slice(3)];
  }

  /** Current scaled twist [m/s, rad/s]. */
  twist() {
    const s = Number(this.speedEl.value);
    const a = this.axes();
    const round = (x) => Math.round(x * 1e5) / 1e5;
    return a.map((x, i) => round(x * s * (i < 3 ? MAX_LINEAR : MAX_ANGULAR)));
  }

  tick(periodic) {
    const v = this.twist();
    const active = v.some((x) => x !== 0);
    if (active && !this.wasActive) this.allowed = this.onActivate();
    this.onTwist(v);
    if (active && this.allowed) {
      if (periodic || !this.wasActive) this.send(v);
    } else if (!active && this.wasActive && this.allowed) {
      this.send([0, 0, 0, 0, 0, 0]);
    }
    this.wasActive = active;
  }
}
