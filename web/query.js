/* gaitlib page: the query form (axis inputs from the coverage), the interpolated gait and its CSV link. */

import { $, answerWarnings, el, fmtAxis, fmtFixed, fmtGrid, fmtSci, getJSON, isNum, state } from "./common.js";
import { drawPlots } from "./plots.js";

let onAnswer = null;
/** Who hears of a query answered from the form (the selection: URL and player). */
export function setQueryListener(fn) {
  onAnswer = fn;
}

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
      title: `${a.name} in ${unit || "grid units"}, from ${lo} to ${hi}`,
      id: `q-axis-${a.name}`,
      name: a.name,
      type: "number",
      min: lo,
      max: hi,
      step: step,
      value: String(+val.toFixed(10)),
      required: true,
      dataset: { axis: a.name, unit },
    });
    box.append(
      el(
        "label",
        { class: "axis-input" },
        `${a.name}${unit ? " (" + unit + ")" : ""} `,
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

/** The form's fields as people read them (the API's parameter names stay out of messages). */
const FIELD_LABELS = { rate_hz: "Rate", family: "Family", allow_uncertified: "Blend uncertified cells" };
function fieldInput(field) {
  if (!field) return null;
  return field === "rate_hz" ? $("#q-rate") : field === "family" ? $("#q-family") : $(`#q-axis-${field}`);
}
function fieldLabel(field) {
  return FIELD_LABELS[field] || field;
}

function clearFieldErrors() {
  document.querySelectorAll("#query-form .field-error").forEach((e) => e.remove());
  document.querySelectorAll("#query-form [aria-invalid]").forEach((e) => e.removeAttribute("aria-invalid"));
}

/** A plain-language message at the field it is about (and in the box under the form). */
function showQueryError(msg, field, status) {
  const box = $("#query-error");
  clearFieldErrors();
  box.textContent = msg || "";
  box.hidden = !msg;
  box.dataset.status = status ? String(status) : "";
  box.dataset.field = field || "";
  const input = fieldInput(field);
  if (msg && input) {
    input.setAttribute("aria-invalid", "true");
    input.closest("label").append(el("span", { class: "field-error", role: "alert" }, msg));
  }
}

/** The warning over an answer that is not certified (a failed certificate, corners that did not walk). */
function showQueryWarning(res) {
  const box = $("#query-warning");
  const list = res ? answerWarnings(res) : [];
  box.textContent = list.length
    ? `\u26a0 Uncertified ${res.exact ? "gait" : "blend"}, shown because \u201cblend uncertified cells\u201d is ticked: ${list.join("; ")}. Do not send it to a robot unchecked.`
    : "";
  box.hidden = !list.length;
}

/** Fields the browser can judge before asking: empty or not a number (the server judges the ranges). */
function checkFields() {
  const inputs = [...document.querySelectorAll("#q-axes input"), $("#q-rate")];
  for (const i of inputs) {
    const field = i.name;
    const name = fieldLabel(field);
    const unit = i.dataset.unit || (field === "rate_hz" ? "Hz" : "");
    const range = `${i.min} to ${i.max}${unit ? " " + unit : ""}`;
    if (i.value.trim() === "") return [`Enter a ${name} (from ${range}).`, field];
    const v = Number(i.value);
    if (!Number.isFinite(v)) return [`${name} must be a number (from ${range}).`, field];
  }
  return null;
}

/** The server's message in plain words: the field named as on the form, no status codes. */
function plainMessage(e) {
  let msg = e.message || "the query failed";
  for (const [api, label] of Object.entries(FIELD_LABELS)) msg = msg.split(api).join(label);
  if (e.status === 409 && e.field === "allow_uncertified") msg += " Tick \u201cblend uncertified cells\u201d to see it anyway, with a warning.";
  return msg.charAt(0).toUpperCase() + msg.slice(1);
}

function markStale(stale) {
  $("#query-plot").classList.toggle("stale", stale);
  $("#query-stale").hidden = !stale || !state.plots.length;
}

let querySeq = 0;
/** Ask /api/query with the form's point; `fromSelection`: a selected stored gait (it drives the player itself). */
export async function runQuery({ fromSelection = false, push = true } = {}) {
  const bad = checkFields();
  if (bad) {
    showQueryError(bad[0], bad[1], null);
    markStale(true);
    return;
  }
  const params = queryParams();
  const seq = ++querySeq;
  const btn = $("#q-submit");
  btn.disabled = true;
  btn.textContent = "Querying\u2026";
  showQueryError("");
  try {
    const res = await getJSON(`/api/query?${params}`);
    if (seq !== querySeq) return;
    state.queryParams = params;
    showQueryWarning(res);
    markStale(false);
    renderQueryResult(res, params);
    if (!fromSelection && onAnswer) onAnswer(res.family, res.point, { push });
  } catch (e) {
    if (seq !== querySeq) return;
    showQueryError(plainMessage(e), e.field, e.status);
    markStale(true); // the last good answer stays, marked as such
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
  const warnings = answerWarnings(res);
  const cert = res.certificate;
  add("certificate", el("span", { class: `badge ${warnings.length ? "uncertified" : "certified"}`, dataset: { passed: String(!warnings.length) },
    title: warnings.join("\n") || (cert && cert.kind === "gait" ? "a grid point: its gait passed its check and walked" : "its cell passed its certificate") },
  warnings.length ? `not certified: ${warnings.length} problem${warnings.length === 1 ? "" : "s"}` : "certified"));
  if (res.check && res.check.figures) {
    add("dense check", el("span", { class: `badge ${res.check.passed ? "certified" : "uncertified"}` },
      res.check.passed ? "passed" : `failed: ${res.check.failures.join(", ")}`));
    add("max dyn. residual", fmtSci(res.check.figures.residual.value));
  }
  $("#query-result").classList.toggle("uncertified", warnings.length > 0);
  const link = $("#csv-link");
  const csvParams = new URLSearchParams(params);
  csvParams.delete("check"); // the CSV endpoint takes the trajectory parameters only
  link.href = `/api/query.csv?${csvParams}`;
  const name = `${res.family}-${Object.entries(res.point || {}).map(([k, v]) => `${k}${fmtAxis(k, v)}`).join("-")}.csv`;
  link.setAttribute("download", name);
  $("#query-result").hidden = false;
  drawPlots(res);
}
