// Live monitoring plots (uPlot): phase mean ± 2σ over time, the current phase distribution,
// and wrist force magnitudes over time. Data is pushed per telemetry frame; drawing is throttled.

/* global uPlot */

const WINDOW_S = 30;
const MAX_POINTS = 3000;
const ARM_COLORS = ["#e6503c", "#3c78e6", "#3cb45a"];

/** Ticks at 0, half and full scale: readable on short plots whatever the magnitude. */
const threeSplits = (u, axisIdx) => {
  const sc = u.scales[u.axes[axisIdx].scale ?? "y"];
  return [sc.min, (sc.min + sc.max) / 2, sc.max];
};
const compact = (_u, vals) => vals.map((v) => (Math.abs(v) >= 100 ? v.toFixed(0) : Number(v.toPrecision(2)).toString()));

function widthOf(el) { return Math.max(el.clientWidth, 340); }

/** Fixed-length ring of columns for uPlot (x first). */
class Columns {
  constructor(n) { this.cols = Array.from({ length: n }, () => []); }
  push(row) {
    row.forEach((v, i) => this.cols[i].push(v));
    if (this.cols[0].length > MAX_POINTS) this.cols.forEach((c) => c.splice(0, c.length - MAX_POINTS));
  }
  clear() { this.cols.forEach((c) => { c.length = 0; }); }
  get length() { return this.cols[0].length; }
}

function timeScale(cols, paused, view) {
  const x = cols.cols[0];
  if (!x.length) return [0, WINDOW_S];
  const end = paused ? view : x[x.length - 1];
  return [Math.max(end - WINDOW_S, x[0]), Math.max(end, x[0] + 1)];
}

const SHADE = { push: "#f0a23c55", obstruct: "#d6454533" };

/** Shade the x-intervals [t0, t1] of `spans` (kind → list) behind the series, clipped to the
 * plotting area: a span still open after the phase trace ended (a run stopped with the
 * obstruction in place) reaches past the last sample and must not paint over the axes. */
function shadeSpans(u, spans) {
  const { left, top, width, height } = u.bbox;
  const ctx = u.ctx;
  ctx.save();
  ctx.beginPath();
  ctx.rect(left, top, width, height);
  ctx.clip();
  for (const [kind, list] of Object.entries(spans)) {
    ctx.fillStyle = SHADE[kind];
    for (const [t0, t1] of list) {
      const x0 = Math.max(u.valToPos(t0, "x", true), left);
      const x1 = Math.min(u.valToPos(t1, "x", true), left + width);
      if (x1 > x0) ctx.fillRect(x0, top, x1 - x0, height);
    }
  }
  ctx.restore();
}

export class PhasePlot {
  constructor(el) {
    this.el = el;
    this.data = new Columns(5);  // t, mean, mean+2σ, mean-2σ, reference (null: none)
    this.spans = { push: [], obstruct: [] };  // [t0, t1] sim-time intervals of disturbances
    this.paused = false;
    this.pausedAt = 0;
    this.points = 0;  // frames with a phase estimate (for tests / readouts)
    this.plot = new uPlot({
      width: widthOf(el), height: 170,
      scales: { x: { time: false, range: () => timeScale(this.data, this.paused, this.pausedAt) },
        y: { range: [-0.05, 1.05] } },
      axes: [{ label: "t [s]" }, { label: "phase" }],
      series: [{}, { label: "mean", stroke: "#2f6fdb", width: 2 },
        { label: "+2σ", stroke: "#2f6fdb55" }, { label: "−2σ", stroke: "#2f6fdb55" },
        { label: "reference", stroke: "#e08a1e", width: 1.5, dash: [6, 4] }],
      bands: [{ series: [2, 3], fill: "#2f6fdb22" }],
      legend: { show: false },
      hooks: { drawClear: [(u) => shadeSpans(u, this.spans)] },
    }, this.data.cols, el);
  }

