// Page bootstrap: telemetry and control websockets, driver seat, modes, tabs, monitoring.

import { Alignment } from "./alignment.js";
import { api, LiveSocket, setSeatKey, toast } from "./api.js";
import { ViewQuality } from "./gpu.js";
import { ViewerFrame } from "./viewer.js";
import { GhostPanel } from "./ghost.js";
import { LearnPanel } from "./learn.js";
import { PhaseDistPlot, PhasePlot, WrenchPlot } from "./plots.js";
import { RecordPanel } from "./record.js";
import { ReplayBar } from "./replay.js";
import { ReplayPhase } from "./replay_phase.js";
import { SpaceMouse } from "./spacemouse.js";

const $ = (id) => document.getElementById(id);
const MODE_LABEL = { idle: "Idle", space_mouse: "Space-mouse", kinesthetic: "Kinesthetic",
  policy: "Policy", scripted: "Scripted" };

const state = {
  frame: null, frames: 0, you: false, driver: null, clientId: null, lastReset: null, lastError: null,
  sentTwists: 0, lastTwist: [0, 0, 0, 0, 0, 0],
};
const plots = { phase: null, dist: null, wrench: null };

// ---- 3D view (viewer.js): mounted with this page's view key once the control link says hello
let quality = null;  // the 3D view's quality setting (gpu.js), made once the page is set up
const viewer = new ViewerFrame(() => quality?.mode === "paused");

// ---- control websocket: driver seat, modes, twists, server errors
const control = new LiveSocket("/ws/control", {
  onMessage(msg) {
    if (msg.type === "hello") {
      state.clientId = msg.client_id ?? null;
      state.driver = msg.driver ?? null;
      viewer.mount(msg.view_key ?? null);  // a new control link has a new key: remount
      setSeatKey(msg.view_key ?? null);  // the same key proves to REST that we drive
      state.you = state.clientId !== null && state.driver === state.clientId;
      renderDriver();
    } else if (msg.type === "driver") {
      state.you = Boolean(msg.you);
      state.driver = msg.driver ?? null;
      // The seat changed now; the next telemetry frame will agree, don't flicker until then.
      if (state.frame) state.frame = { ...state.frame, driver: state.driver };
      renderDriver();
    } else if (msg.type === "error") {
      toast(msg.message ?? "server error", "error");
    }
  },
  onState(open) {
    if (!open) { state.you = false; state.clientId = null; setSeatKey(null); renderDriver(); }
  },
});
// Heartbeat: a page that stops sending it (a frozen tab) loses the seat in seconds
// (server/heartbeat.py); answered with nothing.
setInterval(() => control.send({ type: "heartbeat" }), 1000);

function renderDriver() {
  const pill = $("driver");
  const driver = state.frame ? state.frame.driver : state.driver;
  if (state.clientId) state.you = driver === state.clientId;
  if (state.you) { pill.dataset.state = "you"; pill.textContent = "You drive"; }
  else if (driver) { pill.dataset.state = "other"; pill.textContent = `${driver} drives`; }
  else { pill.dataset.state = "none"; pill.textContent = "Nobody drives"; }
  pill.title = pill.textContent;
  $("claim").textContent = state.you ? "Release" : "Claim";
  for (const b of $("modes").querySelectorAll("button")) b.disabled = !state.you;
  const mode = state.frame?.mode;
  const hint = $("smHint");
  if (!state.you) hint.textContent = "Claim the driver seat to move the bracket.";
  else if (mode === "policy" || mode === "scripted") hint.textContent = `A ${mode} drives; stop it to take over.`;
  else if (mode !== "space_mouse") hint.textContent = "Touching a pad or a key switches to Space-mouse.";
  // Hidden but still taking its space: the pads must not move under a pointer that just
  // switched the mode to Space-mouse (a drag started from Idle would turn into a slanted one).
  hint.classList.toggle("quiet", state.you && mode === "space_mouse");
}

$("claim").addEventListener("click", () => {
  if (!control.send({ type: state.you ? "release" : "claim" })) toast("Control link is down", "error");
});

