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
