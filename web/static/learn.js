// Training, the models list and policy runs (Learn tab).

import { api, asList, toast, upload } from "./api.js";
import { $, button, cell, fmt } from "./dom.js";

/** "14:05" today, else "Dec 16 14:05", of a time stamp [s since epoch]. */
function created(t) {
  if (t === null || t === undefined) return "–";
  const d = new Date(1000 * t);
  const hm = d.toLocaleTimeString([], { hour: "2-digit", minute: "2-digit" });
  return d.toDateString() === new Date().toDateString() ? hm
    : `${d.toLocaleDateString([], { month: "short", day: "numeric" })} ${hm}`;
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
    $("modelImport").addEventListener("change", async (ev) => {
      const file = ev.target.files[0];
      ev.target.value = "";
      if (!file) return;
      try {
        const m = await upload("/api/models/import", file);
        toast(`${file.name}: imported as model #${m.id} (${m.kind}, ${m.observe.join(", ")})`, "ok");
      } catch (err) { toast(err.message, "error", 9000); }
      await this.refresh();
    });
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
    document.dispatchEvent(new CustomEvent("bimanual:models", { detail: this.models }));
    const body = $("modelTable").querySelector("tbody");
    body.replaceChildren();
    if (!this.models.length) {
      const tr = document.createElement("tr");
      cell(tr, "no models yet").colSpan = 7;
      body.appendChild(tr);
    }
    for (const m of this.models) {
      const tr = document.createElement("tr");
      tr.dataset.id = m.id;
      cell(tr, String(m.id));
      cell(tr, m.kind);
      cell(tr, (m.observe ?? []).join(", "));
      const ids = m.demo_ids ?? [];
      cell(tr, ids.length > 6 ? `${ids.slice(0, 5).map((i) => `#${i}`).join(" ")} … (${ids.length})`
        : ids.map((i) => `#${i}`).join(" ")).title = `trained on demos ${ids.join(", ")}`;
      cell(tr, created(m.created));
      const runs = this.runs.filter((r) => r.model_id === m.id && r.outcome);
      const ok = runs.filter((r) => r.success).length;
      cell(tr, runs.length ? `${ok}/${runs.length} (${Math.round((100 * ok) / runs.length)} %)` : "–")
        .title = "successful runs of this policy in the app";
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

  /** Start model `modelId`'s policy: its run record, or null (the error is toasted and kept
   * in `runError`). */
  async run(modelId) {
    this.runError = null;
    const r = await api("POST", "/api/runs", { model_id: modelId })
      .catch((e) => { this.runError = e.message; return null; });
    if (r) {
      toast(`Policy of model #${modelId} running`, "ok");
      document.dispatchEvent(new CustomEvent("bimanual:run-started", { detail: r }));
    }
    return r;
  }

  async refreshRuns() {
    const data = await api("GET", "/api/runs", undefined, { quiet: true }).catch(() => null);
    if (data === null) return [];
    const before = this.runs.filter((r) => r.outcome).length;
    this.runs = asList(data, "runs");
    if (this.runs.filter((r) => r.outcome).length !== before) this.refresh();  // success rates
    const body = $("runTable").querySelector("tbody");
    body.replaceChildren();
    const recent = this.runs.slice(-10).reverse();
    if (!recent.length) {
      const tr = document.createElement("tr");
      cell(tr, "no runs yet").colSpan = 6;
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
      cell(tr, r.outcome ? button("⟲", "Replay this run with its phase trace (bar under the 3D view)",
        () => document.dispatchEvent(new CustomEvent("bimanual:replay-run", { detail: r.id }))) : "");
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
