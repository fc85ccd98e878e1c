/* gaitlib page: the coverage grids (one per family); a solved cell queries its point. */

import { $, STATUSES, el, fmtAxis, fmtGrid, plural, walkState, walkText, whyUnusable } from "./common.js";
import { selectGait } from "./selection.js";

const LEGEND = [
  ["status-solved walk-walked", "solved, walked"],
  ["status-solved walk-fell", "solved, fell in simulation"],
  ["status-solved walk-not-simulated", "solved, not simulated"],
  ...STATUSES.filter((s) => s !== "solved").map((s) => [`status-${s}`, s]),
];

export function renderLegend() {
  const legend = $("#legend");
  legend.replaceChildren(
    ...LEGEND.map(([cls, label]) => el("span", { class: "legend-item" }, el("span", { class: `swatch ${cls}` }), label))
  );
}

function cellTitle(family, cell) {
  const lines = [`${family}: ${fmtGrid(cell.grid)}`, `status: ${cell.status}`];
  if (cell.gait_id) lines.push(`gait: ${cell.gait_id}`);
  if (cell.reason) lines.push(`reason: ${cell.reason}`);
  const walk = walkState(cell);
  if (walk) lines.push(`simulation: ${walkText(walk, cell.sim_reason)}`);
  const why = whyUnusable(cell);
  lines.push(why ? `not usable: ${why}` : "usable: its check passed and it walked");
  return lines.join("\n");
}

/** "3 gaits: 2 solved (2 walked, 0 fell, 0 not simulated), 1 failed" (and how many lie off the grid). */
function familySummary(fam) {
  const c = fam.counts || {};
  const w = fam.walks || {};
  const walks = c.solved ? ` (${w.walked ?? 0} walked, ${w.fell ?? 0} fell, ${w.not_simulated ?? 0} not simulated)` : "";
  const summary = STATUSES.filter((s) => c[s]).map((s) => `${c[s]} ${s}` + (s === "solved" ? walks : "")).join(", ");
  const extra = (fam.off_grid || []).length ? ` \u00b7 ${fam.off_grid.length} off-grid` : "";
  return `${plural(fam.total ?? 0, "gait")}${summary ? ": " + summary : ""}${extra}`;
}

