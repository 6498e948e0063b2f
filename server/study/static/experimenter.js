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

async function api(method, url, body) {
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
    $("error").textContent = msg;
    throw new Error(msg);
  }
  $("error").textContent = "";
  return data;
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
  start.onclick = () => api("POST", `${base}/blocks`, { new_session: false }).then(showStudy);
  td.append(start);
  if (p.block_started && p.next_kind === "practice") {
    const b = el("button", { type: "button", "data-action": "practice" }, "Practice done");
    b.onclick = () => api("POST", `${base}/practice`).then(showStudy);
    td.append(b);
  }
  if (p.block_started && p.next_kind === "trial") {
    const input = el("input", { type: "number", min: "0", placeholder: "demo id", size: "6" });
    const b = el("button", { type: "button", "data-action": "link" }, "Link demo");
    b.onclick = () =>
      api("POST", `${base}/demos`, { demo_id: Number(input.value) }).then(showStudy);
    td.append(input, b);
  }
  const link = el("a", { href: p.participant_page, target: "_blank" }, "participant page");
  td.append(" ", link);
  return td;
}

async function showStudy() {
  current = $("study-select").value || null;
  $("study-panel").hidden = !current;
  $("report-panel").hidden = !current;
  if (!current) return;
  const s = await api("GET", `/api/studies/${current}`);
  $("study-title").textContent = `${s.name}${s.description ? " — " + s.description : ""}`;
  const c = s.config;
  $("study-config").textContent =
    `Conditions: ${s.conditions.map((x) => x.title).join("; ")}. ` +
    `${c.trials_per_condition} recorded demos per condition` +
    `${c.practice_per_method ? ", one unrecorded practice run per method" : ""}. ` +
    `TLX weights: ${c.weights_mode === "once" ? "once per participant" : "per condition"}; ` +
    `performance scale ${c.performance_scale}.`;
  const body = $("participants");
  body.replaceChildren();
  for (const p of s.participants) {
    const tr = el("tr", { "data-code": p.code });
    tr.append(el("td", {}, p.code));
    tr.append(el("td", {}, p.order_labels.join(" → ")));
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
  if (current && !$("participants").contains(document.activeElement)) showStudy().catch(() => {});
}, 3000);
