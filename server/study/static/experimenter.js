// Experimenter page: create studies, enrol participants, run blocks, watch progress and the report.
"use strict";

const $ = (id) => document.getElementById(id);
let current = null; // selected study id

function el(tag, attrs = {}, text = "") {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== "") e.textContent = text;
  return e;
}

/**
 * JSON request. A user's action shows its error on the page until their next action succeeds;
 * a background refresh (`background`) neither shows nor wipes errors.
 */
async function api(method, url, body, { background = false } = {}) {
  const opts = { method, headers: {} };
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(url, opts);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) {
    const d = data.detail;
    const msg = typeof d === "string" ? d : Array.isArray(d) ? d.map((x) => x.msg ?? JSON.stringify(x)).join("; ") : JSON.stringify(d);
    if (!background) $("error").textContent = msg;
    throw new Error(msg);
  }
  if (!background) $("error").textContent = "";
  return data;
}

const METHOD_TITLES = { space_mouse: "Space-Mouse", kinesthetic: "kinesthetic" };
let catalogueDemos = null; // [{id, mode, operator, ...}] from the app's catalogue; null: none

/** The app's demo list (absent when the study pages run without the app). */
async function loadCatalogueDemos() {
  const r = await fetch("/api/demos").catch(() => null);
  catalogueDemos = r && r.ok ? await r.json() : null;
}

async function loadStudies(selectId) {
  const studies = await api("GET", "/api/studies");
  const sel = $("study-select");
  sel.replaceChildren(el("option", { value: "" }, "— choose —"));
  for (const s of studies) {
    sel.append(el("option", { value: String(s.id) }, `${s.id}: ${s.name} (${s.n_participants})`));
  }
  if (selectId !== undefined) sel.value = String(selectId);
  await showStudy();
}

function actionButtons(p) {
  const td = el("td");
  const base = `/api/studies/${current}/participants/${encodeURIComponent(p.code)}`;
  const start = el("button", { type: "button", "data-action": "start" }, "Start next block");
  start.disabled = !p.can_start_block;
  start.onclick = () =>
    api("POST", `${base}/blocks`, { new_session: false }).then(showStudy).catch(() => {});
  td.append(start);
  if (p.block_started && p.next_kind === "practice") {
    const b = el("button", { type: "button", "data-action": "practice" }, "Practice done");
    b.onclick = () => api("POST", `${base}/practice`).then(showStudy).catch(() => {});
    td.append(b);
  }
  if (p.block_started && p.next_kind === "trial") {
    // With the app's catalogue: pick among the demos recorded with this trial's method.
    let input;
    if (catalogueDemos) {
      input = el("select", { "aria-label": "demo to link" });
      const fit = catalogueDemos.filter((d) => d.mode === p.next_method);
      input.append(el("option", { value: "" },
        fit.length ? "— demo —" : `no ${METHOD_TITLES[p.next_method] ?? p.next_method} demos yet`));
      for (const d of fit.slice().reverse()) {
        input.append(el("option", { value: String(d.id) },
          `#${d.id} ${d.operator ?? ""} ${Number(d.duration_s).toFixed(1)} s`));
      }
    } else {
      input = el("input", { type: "number", min: "0", placeholder: "demo id", size: "6" });
    }
    const b = el("button", { type: "button", "data-action": "link" }, "Link demo");
    b.onclick = () => {
      if (input.value === "") { $("error").textContent = "pick a demo to link first"; return; }
      api("POST", `${base}/demos`, { demo_id: Number(input.value) }).then(showStudy).catch(() => {});
    };
    td.append(input, b);
  }
  const link = el("a", { href: p.participant_page, target: "_blank" }, "participant page");
  td.append(" ", link);
  return td;
}

