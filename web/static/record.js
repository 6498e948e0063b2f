// Recording controls (Record tab, Teleop tab, keys) and the demo list with its quality figures.

import { api, asList, saveBlob, toast, upload } from "./api.js";
import { $, button, cell, fmt } from "./dom.js";
import { typing } from "./spacemouse.js";

/** m:ss.s of a duration [s]. */
const clock = (s) => { const x = Math.max(Number(s) || 0, 0); return `${Math.floor(x / 60)}:${(x % 60).toFixed(1).padStart(4, "0")}`; };

export class RecordPanel {
  constructor({ onDemos }) {
    this.onDemos = onDemos;
    this.recording = false;
    this.demos = [];
    const actions = { start: () => this.start(), stop: () => this.stop(), discard: () => this.discard(),
      reset: () => $("reset").click() };
    for (const b of document.querySelectorAll("[data-rec]")) b.addEventListener("click", actions[b.dataset.rec]);
    $("demosRefresh").addEventListener("click", () => this.refresh());
    $("demosExport").addEventListener("click", () => this.exportPicked());
    $("demosImport").addEventListener("change", (ev) => this.importFiles(ev.target));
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
    const body = { stop_on_success: $("autoStop").checked };
    if (operator) body.operator = operator;
    await api("POST", "/api/recording/start", body).catch(() => null);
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
    const [data, quality] = await Promise.all([
      api("GET", "/api/demos", undefined, { quiet: true }).catch(() => null),
      api("GET", "/api/dataset", undefined, { quiet: true }).catch(() => null),
    ]);
    if (data === null) return;
    const q = new Map((quality?.demos ?? []).map((x) => [x.id, x]));
    this.demos = asList(data, "demos").map((d) => ({ ...d, quality: q.get(d.id) ?? null }));
    this.summary = quality?.summary ?? null;
    this.render();
    this.onDemos(this.demos);
  }

  /** Sort by a column (a second click reverses); keys are DEMO_COLUMNS'. */
  sortBy(key) {
    this.sort = this.sort?.key === key ? { key, dir: -this.sort.dir } : { key, dir: 1 };
    this.render();
  }

  sorted() {
    const col = DEMO_COLUMNS.find((c) => c.key === this.sort?.key);
    if (!col) return this.demos;
    const v = (d) => { const x = col.value(d); return x === null || x === undefined ? -Infinity : x; };
    return [...this.demos].sort((a, b) => {
      const x = v(a); const y = v(b);
      return (x < y ? -1 : x > y ? 1 : a.id - b.id) * this.sort.dir;
    });
  }

  renderSummary() {
    const s = this.summary;
    $("demoSummary").textContent = !s ? "" : `${s.n_demos} demos · ${s.n_ok} ok · ${s.n_inserted} inserted`
      + ` · ${fmt(s.total_s, 0)} s in all · mean ${fmt(s.mean_duration_s, 1)} s, `
      + `${fmt(100 * (s.mean_path_m ?? NaN), 0)} cm path, smoothness ${fmt(s.mean_ldlj, 1)}, `
      + `peak ${fmt(s.mean_peak_force_n, 0)} N${s.n_unreadable ? ` · ${s.n_unreadable} unreadable` : ""}`;
  }

