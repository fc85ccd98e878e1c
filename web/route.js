/* gaitlib page: plan a route (GET /api/plan) and play it in the player.
 *
 * The route's text is the selection (?route=... in the URL, so a link opens it); the answer's summary,
 * its pieces (legs and the stored transitions between them) and its warnings are shown here, and the
 * page's player plays the route once over its whole terrain.
 */

import { $, el, fmtFixed, fmtSci, getJSON } from "./common.js";
import { driveViewer } from "./viewer.js";

function show(box, text) {
  box.textContent = text || "";
  box.hidden = !text;
}

function pieceStatus(row) {
  if (row.kind === "transition") return row.usable ? "transition, usable" : `transition, ${row.status}${row.usable === false ? ", not usable" : ""}`;
  if (row.certificate) return row.certificate.passed ? "certified" : "certificate failed";
  return row.uncertified && row.uncertified.length ? "uncertified" : "stored gait";
}

function renderRoute(res) {
  const legs = res.legs.filter((r) => r.kind === "leg").length;
  const summary = $("#route-summary");
  summary.replaceChildren(
    ...[["Legs", `${legs} legs, ${res.legs.length - legs} transitions`],
      ["Duration", `${fmtFixed(res.duration_s, 2)} s, ${res.samples} samples`],
      ["Distance", `${fmtFixed(res.distance_m, 2)} m`],
      ["Touchdowns", String(res.events.length)],
      ["Largest jump at a junction", `|\u0394q| ${fmtSci(res.max_dq)}, |\u0394v| ${fmtSci(res.max_dv)}`],
      ["Certified", res.certified ? "yes" : "no"]].map(([k, v]) => el("div", {}, el("dt", {}, k), el("dd", {}, v))));
  $("#route-legs tbody").replaceChildren(...res.legs.map((r) => el("tr", { "data-kind": r.kind },
    el("td", {}, String(r.piece)), el("td", {}, r.kind === "leg" ? r.text : `${r.from} \u2192 ${r.to}`),
    el("td", {}, fmtFixed(r.t0, 2)), el("td", {}, fmtFixed(r.t1, 2)), el("td", {}, pieceStatus(r)))));
  $("#route-result").hidden = false;
  show($("#route-warning"), res.uncertified.length
    ? `\u26a0 Uncertified: ${res.uncertified.map((u) => `${u.gait_id} (${u.reason})`).join("; ")}` : "");
}

/** Plan the route in the form, show it, and play it in the player; the URL names it. */
export async function runRoute({ push = true } = {}) {
  const text = $("#route-text").value.trim();
  show($("#route-error"), "");
  if (!text) {
    show($("#route-error"), "Enter a route: legs such as flat:speed=0.5:strides=2 separated by ';'.");
    return null;
  }
  const allow = $("#route-allow-uncertified").checked;
  const url = `/api/plan?route=${encodeURIComponent(text)}&allow_uncertified=${allow}`;
  const next = new URLSearchParams(location.search);
  for (const k of [...next.keys()]) if (k !== "poll") next.delete(k);
  next.set("route", text);
  const link = `${location.pathname}?${next}`;
  if (push && link !== `${location.pathname}${location.search}`) history.pushState(null, "", link);
  try {
    const res = await getJSON(url);
    renderRoute(res);
    driveViewer({ route: text });
    return res;
  } catch (e) {
    show($("#route-error"), `The route was not planned: ${e.message}`);
    return null;
  }
}

export function installRouteForm() {
  $("#route-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    runRoute();
  });
}

/** ?route=... in the URL: fill the form and plan it (a shared link). */
export function restoreRoute(params) {
  const text = params.get("route");
  if (!text) return false;
  $("#route-text").value = text;
  runRoute({ push: false });
  $("#viewer-section").scrollIntoView({ block: "start" });
  return true;
}
