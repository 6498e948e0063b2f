// Small DOM helpers shared by the page's panels.

export const $ = (id) => document.getElementById(id);
export const fmt = (x, d = 1) => (x === null || x === undefined ? "–" : Number(x).toFixed(d));

export function cell(tr, content) {
  const td = document.createElement("td");
  if (content instanceof Node) td.appendChild(content); else td.textContent = content;
  tr.appendChild(td);
  return td;
}

export function button(label, title, onClick) {
  const b = document.createElement("button");
  b.type = "button";
  b.textContent = label;
  b.title = title;
  b.addEventListener("click", onClick);
  return b;
}

/** Refill a <select> with one option per item (value: its id, text: label(item)), or one
 * `empty` option when there are none; the chosen value stays when it still exists. */
export function fillSelect(sel, items, label, empty) {
  const keep = sel.value;
  sel.replaceChildren();
  for (const item of items.length ? items : [null]) {
    const o = document.createElement("option");
    o.value = item === null ? "" : String(item.id);
    o.textContent = item === null ? empty : label(item);
    sel.appendChild(o);
  }
  if ([...sel.options].some((o) => o.value === keep)) sel.value = keep;
}