for (const b of $("modes").querySelectorAll("button")) {
  b.addEventListener("click", () => control.send({ type: "mode", mode: b.dataset.mode }));
}

// ---- grippers: release the bracket (a demo ending seated and released is a success), grasp again
function toggleGrip() {
  if (!state.you) { toast("Claim the driver seat to use the grippers", "error", 2500); return; }
  const action = state.frame?.grasped ? "release" : "grasp";
  if (!control.send({ type: "gripper", action })) toast("Control link is down", "error");
}
$("grip").addEventListener("click", toggleGrip);
window.addEventListener("keydown", (ev) => {
  const t = ev.target;
  if (ev.repeat || ev.ctrlKey || ev.metaKey || ev.altKey || ev.key.toLowerCase() !== "g") return;
  if (t && (t.isContentEditable || ["INPUT", "SELECT", "TEXTAREA"].includes(t.tagName))) return;
  ev.preventDefault();
  toggleGrip();
});

function renderGrip(f) {
  const b = $("grip");
  b.disabled = !state.you || f.mode === "policy" || f.mode === "scripted";
  b.textContent = f.grasped ? "Release grippers (G)" : "Grasp (G)";
  b.title = f.grasped ? "Open the grippers (key G); a demo that ends seated and released is a success"
    : "Close the grippers where they let go of the bracket (key G)";
  const pill = $("gripState");
  pill.textContent = [f.grasped ? "held" : "released", f.inserted ? "seated" : null,
    f.success ? "✓ success" : null].filter(Boolean).join(" · ");
  pill.dataset.state = f.success ? "ok" : f.inserted ? "seated" : "";
}

$("reset").addEventListener("click", async () => {
  plots.phase?.clear();
  plots.wrench?.clear();
  await api("POST", "/api/reset", {}).catch(() => null);
  loadScene();  // a reset without a seed drew a new one: show it
});

// ---- space-mouse
function onActivate() {
  if (!state.you) { toast("Claim the driver seat to move the bracket", "error", 2500); return false; }
  const mode = state.frame?.mode;
  if (mode === "policy" || mode === "scripted") {
    toast(`A ${mode} is driving; stop it first`, "error", 2500);
    return false;
  }
  if (mode !== "space_mouse") control.send({ type: "mode", mode: "space_mouse" });
  return true;
}

const fmtVec = (v) => v.map((x) => x.toFixed(3)).join(", ");
const alignment = new Alignment(() => state.frame);
const spacemouse = new SpaceMouse({
  mapLinear: (a) => alignment.mapLinear(a),
  send(v) {
    const ok = control.send({ type: "twist", v });
    if (ok) { state.sentTwists += 1; state.lastTwist = v; }
    return ok;
  },
  onActivate,
  onTwist(v) { $("twistOut").textContent = `v = [${fmtVec(v.slice(0, 3))}] ω = [${fmtVec(v.slice(3))}]`; },
});

// ---- scene (PUT /api/scene rebuilds the world; the 3D view follows by itself)
const sceneForm = $("sceneForm");
async function loadScene() {
  const sc = await api("GET", "/api/scene", undefined, { quiet: true }).catch(() => null);
  if (!sc) return;
  for (const [k, v] of Object.entries(sc)) if (sceneForm.elements[k]) sceneForm.elements[k].value = v ?? "";
}
sceneForm.addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const el = sceneForm.elements;
  const tol = el.tolerance_mm.value.trim();
  const body = { scene: el.scene.value, tolerance_mm: tol === "" ? null : Number(tol),
    start_margin_m: Number(el.start_margin_m.value), seed: Number(el.seed.value) };
  const btn = sceneForm.querySelector("button");
  btn.disabled = true;
  const r = await api("PUT", "/api/scene", body).catch(() => null);
  btn.disabled = false;
  if (r) { toast(`Scene: ${r.scene}, ${r.tolerance_mm} mm`, "ok"); plots.phase?.clear(); plots.wrench?.clear(); }
  loadScene();
});

