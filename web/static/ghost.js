// The predicted-path ghost (Teleop tab) and the model it follows. The same model gives the phase
// drawn on the replay scrubber (replay_phase.js). Everything goes through /api/ghost.

import { api } from "./api.js";
import { $, fillSelect, fmt } from "./dom.js";
import { Freshness } from "./fresh.js";

export class GhostPanel {
  constructor() {
    this.status = null;
    this.fresh = new Freshness();  // a stale poll would untick the toggle just ticked
    this.el = { toggle: $("ghostToggle"), model: $("ghostModel"), out: $("ghostStatus") };
    this.el.toggle.addEventListener("change", () => this.apply());
    this.el.model.addEventListener("change", () => {
      if (this.el.toggle.checked) this.apply();
      document.dispatchEvent(new CustomEvent("bimanual:phase-model", { detail: this.modelId }));
    });
    document.addEventListener("bimanual:models", (ev) => this.setModels(ev.detail));
    setInterval(() => this.poll(), 500);
  }

  /** The chosen model's id, or null. */
  get modelId() {
    const v = Number(this.el.model.value);
    return Number.isInteger(v) && v > 0 ? v : null;
  }

  /** Offer the EnBIP models (the only kind with a phase), newest first; keep the choice. */
  setModels(models) {
    const sel = this.el.model;
    const keep = sel.value;
    const enbip = models.filter((m) => m.kind === "enbip").reverse();
    fillSelect(sel, enbip, (m) => `#${m.id} · ${(m.observe ?? []).join(", ")}`, "no EnBIP model yet");
    this.el.toggle.disabled = this.modelId === null;
    if (sel.value !== keep) {
      document.dispatchEvent(new CustomEvent("bimanual:phase-model", { detail: this.modelId }));
    }
  }

  async apply() {
    const enabled = this.el.toggle.checked;
    const body = enabled ? { enabled, model_id: this.modelId } : { enabled };
    const st = await this.fresh.change(() => api("POST", "/api/ghost", body).catch(() => null));
    if (st === null) this.el.toggle.checked = !enabled;
    else this.render(st);
  }

  async poll() {
    const st = await this.fresh.poll(() => api("GET", "/api/ghost", undefined, { quiet: true }).catch(() => null));
    if (st) this.render(st);
  }

  render(st) {
    this.status = st;
    if (document.activeElement !== this.el.toggle) this.el.toggle.checked = st.enabled;
    const p = st.path;
    let text = "off";
    if (st.enabled && st.error) text = `model #${st.model_id}: ${st.error}`;
    else if (st.enabled && p) {
      const band = Math.max(...p.band);
      text = `model #${st.model_id} · phase ${fmt(p.phase_mean, 2)} ± ${fmt(2 * p.phase_std, 2)} · `
        + `band ≤ ${fmt(1000 * band, 0)} mm (2σ of the ensemble)`;
    } else if (st.enabled) text = `model #${st.model_id} · hidden: ${st.hidden}`;
    this.el.out.textContent = text;
    this.el.out.dataset.updates = String(st.updates);
  }
}
