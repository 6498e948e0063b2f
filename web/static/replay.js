// Replay bar under the 3D view: pick a demo, scrub, play/pause, speed, back to live.
// Everything goes through /api/replay (the 3D view does the drawing).

import { api, toast } from "./api.js";
import { fillSelect } from "./dom.js";
import { Freshness } from "./fresh.js";

const $ = (id) => document.getElementById(id);
const fmt = (x) => Number(x ?? 0).toFixed(2);

export class ReplayBar {
  constructor() {
    this.status = null;
    this.scrubbing = false;
    this.seekBusy = false;
    this.seekNext = null;
    this.fresh = new Freshness();  // a stale poll would put back the speed just picked
    this.el = {
      demo: $("replayDemo"), load: $("replayLoad"), play: $("replayPlay"), scrub: $("replayScrub"),
      time: $("replayTime"), speed: $("replaySpeed"), live: $("replayLive"),
    };
    const e = this.el;
    e.load.addEventListener("click", () => this.load(Number(e.demo.value)));
    e.play.addEventListener("click", () => this.control(this.status?.playing ? "pause" : "play"));
    e.live.addEventListener("click", () => this.control("live"));
    e.speed.addEventListener("change", () => {
      if (this.status?.active) this.control(this.status.playing ? "play" : "pause");
    });
    e.scrub.addEventListener("pointerdown", () => { this.scrubbing = true; });
    e.scrub.addEventListener("input", () => this.seek(Number(e.scrub.value)));
    e.scrub.addEventListener("change", () => { this.scrubbing = false; this.seek(Number(e.scrub.value)); });
    document.addEventListener("bimanual:replay", (ev) => this.load(Number(ev.detail)));
    document.addEventListener("bimanual:replay-run", (ev) => this.loadRun(Number(ev.detail)));
    setInterval(() => { if (this.status?.active) this.poll(); }, 250);
    this.poll();
  }

  /** Fill the demo picker from the demo list (keeps the current choice when it still exists). */
  setDemos(demos) {
    fillSelect(this.el.demo, demos, (d) => `#${d.id} · ${fmt(d.duration_s)} s`, "no demos");
    this.render();
  }

  async load(demoId) {
    if (!Number.isInteger(demoId) || demoId < 1) { toast("Pick a demo to replay", "error"); return; }
    const st = await this.send("/api/replay", { demo_id: demoId });
    if (st) { this.el.demo.value = String(demoId); this.apply(st); }
  }

  /** Replay a finished policy run (its stored states and phase trace). */
  async loadRun(runId) {
    const st = await this.send("/api/replay", { run_id: runId });
    if (st) this.apply(st);
  }

  async control(action, extra = {}) {
    const body = { action, speed: Number(this.el.speed.value), ...extra };
    const st = await this.send("/api/replay/control", body);
    if (st) this.apply(st);
    return st;
  }

  /** POST a change to the replay; its answer, or null on error. */
  send(path, body) {
    return this.fresh.change(() => api("POST", path, body).catch(() => null));
  }

  /** Seek without flooding the server: one request in flight, the newest target queued. */
  async seek(t) {
    if (!this.status?.active) return;
    this.el.time.textContent = `${fmt(t)} / ${fmt(this.status.duration)} s`;
    if (this.seekBusy) { this.seekNext = t; return; }
    this.seekBusy = true;
    try {
      let target = t;
      while (target !== null) {
        this.seekNext = null;
        await this.control("seek", { t: target });
        target = this.seekNext;
      }
    } finally {
      this.seekBusy = false;
    }
  }

  async poll() {
    const st = await this.fresh.poll(() => api("GET", "/api/replay", undefined, { quiet: true }).catch((err) => {
      if (err.status === 409) this.unavailable(err.message);
      return null;
    }));
    if (st) this.apply(st);
  }

  unavailable(message) {
    this.status = null;
    this.el.time.textContent = "replay unavailable";
    this.el.time.title = message;
    this.render();
  }

  apply(st) {
    this.status = st;
    this.el.time.title = "";
    if (!this.scrubbing && !this.seekBusy) {
      this.el.scrub.max = String(Math.max(st.duration, 0.01));
      this.el.scrub.value = String(st.t);
    }
    const what = st.run_id ? `run #${st.run_id}` : `demo #${st.demo_id}`;
    if (st.active) this.el.time.textContent = `${fmt(st.t)} / ${fmt(st.duration)} s · ${what}`;
    else this.el.time.textContent = "live";
    if (st.speed) this.el.speed.value = String(st.speed);
    this.render();
    document.dispatchEvent(new CustomEvent("bimanual:replay-status", { detail: st }));
  }

  render() {
    const active = Boolean(this.status?.active);
    const e = this.el;
    e.load.disabled = e.demo.value === "";
    e.play.disabled = !active;
    e.scrub.disabled = !active;
    e.live.disabled = !active;
    e.play.textContent = this.status?.playing ? "❚❚" : "▶";
    e.play.title = this.status?.playing ? "Pause" : "Play";
    document.body.classList.toggle("replaying", active);
  }
}