// ---- tabs
function showTab(name) {
  for (const b of document.querySelectorAll(".tabs button")) b.classList.toggle("active", b.dataset.tab === name);
  for (const p of document.querySelectorAll(".panel")) p.hidden = p.id !== `tab-${name}`;
  if (name === "monitor") { ensurePlots(); Object.values(plots).forEach((p) => p?.resize()); }
}
for (const b of document.querySelectorAll(".tabs button")) b.addEventListener("click", () => showTab(b.dataset.tab));
document.addEventListener("bimanual:run-started", () => { showTab("monitor"); plots.phase?.clear(); });

// ---- monitoring
const armNames = (n) => ["ur5", "ur10", "arm3"].slice(0, n);
function ensurePlots() {
  if (plots.phase || typeof uPlot === "undefined") return;
  const arms = armNames(state.frame?.wrench?.length ?? 2);
  plots.phase = new PhasePlot($("phasePlot"));
  plots.dist = new PhaseDistPlot($("phaseDist"));
  plots.wrench = new WrenchPlot($("wrenchPlot"), arms);
}

$("phasePause").addEventListener("click", () => {
  if (!plots.phase) return;
  $("phasePause").textContent = plots.phase.togglePause() ? "Follow" : "Pause";
});
// Push magnitude, duration and direction come from the form; the server validates them against
// its limits (GET /api/disturbance) and its message shows as a toast when they are out of range.
const pushForm = $("pushForm");
pushForm.addEventListener("submit", (ev) => ev.preventDefault());
async function loadDisturbances() {
  const d = await api("GET", "/api/disturbance", undefined, { quiet: true }).catch(() => null);
  if (!d) return;
  pushForm.elements.force_n.max = d.max_push_n;
  pushForm.elements.duration_s.max = d.max_push_s;
  $("pushLimits").textContent = `limits: ≤ ${d.max_push_n} N, ≤ ${d.max_push_s} s`;
  $("obstruction").checked = Boolean(d.obstruction);
}
for (const b of document.querySelectorAll("[data-push]")) {
  b.addEventListener("click", async () => {
    const el = pushForm.elements;
    const body = { target: b.dataset.push, force_n: Number(el.force_n.value),
      duration_s: Number(el.duration_s.value), direction: el.direction.value,
      trigger: el.trigger.value };
    const r = await api("POST", "/api/disturbance/push", body).catch(() => null);
    if (r === null) return;
    const what = `${b.dataset.push.replace("_", " ")}: ${body.force_n} N ${body.direction} for ${body.duration_s} s`;
    if (body.trigger === "over_pegs") {
      // The same push as `bimanual eval --push-trigger over_pegs`: it starts when the bracket
      // is aligned over the pegs, just above the tips (server/armed_push.py).
      const armed = `Armed: push ${what} when the bracket is over the pegs`;
      $("pushArmedText").textContent = armed;
      toast(armed);
    } else {
      toast(`Pushed ${what}`);
    }
  });
}
$("pushDisarm").addEventListener("click", async () => {
  const r = await api("DELETE", "/api/disturbance/push").catch(() => null);
  if (r !== null) toast(r.was_armed ? "Armed push cancelled" : "No push was armed");
});
$("obstruction").addEventListener("change", async (ev) => {
  const enabled = ev.target.checked;
  const r = await api("POST", "/api/disturbance/obstruction", { enabled }).catch(() => null);
  if (r === null) ev.target.checked = !enabled;
});

// ---- telemetry
const record = new RecordPanel({ onDemos: (demos) => { learn.setDemos(demos); replay.setDemos(demos); } });
const ghost = new GhostPanel();
const learn = new LearnPanel();
const replay = new ReplayBar();
const replayPhase = new ReplayPhase(() => ghost.modelId);