  /** Record which disturbances act at sim time t (frames arrive in time order). */
  mark(t, active) {
    for (const kind of Object.keys(this.spans)) {
      const list = this.spans[kind];
      const last = list[list.length - 1];
      if (!active[kind]) { if (last) last.open = false; continue; }
      if (last && last.open) last[1] = t;
      else { const span = [t, t]; span.open = true; list.push(span); }
      const x = this.data.cols[0];
      if (x.length && list[0][1] < x[0]) list.shift();  // scrolled out of the data window
    }
  }

  /** One frame: phase estimate, its variance and the phase the policy's control was read at
   * (learning/pacer.py: it runs ahead of a stalled estimate and stops while the robot is held). */
  push(t, mean, variance, reference) {
    if (mean === null || mean === undefined || !Number.isFinite(mean)) return;
    const sd = Math.sqrt(Math.max(variance ?? 0, 0));
    const ref = Number.isFinite(reference) ? reference : null;
    this.data.push([t, mean, mean + 2 * sd, mean - 2 * sd, ref]);
    this.points += 1;
  }

  togglePause() {
    this.paused = !this.paused;
    const x = this.data.cols[0];
    this.pausedAt = x.length ? x[x.length - 1] : 0;
    return this.paused;
  }

  clear() { this.data.clear(); this.points = 0; this.spans = { push: [], obstruct: [] }; }
  draw() { if (!this.paused) this.plot.setData(this.data.cols); }
  resize() { this.plot.setSize({ width: widthOf(this.el), height: 170 }); }
}

export class PhaseDistPlot {
  constructor(el) {
    this.el = el;
    this.x = Array.from({ length: 121 }, (_, i) => -0.1 + i * 0.01);
    this.y = this.x.map(() => 0);
    this.plot = new uPlot({
      width: widthOf(el), height: 160,
      scales: { x: { time: false, range: [-0.1, 1.1] }, y: { range: (_u, _lo, hi) => [0, Math.max(hi * 1.05, 1)] } },
      axes: [{ label: "phase" }, { label: "density", size: 56, splits: threeSplits, values: compact }],
      series: [{}, { label: "p(phase)", stroke: "#2f6fdb", fill: "#2f6fdb33", width: 2 }],
      legend: { show: false },
    }, [this.x, this.y], el);
  }

  set(mean, variance) {
    if (mean === null || mean === undefined || !Number.isFinite(mean)) {
      this.y = this.x.map(() => 0);
      return;
    }
    const v = Math.max(variance ?? 0, 1e-6);
    const k = 1 / Math.sqrt(2 * Math.PI * v);
    this.y = this.x.map((p) => k * Math.exp(-((p - mean) ** 2) / (2 * v)));
  }

  draw() { this.plot.setData([this.x, this.y]); }
  resize() { this.plot.setSize({ width: widthOf(this.el), height: 160 }); }
}

export class WrenchPlot {
  constructor(el, arms) {
    this.el = el;
    this.arms = arms;
    this.data = new Columns(1 + arms.length);
    this.plot = new uPlot({
      width: widthOf(el), height: 150,
      scales: { x: { time: false, range: () => timeScale(this.data, false, 0) },
        y: { range: (_u, _lo, hi) => [0, Math.max((hi ?? 0) * 1.1, 5)] } },
      axes: [{ label: "t [s]" }, { label: "|F| [N]", splits: threeSplits, values: compact }],
      series: [{}, ...arms.map((a, i) => ({ label: a, stroke: ARM_COLORS[i % ARM_COLORS.length], width: 1.5 }))],
      legend: { live: false },
    }, this.data.cols, el);
  }

  push(t, wrench) {
    if (!Array.isArray(wrench) || wrench.length !== this.arms.length) return;
    const mags = wrench.map((w) => (Array.isArray(w) && w.every((x) => x !== null)
      ? Math.hypot(w[0], w[1], w[2]) : null));
    this.data.push([t, ...mags]);
  }

  clear() { this.data.clear(); }
  draw() { this.plot.setData(this.data.cols); }
  resize() { this.plot.setSize({ width: widthOf(this.el), height: 150 }); }
}
