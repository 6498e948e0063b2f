// Recording, demo list and learning panels: REST calls and their tables.

import { api, asList, toast } from "./api.js";
import { typing } from "./spacemouse.js";

const $ = (id) => document.getElementById(id);
const fmt = (x, d = 1) => (x === null || x === undefined ? "–" : Number(x).toFixed(d));

/** m:ss.s of a duration [s]. */
const clock = (s) => { const x = Math.max(Number(s) || 0, 0); return `${Math.floor(x / 60)}:${(x % 60).toFixed(1).padStart(4, "0")}`; };

function cell(tr, content) {
  const td = document.createElement("td");
  if (content instanceof Node) td.appendChild(content); else td.textContent = content;
  tr.appendChild(td);
  return td;
}

function button(label, title, onClick) {
  const b = document.createElement("button");
  b.type = "button";
  b.textContent = label;
  b.title = title;
  b.addEventListener("click", onClick);
  return b;
}

export class RecordPanel {
  constructor({ onDemos }) {
    this.onDemos = onDemos;
    this.recording = false;
    this.demos = [];
    const actions = { start: () => this.start(), stop: () => this.stop(), discard: () => this.discard(),
      reset: () => $("reset").click() };
    for (const b of document.querySelectorAll("[data-rec]")) b.addEventListener("click", actions[b.dataset.rec]);
    $("demosRefresh").addEventListener("click", () => this.refresh());
    window.addEventListener("keydown", (ev) => this.key(ev));
    // Space on a focused button would also click it (on key-up): the key is ours.
    window.addEventListener("keyup", (ev) => { if (ev.key === " " && !typing(ev.target)) ev.preventDefault(); });
  }

  /** Space: record / stop and save; X: discard; N: reset (next start pose). */
  key(ev) {
    const t = ev.target;
    if (ev.repeat || ev.ctrlKey || ev.metaKey || ev.altKey || (t && typing(t))) return;
    const k = ev.key.toLowerCase();
    const which = k === " " ? (this.recording ? "stop" : "start") : { x: "discard", n: "reset" }[k];
    if (!which) return;
    ev.preventDefault();
    const b = document.querySelector(`[data-rec=${which}]`);
    if (b && !b.disabled) b.click();
  }

  async start() {
    const operator = $("operator").value.trim();
    await api("POST", "/api/recording/start", operator ? { operator } : {}).catch(() => null);
  }

  async stop() {
    const rec = await api("POST", "/api/recording/stop").catch(() => null);
    if (rec) toast(`Saved demo #${rec.id}: ${rec.n_samples} samples, ${fmt(rec.duration_s, 2)} s`, "ok");
    await this.refresh();
  }

  async discard() {
    await api("POST", "/api/recording/discard").catch(() => null);
    toast("Recording discarded");
  }

  /** Reflect a telemetry frame: REC status, sample count and length. */
  update(frame) {
    const rec = Boolean(frame.recording);
    if (rec !== this.recording) {
      this.recording = rec;
      for (const b of document.querySelectorAll("[data-rec=start]")) b.disabled = rec;
      for (const b of document.querySelectorAll("[data-rec=stop], [data-rec=discard]")) b.disabled = !rec;
    }
    const s = $("recStatus");
    s.classList.toggle("rec", rec);
    s.textContent = rec
      ? `● REC  ${fmt(frame.rec_duration, 1)} s · ${frame.n_samples} samples`
      : "not recording";
    const pill = $("recPill");  // the header's indicator, whatever the tab
    pill.dataset.state = rec ? "rec" : "";
    pill.textContent = rec ? `● REC ${clock(frame.rec_duration)}` : "not recording";
  }

  async refresh() {
    const data = await api("GET", "/api/demos", undefined, { quiet: true }).catch(() => null);
    if (data === null) return;
    this.demos = asList(data, "demos");
    this.render();
    this.onDemos(this.demos);
  }

