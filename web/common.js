/* gaitlib page: shared state, DOM and fetch helpers, number formats.
 *
 * All text that comes from the API is inserted with textContent / attributes, never as HTML.
 */

export const STATUSES = ["solved", "failed", "infeasible", "timeout", "missing"];
// ?poll=SECONDS overrides the health poll interval (default 5 s).
export const POLL_MS = (() => {
  const s = parseFloat(new URLSearchParams(location.search).get("poll"));
  return Number.isFinite(s) && s > 0 ? s * 1000 : 5000;
})();

export const state = {
  generation: null,
  library: null,
  gaits: [],
  sort: { key: "gait_id", dir: 1 },
  viewerUrl: undefined,
  plots: [],
  queryParams: null,
};

export const $ = (sel) => document.querySelector(sel);

/** Create an element; string/number children become text nodes. */
export function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") e.className = v;
    else if (k === "dataset") Object.assign(e.dataset, v);
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

export class ApiError extends Error {
  constructor(message, status, field) {
    super(message);
    this.status = status;
    this.field = field;
  }
}

/** GET a JSON endpoint; a non-2xx answer throws ApiError with the server's `detail`. */
export async function getJSON(url) {
  let resp;
  try {
    resp = await fetch(url, { headers: { Accept: "application/json" }, cache: "no-store" });
  } catch (e) {
    throw new ApiError(`cannot reach the server (${e.message})`, 0, null);
  }
  let body = null;
  try {
    body = await resp.json();
  } catch (e) {
    body = null;
  }
  if (!resp.ok) {
    let detail = body && body.detail;
    if (Array.isArray(detail)) detail = detail.map((d) => d.msg || JSON.stringify(d)).join("; ");
    else if (detail && typeof detail !== "string") detail = JSON.stringify(detail);
    throw new ApiError(detail || `${resp.status} ${resp.statusText}`, resp.status, body && body.field);
  }
  if (body === null) throw new ApiError(`${url}: the answer is not JSON`, resp.status, null);
  return body;
}

export const isNum = (x) => typeof x === "number" && Number.isFinite(x);

export function fmtFixed(x, digits) {
  return isNum(x) ? x.toFixed(digits) : "\u2013";
}
export function fmtSci(x) {
  return isNum(x) ? x.toExponential(2) : "\u2013";
}
export function fmtInt(x) {
  return isNum(x) ? String(Math.round(x)) : "\u2013";
}
/** An axis value: signed for terrain axes (rise, gap), plain for speed. */
export function fmtAxis(name, v) {
  if (!isNum(v)) return String(v);
  const s = v.toFixed(3);
  return name !== "speed" && v > 0 ? "+" + s : s;
}
export function fmtGrid(grid) {
  if (!grid) return "";
  return Object.entries(grid).map(([k, v]) => `${k}=${fmtAxis(k, v)}`).join(", ");
}
export function fmtDate(iso) {
  if (!iso) return "\u2013";
  const d = new Date(iso);
  return isNaN(d) ? String(iso) : d.toISOString().replace("T", " ").replace(/\.\d+Z$/, "Z").replace(/:\d\dZ$/, "Z");
}
export function plural(n, word) {
  return `${n} ${word}${n === 1 ? "" : "s"}`;
}
/** What the simulation says of a solved gait or cell: "walked", "fell" or "not-simulated"
 * (null when it is not solved). Only a gait that walked is usable; the page never shows the others green. */
export function walkState(x) {
  if (!x || x.status !== "solved") return null;
  if (x.walked === true) return "walked";
  if (x.walked === false) return "fell";
  return "not-simulated";
}
/** "walked", "fell (reason)", "not simulated" ("" for null). */
export function walkText(walk, reason) {
  if (walk === "fell") return reason ? `fell (${reason})` : "fell";
  return walk === "walked" ? "walked" : walk === "not-simulated" ? "not simulated" : "";
}
export function statusBadge(status, walk) {
  const title = walk ? `${status}, ${walkText(walk)} in simulation` : null;
  return el("span", { class: `badge status-${status}` + (walk ? ` walk-${walk}` : ""), title, dataset: walk ? { walk } : null }, status);
}
/** Why a gait or cell is not usable ("" when it is): usable = its check passed (solved) and it walked. */
export function whyUnusable(x) {
  if (!x) return "";
  if (x.status !== "solved") return `${x.status}${x.reason ? ": " + x.reason : ""}`;
  const walk = walkState(x);
  if (walk === "walked") return "";
  return walk === "fell" ? `fell in simulation${x.sim_reason ? ": " + x.sim_reason : ""}` : "never simulated";
}
/** What is wrong with an answer ("" when it is certified): its failed certificate and uncertified corners. */
export function answerWarnings(res) {
  const out = (res.uncertified || []).map((u) => `corner ${u.gait_id} is uncertified (${u.reason})`);
  const cert = res.certificate;
  if (cert && !cert.passed) out.push(...((cert.failures || []).length ? cert.failures : ["its certificate failed"]));
  return out;
}
/** A short random token (per page load: the iframe's viewer carries it, so the server drives this tab's). */
export function newToken() {
  const a = new Uint8Array(12);
  crypto.getRandomValues(a);
  return Array.from(a, (b) => b.toString(16).padStart(2, "0")).join("");
}
/** POST JSON; a non-2xx answer throws ApiError with the server's `detail`. */
export async function postJSON(url, body) {
  let resp;
  try {
    resp = await fetch(url, { method: "POST", headers: { "Content-Type": "application/json", Accept: "application/json" }, body: JSON.stringify(body) });
  } catch (e) {
    throw new ApiError(`cannot reach the server (${e.message})`, 0, null);
  }
  const doc = await resp.json().catch(() => null);
  if (!resp.ok) throw new ApiError((doc && doc.detail) || `${resp.status} ${resp.statusText}`, resp.status, doc && doc.field);
  return doc;
}
