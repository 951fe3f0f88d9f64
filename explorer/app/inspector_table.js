// The match inspector's table (an anywidget ES module, no build step): the rows of one page
// (Python sorts, filters and pages them, explorer/app/inspector.py), a header that sorts on a
// click, rows that select on a click. Python -> JS: columns, rows (lists of numbers; residual
// null when unknown, inlier 1 / 0 / -1), selected (a row index or -1), sort_by, descending.
// JS -> Python: model.send({type: "row", index}) and ({type: "sort", column}).

function cell(column, v) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  if (column === "index") return String(v);
  if (column === "inlier") return v > 0 ? "inlier" : v === 0 ? "outlier" : "–";
  if (column === "residual") return v.toFixed(2);
  return v.toFixed(1);
}

function render({ model, el }) {
  const wrap = document.createElement("div");
  wrap.className = "ex-inspector-scroll";
  const table = document.createElement("table");
  table.className = "ex-inspector-table";
  wrap.appendChild(table);
  el.appendChild(wrap);

  function draw() {
    const columns = model.get("columns"), rows = model.get("rows"), selected = model.get("selected");
    const sortBy = model.get("sort_by"), desc = model.get("descending");
    const head = columns
      .map((c) => {
        const arrow = c === sortBy ? (desc ? " ▼" : " ▲") : "";
        return `<th data-column="${c}" class="ex-sort${c === sortBy ? " ex-sorted" : ""}">${c}${arrow}</th>`;
      })
      .join("");
    const body = rows
      .map((r) => {
        const idx = r[0];
        const cls = ["ex-inspector-row"];
        if (idx === selected) cls.push("ex-selected-row");
        if (r[2] === 0) cls.push("ex-outlier-row");
        const tds = r.map((v, j) => `<td>${cell(columns[j], v)}</td>`).join("");
        return `<tr class="${cls.join(" ")}" data-index="${idx}">${tds}</tr>`;
      })
      .join("");
    table.innerHTML = `<thead><tr>${head}</tr></thead><tbody>${body}</tbody>`;
    table.dataset.rows = String(rows.length);
    table.dataset.selected = String(selected);
    table.dataset.sortBy = sortBy;
    table.dataset.descending = desc ? "1" : "0";
  }

  table.addEventListener("click", (ev) => {
    const th = ev.target.closest("th");
    if (th) return model.send({ type: "sort", column: th.dataset.column });
    const tr = ev.target.closest("tr.ex-inspector-row");
    if (tr) model.send({ type: "row", index: Number(tr.dataset.index) });
  });
  for (const name of ["columns", "rows", "selected", "sort_by", "descending"]) model.on(`change:${name}`, draw);
  draw();
}

export default { render };
