// Participant page: shows the current instruction and, when due, the NASA-TLX form.
// URL: /study/{studyId}/participant/{code}. Polls the server; the server validates every answer.
"use strict";

const parts = location.pathname.split("/").filter(Boolean);
const studyId = parts[1];
const code = decodeURIComponent(parts[3]);
const base = `/api/studies/${studyId}/participants/${encodeURIComponent(code)}`;

const $ = (id) => document.getElementById(id);
let shownKey = null; // step + progress currently rendered
let ratings = {};    // subscale -> value
let answers = {};    // pair index -> {left, right, winner, answered_at}
let pairs = [];
let startedAt = null;

function el(tag, attrs = {}, text = "") {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text) e.textContent = text;
  return e;
}

function renderScales(view) {
  const box = $("scales");
  box.replaceChildren();
  for (const s of view.subscales) {
    const div = el("div", { class: "scale", "data-scale": s.key });
    div.append(el("strong", {}, s.title));
    div.append(el("div", { class: "def" }, s.definition));
    const row = el("div", { class: "marks" });
    row.append(el("span", { class: "end" }, s.left));
    for (const v of view.marks) {
      const b = el("button", {
        type: "button",
        class: "mark" + (v === 50 ? " mid" : ""),
        "data-subscale": s.key,
        "data-value": String(v),
        "aria-label": `${s.title} ${v}`,
        title: String(v),
      });
      b.addEventListener("click", () => {
        ratings[s.key] = v;
        row.querySelectorAll(".mark").forEach((m) => m.classList.toggle("selected", m === b));
      });
      row.append(b);
    }
    row.append(el("span", { class: "end right" }, s.right));
    div.append(row);
    box.append(div);
  }
}

function renderPairs(view) {
  const box = $("pairs");
  box.replaceChildren();
  pairs = view.pairs;
  if (!pairs.length) return;
  box.append(el("p", {}, "Which of the two contributed more to the workload of the task?"));
  pairs.forEach(([left, right], i) => {
    const row = el("div", { class: "pair", "data-pair": String(i) });
    row.append(el("span", {}, `${i + 1}. `));
    for (const side of [left, right]) {
      const b = el("button", { type: "button", "data-winner": side }, view.pair_titles[side]);
      b.addEventListener("click", () => {
        answers[i] = { left, right, winner: side, answered_at: Date.now() / 1000 };
        row.querySelectorAll("button").forEach((x) => x.classList.toggle("selected", x === b));
      });
      row.append(b);
      if (side === left) row.append(el("span", {}, " or "));
    }
    box.append(row);
  });
}

function render(view) {
  const key = `${view.step}:${view.progress.join("/")}`;
  if (key === shownKey) return;
  shownKey = key;
  $("instruction").textContent = view.instruction;
  $("form-error").textContent = "";
  const isForm = view.step === "tlx" || view.step === "weights";
  $("tlx-form").hidden = !isForm;
  $("tlx-form").dataset.step = view.step;
  if (isForm) {
    $("done").hidden = true;
    ratings = {};
    answers = {};
    startedAt = Date.now() / 1000;
    renderPairs(view);
    renderScales(view);
  }
}

async function poll() {
  try {
    const r = await fetch(`${base}/view`);
    const body = await r.json();
    if (!r.ok) {
      $("instruction").textContent = body.detail || "This participant page is not available.";
    } else {
      render(body);
    }
  } catch (err) {
    $("instruction").textContent = "Cannot reach the study server; retrying…";
  }
}

$("tlx-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const step = $("tlx-form").dataset.step;
  const comparisons = Object.keys(answers).sort((a, b) => a - b).map((k) => answers[k]);
  const body = { started_at: startedAt };
  let url = `${base}/tlx`;
  if (step === "weights") {
    url = `${base}/weights`;
    body.comparisons = comparisons;
  } else {
    body.ratings = ratings;
    if (pairs.length) body.comparisons = comparisons;
  }
  $("submit").disabled = true;
  try {
    const r = await fetch(url, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body),
    });
    const res = await r.json();
    if (!r.ok) {
      const d = res.detail;
      $("form-error").textContent = typeof d === "string" ? d : Array.isArray(d) ? d.map((x) => x.msg ?? JSON.stringify(x)).join("; ") : JSON.stringify(d);
    } else {
      $("done").hidden = false;
      $("done").textContent = "Thank you, your answers were saved.";
      shownKey = null;
      await poll();
    }
  } finally {
    $("submit").disabled = false;
  }
});

poll();
setInterval(poll, 2000);