  render() {
    const body = $("demoTable").querySelector("tbody");
    body.replaceChildren();
    if (!this.demos.length) {
      const tr = document.createElement("tr");
      cell(tr, "no demos yet").colSpan = 7;
      body.appendChild(tr);
    }
    for (const d of this.demos) {
      const tr = document.createElement("tr");
      tr.dataset.id = d.id;
      cell(tr, String(d.id));
      cell(tr, `${fmt(d.duration_s, 1)} s`);
      cell(tr, String(d.n_samples));
      cell(tr, d.mode ?? "–");
      cell(tr, d.operator ?? "–");
      const ok = document.createElement("input");
      ok.type = "checkbox";
      ok.checked = Boolean(d.success);
      ok.title = "Mark as successful";
      ok.addEventListener("change", async () => {
        const r = await api("PATCH", `/api/demos/${d.id}`, { success: ok.checked }).catch(() => null);
        if (r === null) { ok.checked = !ok.checked; return; }
        d.success = Boolean(r.success);
        this.onDemos(this.demos);  // the Learn picker follows the new mark
      });
      cell(tr, ok);
      const actions = document.createElement("span");
      const dl = document.createElement("a");
      dl.href = `/api/demos/${d.id}/file`;
      dl.textContent = "⤓";
      dl.title = "Download HDF5";
      dl.setAttribute("download", `demo_${d.id}.hdf5`);
      const replay = button("⟲", "Replay in the 3D view", () => {
        document.dispatchEvent(new CustomEvent("bimanual:replay", { detail: d.id }));
      });
      replay.dataset.replay = String(d.id);
      actions.append(replay, " ", dl, " ", button("✕", "Delete demo", async () => {
        if (!window.confirm(`Delete demo #${d.id}?`)) return;
        await api("DELETE", `/api/demos/${d.id}`).catch(() => null);
        this.refresh();
      }));
      cell(tr, actions);
      body.appendChild(tr);
    }
  }
}

/** A run's outcome in words, e.g. "success in 8.4 s, final phase 0.99". */
export function runOutcome(r) {
  if (!r.outcome) return "running";
  const parts = [r.outcome];
  if (r.duration_s !== null && r.duration_s !== undefined) parts.push(`in ${fmt(r.duration_s, 1)} s`);
  if (r.final_phase !== null && r.final_phase !== undefined) parts.push(`final phase ${fmt(r.final_phase, 2)}`);
  return parts.join(", ").replace(", in", " in");
}

export class LearnPanel {
  constructor() {
    this.models = [];
    this.runs = [];
    this.job = null;
    this.activeRun = null;
    $("train").addEventListener("click", () => this.train());
    $("modelsRefresh").addEventListener("click", () => this.refresh());
    $("runsRefresh").addEventListener("click", () => this.refreshRuns());
    for (const b of document.querySelectorAll("[data-run-stop]")) {
      b.addEventListener("click", () => api("POST", "/api/runs/stop").catch(() => null));
    }
    $("pickAll").addEventListener("click", (e) => { e.preventDefault(); this.pickAll(true); });
    $("pickNone").addEventListener("click", (e) => { e.preventDefault(); this.pickAll(false); });
  }

  pickAll(on) { for (const c of $("demoPick").querySelectorAll("input")) c.checked = on; }

  setDemos(demos) {
    const box = $("demoPick");
    // A pick the user made survives a refresh, unless the demo's ok mark changed since: then the
    // pick follows the mark (ok demos are picked, failed ones not).
    const before = new Map([...box.querySelectorAll("input")].map((c) => [c.value, c]));
    box.replaceChildren();
    for (const d of demos) {
      const label = document.createElement("label");
      const c = document.createElement("input");
      c.type = "checkbox";
      c.value = String(d.id);
      const ok = Boolean(d.success ?? true);
      c.dataset.success = String(ok);
      const old = before.get(c.value);
      c.checked = old && old.dataset.success === String(ok) ? old.checked : ok;
      label.append(c, ` #${d.id}`);
      box.appendChild(label);
    }
    if (!demos.length) box.textContent = "no demos yet";
  }

  async train() {
    const demo_ids = [...$("demoPick").querySelectorAll("input:checked")].map((c) => Number(c.value));
    const observe = [...document.querySelectorAll("input[name=observe]:checked")].map((c) => c.value);
    if (!demo_ids.length) { toast("Pick at least one demo", "error"); return; }
    if (!observe.length) { toast("Pick at least one observed modality", "error"); return; }
    const kind = $("modelKind").value;
    const r = await api("POST", "/api/models", { kind, demo_ids, observe }).catch(() => null);
    if (!r) return;
    this.poll(r.job_id);
  }