/** One family's grid: rows = terrain axes (cartesian product), columns = speed. */
function renderFamilyCoverage(name, fam) {
  const axes = fam.axes || [];
  let col = axes.findIndex((a) => a.name === "speed");
  if (col < 0) col = axes.length - 1;
  const rowAxes = axes.map((a, i) => i).filter((i) => i !== col);
  const colAxis = axes[col];

  const byIndex = new Map();
  for (const c of fam.cells || []) byIndex.set((c.index || []).join(","), c);

  // the row keys: every combination of the non-speed axes' indices
  let rows = [[]];
  for (const i of rowAxes) {
    const next = [];
    for (const r of rows) axes[i].values.forEach((_, k) => next.push(r.concat([[i, k]])));
    rows = next;
  }
  rows.reverse(); // highest terrain value on top, like a plot

  const table = el("table", { class: "cov-grid", dataset: { family: name } });
  const axisName = (a) => (a.unit ? `${a.name} (${a.unit})` : a.name);
  const head = el("tr", null, el("th", { class: "corner" }, rowAxes.map((i) => axisName(axes[i])).join(" / ") || ""));
  for (const v of colAxis ? colAxis.values : []) head.append(el("th", { scope: "col" }, fmtAxis(colAxis.name, v)));
  table.append(el("thead", null, head));
  const body = el("tbody");
  for (const r of rows) {
    const label = r.map(([i, k]) => fmtAxis(axes[i].name, axes[i].values[k])).join(" / ");
    const tr = el("tr", null, el("th", { scope: "row" }, label));
    (colAxis ? colAxis.values : []).forEach((_, j) => {
      const idx = new Array(axes.length);
      for (const [i, k] of r) idx[i] = k;
      idx[col] = j;
      const cell = byIndex.get(idx.join(",")) || {
        index: idx,
        grid: Object.fromEntries(axes.map((a, i) => [a.name, a.values[idx[i]]])),
        status: "missing",
        gait_id: null,
        reason: "",
      };
      const walk = walkState(cell);
      const td = el("td", {
        class: `cell status-${cell.status}` + (walk ? ` walk-${walk}` : "") + (cell.status === "solved" ? " clickable" : ""),
        title: cellTitle(name, cell),
        tabindex: cell.status === "solved" ? "0" : null,
        dataset: {
          status: cell.status,
          walk: walk || "",
          usable: String(!whyUnusable(cell)),
          gaitId: cell.gait_id || "",
          grid: JSON.stringify(cell.grid),
          index: idx.join(","),
        },
      });
      if (cell.status === "solved") {
        const pick = () => selectGait(cell.gait_id);
        td.addEventListener("click", pick);
        td.addEventListener("keydown", (ev) => {
          if (ev.key === "Enter" || ev.key === " ") {
            ev.preventDefault();
            pick();
          }
        });
      }
      tr.append(td);
    });
    body.append(tr);
  }
  table.append(body);
  if (colAxis) {
    const unit = colAxis.unit; // from the family registry, via /api/library
    table.append(el("caption", { class: "axis-caption" }, unit ? `${colAxis.name} (${unit})` : colAxis.name));
  }

  return el(
    "div",
    { class: "family-coverage", id: `coverage-${name}`, dataset: { family: name } },
    el("h3", null, name, " ", el("span", { class: "muted" }, familySummary(fam))),
    el("div", { class: "cov-scroll" }, table),
    renderCertificates(name, fam)
  );
}

export function renderCoverage(lib) {
  const root = $("#coverage");
  const fams = lib.families || {};
  const names = Object.keys(fams).sort();
  root.replaceChildren(...names.map((n) => renderFamilyCoverage(n, fams[n])));
  if (!names.length) root.append(el("p", { class: "hint" }, "This library has no families."));
}

/** The label of a cell between grid points: the interval of every divided axis. */
function cellLabel(axes, cell) {
  const parts = axes.map((a, k) => {
    const i = cell[k];
    if (a.values.length < 2) return null;
    return `${a.name} ${fmtAxis(a.name, a.values[i])}\u2013${fmtAxis(a.name, a.values[i + 1])}`;
  });
  return parts.filter(Boolean).join(", ") || "the single grid point";
}

/** One chip per cell between grid points: its certificate passed, failed (what, where) or is missing. */
function renderCertificates(name, fam) {
  const axes = fam.axes || [];
  const box = el("div", { class: "cert-cells", dataset: { family: name } });
  if (fam.certificates === null || fam.certificates === undefined) {
    box.append(el("p", { class: "cert-none", dataset: { cert: "none" } },
      "\u26a0 Not certified: this library holds no cell certificates, so every lookup between grid points is uncertified (gaitlib certify LIB.h5)."));
    return box;
  }
  box.append(el("span", { class: "cert-title" }, "Cells between grid points:"));
  for (const c of fam.certificates) {
    const failures = c.failures || [];
    const walkWhy = c.walked === false ? `the centre fell${c.walk_reason ? ": " + c.walk_reason : ""}` : "";
    const title = [`${name}: ${cellLabel(axes, c.cell)}`, c.passed ? "certified: every check point passed and the centre walked" : "certificate failed:",
      ...failures, walkWhy].filter(Boolean).join("\n");
    box.append(el("span", { class: `cert ${c.passed ? "cert-passed" : "cert-failed"}`, title, tabindex: "0",
      dataset: { cert: c.passed ? "passed" : "failed", cell: (c.cell || []).join(",") } },
    `${c.passed ? "\u2713" : "\u2717"} ${cellLabel(axes, c.cell)}`));
  }
  return box;
}