  render() {
    this.renderSummary();
    const head = $("demoTable").querySelector("thead tr");
    head.replaceChildren();
    for (const c of [{ label: "", title: "Select for export" }, ...DEMO_COLUMNS, { label: "" }]) {
      const th = document.createElement("th");
      th.textContent = c.label;
      th.title = c.title ?? "";
      if (c.key) {
        th.dataset.sort = c.key;
        th.classList.add("sortable");
        if (this.sort?.key === c.key) th.textContent += this.sort.dir > 0 ? " ▲" : " ▼";
        th.addEventListener("click", () => this.sortBy(c.key));
      }
      head.appendChild(th);
    }
    const body = $("demoTable").querySelector("tbody");
    const picked = new Set([...body.querySelectorAll("input[data-pick]:checked")].map((c) => c.value));
    body.replaceChildren();
    if (!this.demos.length) {
      const tr = document.createElement("tr");
      cell(tr, "no demos yet").colSpan = DEMO_COLUMNS.length + 2;
      body.appendChild(tr);
    }
    for (const d of this.sorted()) {
      const tr = document.createElement("tr");
      tr.dataset.id = d.id;
      const pick = document.createElement("input");
      pick.type = "checkbox";
      pick.value = String(d.id);
      pick.dataset.pick = "";
      pick.checked = picked.has(pick.value);
      pick.title = "Select for export";
      cell(tr, pick);
      for (const c of DEMO_COLUMNS) {
        if (c.key === "success") { cell(tr, this.okBox(d)); continue; }
        const td = cell(tr, c.text(d));
        if (c.key === "inserted" && d.quality?.inserted) td.className = "ok";
        if (d.quality?.error && c.key === "path") { td.textContent = "unreadable"; td.title = d.quality.error; }
      }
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

  okBox(d) {
    const ok = document.createElement("input");
    ok.type = "checkbox";
    ok.dataset.ok = "";
    ok.checked = Boolean(d.success);
    ok.title = "Mark as successful";
    ok.addEventListener("change", async () => {
      const r = await api("PATCH", `/api/demos/${d.id}`, { success: ok.checked }).catch(() => null);
      if (r === null) { ok.checked = !ok.checked; return; }
      d.success = Boolean(r.success);
      this.onDemos(this.demos);  // the Learn picker follows the new mark
      this.refresh();  // and the summary's count
    });
    return ok;
  }

  async importFiles(input) {
    for (const file of input.files) {
      try {
        const r = await upload("/api/dataset/import", file);
        toast(`${file.name}: imported as demo${r.demo_ids.length > 1 ? "s" : ""} #${r.demo_ids.join(", #")}`, "ok");
      } catch (err) { toast(err.message, "error", 9000); }
    }
    input.value = "";
    await this.refresh();
  }

  async exportPicked() {
    const demo_ids = this.picked();
    if (!demo_ids.length) { toast("Tick the demos to export (first column)", "error"); return; }
    const format = $("demosExportFormat").value;
    const resp = await fetch("/api/dataset/export", { method: "POST",
      headers: { "Content-Type": "application/json" }, body: JSON.stringify({ demo_ids, format }) });
    if (!resp.ok) {
      const body = await resp.json().catch(() => ({}));
      toast(`Export: ${body.detail ?? `HTTP ${resp.status}`}`, "error");
      return;
    }
    const name = /filename="([^"]+)"/.exec(resp.headers.get("Content-Disposition") ?? "")?.[1] ?? (format === "lerobot" ? "lerobot.zip" : "demos.hdf5");
    saveBlob(await resp.blob(), name);
    toast(`Exported ${demo_ids.length} demos as ${name}`, "ok");
  }

  /** Ids of the demos ticked for export. */
  picked() { return [...$("demoTable").querySelectorAll("input[data-pick]:checked")].map((c) => Number(c.value)); }
}

const MODE_SHORT = { space_mouse: "space-mouse", kinesthetic: "kinesth.", idle: "idle", scripted: "scripted", policy: "policy" };
/** The demo table's columns: sort key, header, tooltip, sort value and cell text. */
const DEMO_COLUMNS = [
  { key: "id", label: "#", value: (d) => d.id, text: (d) => String(d.id) },
  { key: "mode", label: "mode", value: (d) => d.mode, text: (d) => MODE_SHORT[d.mode] ?? d.mode ?? "–" },
  { key: "operator", label: "who", title: "operator", value: (d) => d.operator ?? "", text: (d) => d.operator || "–" },
  { key: "duration", label: "s", title: "duration [s]", value: (d) => d.duration_s, text: (d) => fmt(d.duration_s, 1) },
  { key: "path", label: "cm", title: "bracket path length [cm]", value: (d) => d.quality?.path_m,
    text: (d) => fmt(d.quality ? 100 * d.quality.path_m : null, 0) },
  { key: "ldlj", label: "smooth", title: "smoothness: log dimensionless jerk (higher = smoother)",
    value: (d) => d.quality?.ldlj, text: (d) => fmt(d.quality?.ldlj, 1) },
  { key: "peak", label: "F̂ N", title: "peak wrist force [N]", value: (d) => d.quality?.peak_force_n,
    text: (d) => fmt(d.quality?.peak_force_n, 0) },
  { key: "mean", label: "F̄ N", title: "mean wrist force [N]", value: (d) => d.quality?.mean_force_n,
    text: (d) => fmt(d.quality?.mean_force_n, 1) },
  { key: "inserted", label: "in", title: "inserted: all grommets seated at the end",
    value: (d) => (d.quality?.inserted ? 1 : 0), text: (d) => (d.quality?.inserted ? "✓" : d.quality ? "–" : "?") },
  { key: "success", label: "ok", title: "successful (seated and released; tick to override)",
    value: (d) => (d.success ? 1 : 0) },
];
