/* gaitlib page: the query form (axis inputs from the coverage), the interpolated gait and its CSV link. */

import { $, el, fmtAxis, fmtFixed, fmtGrid, fmtSci, getJSON, isNum, state } from "./common.js";
import { clearPlots, drawPlots } from "./plots.js";

/** A step for an axis input: a tenth of the grid spacing, rounded down to a power of ten. */
function axisStep(values) {
  let d = Infinity;
  for (let i = 1; i < values.length; i++) d = Math.min(d, Math.abs(values[i] - values[i - 1]));
  if (!Number.isFinite(d) || d === 0) d = Math.max(Math.abs(values[0] || 0), 0.1);
  return Math.pow(10, Math.floor(Math.log10(d / 10)));
}


export function renderAxisInputs(family, grid) {
  const fam = (state.library.families || {})[family];
  const box = $("#q-axes");
  box.replaceChildren();
  if (!fam) return;
  // a default point: the given one, else the first solved cell, else the axis minimum
  const solved = (fam.cells || []).find((c) => c.status === "solved");
  const def = grid || (solved ? solved.grid : {});
  // terrain axes first, speed last
  const axes = [...(fam.axes || [])].sort((a, b) => (a.name === "speed") - (b.name === "speed"));
  for (const a of axes) {
    const lo = Math.min(...a.values);
    const hi = Math.max(...a.values);
    const step = axisStep(a.values);
    const val = isNum(def[a.name]) ? def[a.name] : lo;
    const unit = a.unit || ""; // from the family registry, via /api/library
    const input = el("input", {
      id: `q-axis-${a.name}`,
      name: a.name,
      type: "number",
      min: lo,
      max: hi,
      step: step,
      value: String(+val.toFixed(10)),
      required: true,
      dataset: { axis: a.name },
    });
    box.append(
      el(
        "label",
        { class: "axis-input" },
        `${a.name} `,
        input,
        el("span", { class: "range" }, `${unit} [${fmtAxis(a.name, lo)}, ${fmtAxis(a.name, hi)}]`)
      )
    );
  }
}

export function fillQueryFamilies(lib) {
  const sel = $("#q-family");
  const keep = sel.value;
  const keepGrid = keep ? currentGrid() : null;
  const names = Object.keys(lib.families || {}).sort();
  sel.replaceChildren(...names.map((n) => el("option", { value: n }, n)));
  if (keep && names.includes(keep)) {
    sel.value = keep;
    renderAxisInputs(keep, keepGrid);
  } else if (names.length) {
    // prefer a family with a solved gait
    const first = names.find((n) => (lib.families[n].cells || []).some((c) => c.status === "solved")) || names[0];
    sel.value = first;
    renderAxisInputs(first, null);
  } else {
    $("#q-axes").replaceChildren();
  }
}

function currentGrid() {
  const g = {};
  document.querySelectorAll("#q-axes input").forEach((i) => {
    const v = parseFloat(i.value);
    if (Number.isFinite(v)) g[i.name] = v;
  });
  return g;
}

export function setQueryForm(family, grid) {
  $("#q-family").value = family;
  renderAxisInputs(family, grid);
}

function queryParams() {
  const p = new URLSearchParams();
  p.set("family", $("#q-family").value);
  document.querySelectorAll("#q-axes input").forEach((i) => p.set(i.name, i.value.trim()));
  p.set("rate_hz", $("#q-rate").value.trim());
  if ($("#q-allow-uncertified").checked) p.set("allow_uncertified", "true");
  if ($("#q-check").checked) p.set("check", "true");
  return p;
}

function showQueryError(msg) {
  const box = $("#query-error");
  box.textContent = msg || "";
  box.hidden = !msg;
}

/** The warning over a blend that used corners which did not walk ("" hides it). */
function showQueryWarning(uncertified) {
  const box = $("#query-warning");
  const list = uncertified || [];
  box.textContent = list.length
    ? `Uncertified blend: ${list.map((u) => `${u.gait_id} (${u.reason})`).join("; ")}. Do not send it to a robot unchecked.`
    : "";
  box.hidden = !list.length;
}

let querySeq = 0;
export async function runQuery() {
  const params = queryParams();
  const seq = ++querySeq;
  const btn = $("#q-submit");
  btn.disabled = true;
  btn.textContent = "Querying\u2026";
  showQueryError("");
  showQueryWarning([]);
  try {
    const res = await getJSON(`/api/query?${params}`);
    if (seq !== querySeq) return;
    state.queryParams = params;
    renderQueryResult(res, params);
  } catch (e) {
    if (seq !== querySeq) return;
    $("#query-result").hidden = true;
    clearPlots();
    const where = e.field ? ` (field: ${e.field})` : "";
    const hint = e.field === "allow_uncertified" ? "\nTick \u201callow uncertified corners\u201d to blend it anyway." : "";
    showQueryError(e.status ? `Error ${e.status}: ${e.message}${where}${hint}` : e.message);
  } finally {
    if (seq === querySeq) {
      btn.disabled = false;
      btn.textContent = "Query";
    }
  }
}

function renderQueryResult(res, params) {
  const sum = $("#query-summary");
  sum.replaceChildren();
  const add = (label, ...value) => sum.append(el("div", null, el("dt", null, label), el("dd", null, ...value)));
  add("point", `${res.family}: ${fmtGrid(res.point)}`);
  add("duration", `${fmtFixed(res.duration_s, 3)} s`);
  add("speed", `${fmtFixed(res.speed_mps, 3)} m/s`);
  if (Array.isArray(res.stride)) add("stride", `dx ${fmtFixed(res.stride[0], 3)} m, dz ${fmtFixed(res.stride[1], 3)} m`);
  add("samples", `${(res.t || []).length} at ${res.rate_hz} Hz`);
  add("kind", el("span", { class: `badge ${res.exact ? "exact" : "blend"}` }, res.exact ? "exact (grid point)" : "blend"));
  const bad = new Map((res.uncertified || []).map((u) => [u.gait_id, u.reason]));
  const src = el("ul", { class: "sources" });
  for (const s of res.sources || []) {
    const why = bad.get(s.gait_id);
    src.append(el("li", { class: why ? "uncertified" : null, title: why ? `uncertified: ${why}` : null, dataset: { gaitId: s.gait_id } },
      el("code", null, s.gait_id), ` \u00d7 ${fmtFixed(s.weight, 3)}`, why ? el("span", { class: "flag" }, " \u26a0 uncertified") : null));
  }
  add("sources", src);
  if (bad.size) add("certified", el("span", { class: "badge uncertified" }, `no: ${bad.size} corner${bad.size === 1 ? "" : "s"} did not walk`));
  showQueryWarning(res.uncertified);
  if (res.check && res.check.figures) {
    add("dense check", el("span", { class: `badge ${res.check.passed ? "solved" : "uncertified"}` },
      res.check.passed ? "passed" : `failed: ${res.check.failures.join(", ")}`));
    add("max dyn. residual", fmtSci(res.check.figures.residual.value));
  }
  const link = $("#csv-link");
  const csvParams = new URLSearchParams(params);
  csvParams.delete("check"); // the CSV endpoint takes the trajectory parameters only
  link.href = `/api/query.csv?${csvParams}`;
  const name = `${res.family}-${Object.entries(res.point || {}).map(([k, v]) => `${k}${fmtAxis(k, v)}`).join("-")}.csv`;
  link.setAttribute("download", name);
  $("#query-result").hidden = false;
  drawPlots(res);
}