  async poll(jobId) {
    const bar = $("trainProgress");
    const status = $("trainStatus");
    $("train").disabled = true;
    bar.hidden = false;
    bar.value = 0;
    try {
      for (;;) {
        const j = await api("GET", `/api/jobs/${jobId}`, undefined, { quiet: true });
        bar.value = Number(j.progress ?? 0);
        status.textContent = `${j.status} ${Math.round(100 * bar.value)} %`;
        if (j.status === "done") { toast(`Model #${j.model_id} trained`, "ok"); break; }
        if (j.status === "failed") { toast(`Training failed: ${j.error ?? "unknown error"}`, "error"); break; }
        await new Promise((res) => setTimeout(res, 300));
      }
    } catch (err) {
      toast(`Training job ${jobId}: ${err.message}`, "error");
    } finally {
      $("train").disabled = false;
      bar.hidden = true;
      await this.refresh();
    }
  }

  async refresh() {
    const data = await api("GET", "/api/models", undefined, { quiet: true }).catch(() => null);
    if (data === null) return;
    this.models = asList(data, "models");
    const body = $("modelTable").querySelector("tbody");
    body.replaceChildren();
    if (!this.models.length) {
      const tr = document.createElement("tr");
      cell(tr, "no models yet").colSpan = 5;
      body.appendChild(tr);
    }
    for (const m of this.models) {
      const tr = document.createElement("tr");
      tr.dataset.id = m.id;
      cell(tr, String(m.id));
      cell(tr, m.kind);
      cell(tr, (m.observe ?? []).join(", "));
      cell(tr, String((m.demo_ids ?? []).length));
      const actions = document.createElement("span");
      actions.append(button("▶ Run", "Run this policy", () => this.run(m.id)), " ",
        button("✕", "Delete model", async () => {
          if (!window.confirm(`Delete model #${m.id}?`)) return;
          await api("DELETE", `/api/models/${m.id}`).catch(() => null);
          this.refresh();
        }));
      cell(tr, actions);
      body.appendChild(tr);
    }
  }

  async run(modelId) {
    const r = await api("POST", "/api/runs", { model_id: modelId }).catch(() => null);
    if (r) {
      toast(`Policy of model #${modelId} running`, "ok");
      document.dispatchEvent(new CustomEvent("bimanual:run-started", { detail: r }));
    }
  }

  async refreshRuns() {
    const data = await api("GET", "/api/runs", undefined, { quiet: true }).catch(() => null);
    if (data === null) return [];
    this.runs = asList(data, "runs");
    const body = $("runTable").querySelector("tbody");
    body.replaceChildren();
    const recent = this.runs.slice(-10).reverse();
    if (!recent.length) {
      const tr = document.createElement("tr");
      cell(tr, "no runs yet").colSpan = 5;
      body.appendChild(tr);
    }
    for (const r of recent) {
      const tr = document.createElement("tr");
      tr.dataset.id = r.id;
      cell(tr, String(r.id));
      cell(tr, `#${r.model_id}`);
      const out = cell(tr, r.outcome ?? "running");
      if (r.outcome) out.className = r.success ? "ok" : "bad";
      cell(tr, r.duration_s === null || r.duration_s === undefined ? "–" : `${fmt(r.duration_s, 1)} s`);
      cell(tr, fmt(r.final_phase, 2));
      body.appendChild(tr);
    }
    return this.runs;
  }

  /** A run ended (by itself or stopped): show and announce its stored outcome. */
  async runEnded(runId) {
    const runs = await this.refreshRuns();
    const r = runs.find((x) => x.id === runId);
    if (!r) return;
    this.lastOutcome = `run #${r.id}: ${runOutcome(r)}`;
    toast(this.lastOutcome, r.success ? "ok" : "info", 6000);
  }

  update(frame) {
    const s = $("runStatus");
    const running = frame.mode === "policy" && frame.run_id;
    if (running) this.activeRun = frame.run_id;
    else if (this.activeRun !== null) { const id = this.activeRun; this.activeRun = null; this.runEnded(id); }
    s.textContent = frame.mode === "policy"
      ? `running${frame.run_id ? ` (run #${frame.run_id})` : ""}, phase ${fmt(frame.phase_mean, 2)}`
      : this.lastOutcome ?? "no policy running";
    for (const b of document.querySelectorAll("[data-run-stop]")) b.disabled = frame.mode !== "policy";
  }
}