function onFrame(f) {
  if (f.type !== undefined && f.type !== "frame") return;
  const prev = state.frame;
  state.frame = f;
  state.frames += 1;
  if (plots.phase) {
    if (prev && f.t < prev.t) { plots.phase.clear(); plots.wrench.clear(); }  // reset rewinds time
    plots.phase.push(f.t, f.phase_mean, f.phase_var, f.phase_ref);
    plots.phase.mark(f.t, { push: Boolean(f.pushing), obstruct: Boolean(f.obstruction) });
    plots.dist.set(f.phase_mean, f.phase_var);
    if (Array.isArray(f.wrench) && f.wrench.length !== plots.wrench.arms.length) {
      plots.wrench.plot.destroy();  // the scene changed (one arm <-> two arms)
      plots.wrench = new WrenchPlot($("wrenchPlot"), armNames(f.wrench.length));
    }
    plots.wrench.push(f.t, f.wrench);
  }
  // Announce resets that happen while the page is open (a divergence reset is an error).
  const reason = f.last_reset_reason ?? null;
  if (prev && reason && reason !== state.lastReset) {
    toast(`Scene reset: ${reason}`, reason.startsWith("diverged") ? "error" : "info", 7000);
  }
  state.lastReset = reason ?? state.lastReset;
  if (f.last_error && f.last_error !== state.lastError) toast(f.last_error, "error", 8000);
  state.lastError = f.last_error ?? null;
  // Keep the checkbox true to the world (another client or a reset may have changed it).
  if (prev && f.obstruction !== undefined && f.obstruction !== prev.obstruction) $("obstruction").checked = f.obstruction;
  $("pushArmed").hidden = !f.push_armed;
  if (prev && prev.push_armed && !f.push_armed && f.pushing) toast("Armed push started: the bracket is over the pegs");
  if (prev && prev.recording && !f.recording) record.refresh();
  // A recording that stopped by itself (driver left, maximum length): say so, list the demo.
  const notice = f.rec_notice ?? null;
  if (prev && notice && notice !== state.recNotice) {
    toast(notice, notice.includes("failed") ? "error" : "info", 9000);
    if (notice.includes("saved as demo")) record.refresh();
  }
  state.recNotice = notice;
}

const telemetry = new LiveSocket("/ws/telemetry", {
  onMessage: onFrame,
  onState(open) {
    const c = $("conn");
    c.textContent = open ? "live" : "offline";
    c.className = `pill ${open ? "ok" : "bad"}`;
  },
});

// DOM and plots are refreshed at a calm rate, independent of the frame rate.
setInterval(() => {
  const f = state.frame;
  if (!f) return;
  $("mode").textContent = `mode: ${MODE_LABEL[f.mode] ?? f.mode}`;
  for (const b of $("modes").querySelectorAll("button")) b.classList.toggle("active", b.dataset.mode === f.mode);
  $("readout").textContent = `t = ${(f.t ?? 0).toFixed(1)} s · RTF ${(f.rtf ?? 0).toFixed(2)}`;
  record.update(f);
  learn.update(f);
  renderDriver();
  renderGrip(f);
  alignment.render(f);
  if (!$("tab-monitor").hidden) {
    Object.values(plots).forEach((p) => p?.draw());
    const m = f.phase_mean;
    $("phaseOut").textContent = m === null || m === undefined ? "no phase estimate"
      : `phase ${m.toFixed(3)} ± ${(2 * Math.sqrt(Math.max(f.phase_var ?? 0, 0))).toFixed(3)} (2σ)`
        + (Number.isFinite(f.phase_ref) ? ` · reference ${f.phase_ref.toFixed(3)}` : "");
  }
}, 66);

quality = new ViewQuality(() => { if (viewer.key !== undefined) viewer.mount(viewer.key, { again: true }); });
api("GET", "/api/health", undefined, { quiet: true })
  .then((h) => { if (h && !h.ui) quality.viewAbsent(); }).catch(() => null);
viewer.mountLater(3000);  // watch-only even if the control link is slow to say hello
renderDriver();
loadScene();
loadDisturbances();
record.refresh();
learn.refresh();
learn.refreshRuns();
window.bimanual = {
  state, plots, control, telemetry, showTab, spacemouse, replay, learn, alignment, quality,
  ghost, replayPhase, viewer,
};
