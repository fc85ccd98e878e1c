/* gaitlib page: the gait table (columns, client-side sorting like the server's, filters). */

import { $, STATUSES, el, fmtFixed, fmtGrid, fmtInt, fmtSci, isNum, state, statusBadge, walkState, walkText, whyUnusable } from "./common.js";
import { selectGait } from "./selection.js";

const COLUMNS = [
  { key: "gait_id", label: "gait id", type: "str" },
  { key: "family", label: "family", type: "str" },
  { key: "grid", label: "grid point", type: "grid", render: (r) => fmtGrid(r.grid) },
  { key: "status", label: "status", type: "str", render: (r) => statusBadge(r.status, walkState(r)) },
  { key: "solve_time_s", label: "solve time (s)", type: "num", render: (r) => fmtFixed(r.solve_time_s, 1) },
  { key: "iterations", label: "iterations", type: "num", render: (r) => fmtInt(r.iterations) },
  { key: "peak_torque_nm", label: "peak torque (N m)", type: "num", render: (r) => fmtFixed(r.peak_torque_nm, 1) },
  { key: "max_dynamics_residual", label: "max dyn. residual", type: "num", render: (r) => fmtSci(r.max_dynamics_residual) },
  { key: "speed_mps", label: "speed (m/s)", type: "num", render: (r) => fmtFixed(r.speed_mps, 3) },
  { key: "sim_success", label: "sim", type: "bool", render: renderSim },
  { key: "usable", label: "usable", type: "bool", render: renderUsable },
  { key: "reason", label: "why not usable", type: "str", render: renderReason },
];

function renderSim(r) {
  const walk = walkState(r);
  if (walk === "walked") return el("span", { class: "sim-ok", title: "walked every stride" }, "walked");
  if (walk === "fell") {
    const why = r.sim_reason || "no reason given";
    return el("span", { class: "sim-fail", title: `fell: ${why}` }, walkText("fell", why));
  }
  if (walk === "not-simulated") return el("span", { class: "sim-none", title: "solved, but never simulated: not usable" }, "not simulated");
  return el("span", { class: "muted", title: "not solved: not simulated" }, "\u2013");
}

function renderUsable(r) {
  const why = whyUnusable(r);
  return el("span", { class: why ? "usable-no" : "usable-yes", title: why ? `not usable: ${why}` : "its check passed and it walked" },
    why ? "no" : "yes");
}

/** The solver's reason when it did not solve, else why the simulation makes it unusable ("" when usable). */
function renderReason(r) {
  const text = r.reason || whyUnusable(r);
  return el("span", { class: "reason", title: text || null }, text);
}

/** The walks filter: "" all, "true" the gaits that walked, "false" every other one (as /api/gaits?walks). */
function walksMatch(r, walks) {
  return !walks || (r.walked === true) === (walks === "true");
}

function sortValue(row, col) {
  const v = row[col.key];
  if (col.type === "num") return isNum(v) ? v : null;
  if (col.type === "bool") return v === null || v === undefined ? null : v ? 1 : 0;
  if (col.type === "grid") return v ? Object.keys(v).sort().map((k) => v[k]) : null;
  return v === null || v === undefined ? null : String(v);
}

function compare(a, b) {
  if (Array.isArray(a)) {
    for (let i = 0; i < Math.max(a.length, b.length); i++) {
      const c = compare(a[i] ?? -Infinity, b[i] ?? -Infinity);
      if (c) return c;
    }
    return 0;
  }
  if (typeof a === "number" && typeof b === "number") return a - b;
  const x = String(a);
  const y = String(b);
  return x < y ? -1 : x > y ? 1 : 0; // code-point order, like the server's sort
}

function sortedRows(rows) {
  const col = COLUMNS.find((c) => c.key === state.sort.key) || COLUMNS[0];
  const dir = state.sort.dir;
  return rows
    .map((r, i) => [r, sortValue(r, col), i])
    .sort((x, y) => {
      // missing values last whatever the direction
      if (x[1] === null && y[1] === null) return x[2] - y[2];
      if (x[1] === null) return 1;
      if (y[1] === null) return -1;
      return dir * compare(x[1], y[1]) || compare(x[0].gait_id, y[0].gait_id);
    })
    .map((x) => x[0]);
}

export function renderTableHead() {
  const tr = $("#gaits-table thead tr");
  tr.replaceChildren(
    ...COLUMNS.map((c) => {
      const sorted = state.sort.key === c.key;
      const th = el(
        "th",
        {
          scope: "col",
          class: `sortable type-${c.type}`,
          dataset: { key: c.key },
          "aria-sort": sorted ? (state.sort.dir > 0 ? "ascending" : "descending") : "none",
          tabindex: "0",
          title: `sort by ${c.label}`,
        },
        c.label
      );
      const toggle = () => {
        if (state.sort.key === c.key) state.sort.dir = -state.sort.dir;
        else state.sort = { key: c.key, dir: 1 };
        renderTable();
      };
      th.addEventListener("click", toggle);
      th.addEventListener("keydown", (ev) => {
        if (ev.key === "Enter" || ev.key === " ") {
          ev.preventDefault();
          toggle();
        }
      });
      return th;
    })
  );
}

export function renderTable() {
  renderTableHead();
  const fam = $("#filter-family").value;
  const st = $("#filter-status").value;
  const walks = $("#filter-walks").value;
  const rows = state.gaits.filter((r) => (!fam || r.family === fam) && (!st || r.status === st) && walksMatch(r, walks));
  const body = $("#gaits-table tbody");
  body.replaceChildren(
    ...sortedRows(rows).map((r) =>
      el(
        "tr",
        { dataset: { gaitId: r.gait_id, status: r.status, family: r.family, walk: walkState(r) || "", usable: String(!whyUnusable(r)) },
          class: r.gait_id === state.selectedGait ? "clickable selected" : "clickable", tabindex: "0", title: "play it in the 3D player", onclick: () => selectGait(r.gait_id),
          onkeydown: (ev) => { if (ev.key === "Enter") selectGait(r.gait_id); } },
        COLUMNS.map((c) => {
          const content = c.render ? c.render(r) : r[c.key];
          const v = r[c.key];
          return el("td", { class: `col-${c.key} type-${c.type}`, dataset: isNum(v) ? { value: String(v) } : null }, content);
        })
      )
    )
  );
  if (!rows.length) body.append(el("tr", null, el("td", { colspan: COLUMNS.length, class: "hint" }, "no gaits")));
  $("#gaits-count").textContent = rows.length === state.gaits.length ? `(${rows.length})` : `(${rows.length} of ${state.gaits.length})`;
}

export function fillFilters(lib) {
  const fsel = $("#filter-family");
  const keep = fsel.value;
  fsel.replaceChildren(el("option", { value: "" }, "all"), ...Object.keys(lib.families || {}).sort().map((n) => el("option", { value: n }, n)));
  fsel.value = keep && (lib.families || {})[keep] ? keep : "";
  const ssel = $("#filter-status");
  const keepS = ssel.value;
  ssel.replaceChildren(el("option", { value: "" }, "all"), ...STATUSES.filter((s) => s !== "missing").map((s) => el("option", { value: s }, s)));
  ssel.value = keepS;
}