async function showStudy({ background = false } = {}) {
  current = $("study-select").value || null;
  $("study-panel").hidden = !current;
  $("report-panel").hidden = !current;
  if (!current) return;
  const s = await api("GET", `/api/studies/${current}`, undefined, { background });
  await loadCatalogueDemos();
  const option = $("study-select").selectedOptions[0];  // its participant count stays current
  if (option) option.textContent = `${s.id}: ${s.name} (${s.participants.length})`;
  for (const a of document.querySelectorAll("#exports a")) {
    a.href = `/api/studies/${current}/export/${a.dataset.file}`;
  }
  $("study-title").textContent = `${s.name}${s.description ? " — " + s.description : ""}`;
  const c = s.config;
  $("study-config").textContent =
    `Conditions: ${s.conditions.map((x) => x.title).join("; ")}. ` +
    `${c.trials_per_condition} recorded demos per condition` +
    `${c.practice_per_method ? ", one unrecorded practice run per method" : ""}. ` +
    `TLX weights: ${c.weights_mode === "once" ? "once per participant" : "per condition"}; ` +
    `performance scale ${c.performance_scale === "poor_to_good" ? "Poor → Good" : "Good → Poor"}.`;
  const body = $("participants");
  body.replaceChildren();
  for (const p of s.participants) {
    const tr = el("tr", { "data-code": p.code });
    tr.append(el("td", {}, p.code));
    tr.append(el("td", {}, p.order_titles.join(" → ")));
    const prog = el("td");
    const bar = el("span", { class: "bar" });
    const fill = el("span");
    fill.style.width = `${(100 * p.steps_done) / p.steps_total}%`;
    bar.append(fill);
    prog.append(bar, ` ${p.steps_done}/${p.steps_total}`);
    tr.append(prog);
    tr.append(el("td", {}, p.block_started || !p.can_start_block ? p.next : `start: ${p.next}`));
    tr.append(actionButtons(p));
    body.append(tr);
  }
}

function fmt(v, d = 2) {
  return v === null || v === undefined ? "–" : Number(v).toFixed(d);
}

async function loadReport() {
  if (!current) return;
  const summ = await api("GET", `/api/studies/${current}/summary`);
  $("report-n").textContent = `${summ.n_participants} participants`;
  const tb = $("report-table");
  tb.replaceChildren();
  for (const r of summ.table) {
    const tr = el("tr", { "data-metric": r.metric });
    tr.append(el("td", {}, r.title + (r.unit ? ` [${r.unit}]` : "")));
    tr.append(el("td", {}, `${fmt(r.mean_space_mouse)} ± ${fmt(r.sd_space_mouse)}`));
    tr.append(el("td", {}, `${fmt(r.mean_kinesthetic)} ± ${fmt(r.sd_kinesthetic)}`));
    tr.append(el("td", {}, String(r.n_pairs)));
    tr.append(el("td", {}, fmt(r.wilcoxon_w, 1)));
    tr.append(el("td", {}, fmt(r.p_value, 4)));
    tb.append(tr);
  }
  const t = Date.now();
  for (const name of ["tlx", "demos"]) {
    const img = $(`fig-${name}`);
    img.src = `/api/studies/${current}/report/${name}.png?t=${t}`;
    img.hidden = false;
  }
}

$("study-select").onchange = () => showStudy().catch(() => {});
$("refresh").onclick = () => loadStudies(current ?? undefined).catch(() => {});
$("load-report").onclick = () => loadReport().catch(() => {});

$("create-form").onsubmit = async (ev) => {
  ev.preventDefault();
  const conditions = [...document.querySelectorAll("input[name=cond]:checked")].map((x) => {
    const [method, variant] = x.value.split("/");
    return { method, variant };
  });
  const s = await api("POST", "/api/studies", {
    name: $("new-name").value,
    description: $("new-description").value,
    conditions,
    trials_per_condition: Number($("new-trials").value),
    weights_mode: $("new-weights").value,
    performance_scale: $("new-perf").value,
    seed: Number($("new-seed").value),
  }).catch(() => null);
  if (s) await loadStudies(s.id);
};

$("participant-form").onsubmit = async (ev) => {
  ev.preventDefault();
  const ok = await api("POST", `/api/studies/${current}/participants`, {
    code: $("new-code").value,
  }).catch(() => null);
  if (ok) {
    $("new-code").value = "";
    await showStudy();
  }
};

loadStudies().catch(() => {});
setInterval(() => {
  // Skip while the experimenter types a demo id into the table.
  if (current && !$("participants").contains(document.activeElement)) {
    showStudy({ background: true }).catch(() => {});
  }
}, 3000);
