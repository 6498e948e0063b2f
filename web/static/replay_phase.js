// The phase a model infers along the replayed demo, drawn over the replay scrubber (mean line
// and ±2σ band) with its value at the cursor. The trace is computed once on the server
// (GET /api/replay/phase, a background job) and kept here per (demo, model).

import { api } from "./api.js";
import { $, fmt } from "./dom.js";

export class ReplayPhase {
  constructor(modelId) {
    this.modelId = modelId;  // () => the chosen EnBIP model's id, or null
    this.traces = new Map();  // "demo:model" -> trace | {error}
    this.status = null;
    this.canvas = $("replayPhaseTrace");
    this.out = $("replayPhaseOut");
    this.value = null;  // {phase_mean, phase_std} at the cursor, null when there is none
    document.addEventListener("bimanual:replay-status", (ev) => this.follow(ev.detail));
    document.addEventListener("bimanual:phase-model", () => this.follow(this.status));
  }

  /** "demo:<id>:<model>" (filtered by the chosen model) or "run:<id>" (its stored trace). */
  key() {
    const st = this.status;
    if (!st?.active) return null;
    if (st.run_id) return `run:${st.run_id}`;
    const m = this.modelId();
    return st.demo_id && m ? `demo:${st.demo_id}:${m}` : null;
  }

  async follow(st) {
    this.status = st;
    const key = this.key();
    if (key === null) {
      this.show(null, "");
      return;
    }
    const got = this.traces.get(key);
    if (got === undefined) {
      this.traces.set(key, { pending: true });
      this.fetch(key);
    }
    this.render();
  }

  async fetch(key) {
    const [kind, id, modelId] = key.split(":");
    const query = kind === "run" ? "" : `?model_id=${modelId}`;
    for (;;) {
      if (this.key() !== key) { this.traces.delete(key); return; }  // moved on: ask again later
      const a = await api("GET", `/api/replay/phase${query}`, undefined, { quiet: true })
        .catch((err) => ({ status: "failed", error: err.message }));
      if (a.status === "done") { this.traces.set(key, a.trace); break; }
      if (a.status === "failed") { this.traces.set(key, { error: a.error }); break; }
      if (a.source_id !== undefined && String(a.source_id) !== id) { this.traces.delete(key); return; }
      await new Promise((res) => setTimeout(res, 300));
    }
    this.render();
  }

  render() {
    const key = this.key();
    const tr = key === null ? null : this.traces.get(key);
    if (!tr) { this.show(null, ""); return; }
    if (tr.pending) { this.show(null, "phase …"); return; }
    if (tr.error) { this.show(null, "no phase"); this.out.title = tr.error; return; }
    if (!tr.t.length || tr.phase_mean[0] === null) { this.show(null, "no phase"); this.out.title = "a phase-less model"; return; }
    const t = this.status.t;
    let i = 0;
    while (i + 1 < tr.t.length && tr.t[i + 1] <= t) i += 1;
    this.value = { phase_mean: tr.phase_mean[i], phase_std: tr.phase_std[i] };
    this.out.title = this.status.run_id
      ? `phase estimated during run #${this.status.run_id} at ${fmt(t, 2)} s (mean ± 2σ)`
      : `phase inferred by model #${this.modelId()} at ${fmt(t, 2)} s (mean ± 2σ)`;
    this.show(tr, `φ ${fmt(tr.phase_mean[i], 2)} ± ${fmt(2 * tr.phase_std[i], 2)}`);
  }

  show(tr, text) {
    this.out.textContent = text;
    if (!tr) this.value = null;
    this.out.hidden = text === "";
    this.canvas.hidden = !tr;
    if (tr) this.draw(tr);
  }

  /** Mean line and ±2σ band over the time axis of the scrubber (phase 0 at the bottom). */
  draw(tr) {
    const c = this.canvas;
    const w = c.clientWidth || 300;
    const h = c.clientHeight || 24;
    if (c.width !== w) c.width = w;
    if (c.height !== h) c.height = h;
    const g = c.getContext("2d");
    g.clearRect(0, 0, w, h);
    const T = Math.max(tr.t[tr.t.length - 1], 1e-6);
    const pad = 8;  // the range input's thumb half-width: its track starts and ends there
    const x = (t) => pad + ((w - 2 * pad) * t) / T;
    const y = (p) => h - 1 - (h - 2) * Math.min(Math.max(p, 0), 1);
    const step = Math.max(1, Math.floor(tr.t.length / w));
    g.beginPath();
    for (let i = 0; i < tr.t.length; i += step) g.lineTo(x(tr.t[i]), y(tr.phase_mean[i] + 2 * tr.phase_std[i]));
    for (let i = tr.t.length - 1; i >= 0; i -= step) g.lineTo(x(tr.t[i]), y(tr.phase_mean[i] - 2 * tr.phase_std[i]));
    g.closePath();
    g.fillStyle = "rgba(150, 90, 230, 0.25)";
    g.fill();
    g.beginPath();
    for (let i = 0; i < tr.t.length; i += step) g.lineTo(x(tr.t[i]), y(tr.phase_mean[i]));
    g.strokeStyle = "rgb(120, 60, 210)";
    g.lineWidth = 1.5;
    g.stroke();
    const cx = x(Math.min(this.status?.t ?? 0, T));
    g.fillStyle = "#222";
    g.fillRect(cx - 0.75, 0, 1.5, h);
  }
}
