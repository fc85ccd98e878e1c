/* gaitlib page: the selection (a stored gait, or a point of a family's grid), kept in the URL.
 *
 * ?gait=ID selects a stored gait (a table row or a coverage cell): its row and cell are
 * highlighted, the query form is set to its grid point and queried, and the player plays it.
 * ?family=F&speed=..&rise=.. selects a query point: the form is filled and queried, and the
 * player plays the interpolated gait.  ?route=... plans a route and plays it (route.js).  The URL is updated on every selection (so it can be
 * shared; ?poll stays), and a URL opened in a fresh tab restores it.
 */

import { $, state } from "./common.js";
import { runQuery, setQueryForm } from "./query.js";
import { restoreRoute } from "./route.js";
import { driveViewer } from "./viewer.js";

const KEEP = ["poll"]; // page options that are not part of the selection

function setUrl(params, push) {
  const cur = new URLSearchParams(location.search);
  const next = new URLSearchParams();
  for (const k of KEEP) if (cur.has(k)) next.set(k, cur.get(k));
  for (const [k, v] of params) next.set(k, v);
  const url = `${location.pathname}?${next}`;
  if (url === `${location.pathname}${location.search}`) return;
  if (push) history.pushState(null, "", url);
  else history.replaceState(null, "", url);
}

function highlight(gaitId) {
  state.selectedGait = gaitId;
  document.querySelectorAll(".cell.selected, #gaits-table tbody tr.selected").forEach((e) => e.classList.remove("selected"));
  if (!gaitId) return;
  document.querySelectorAll(".cell[data-gait-id], #gaits-table tbody tr[data-gait-id]").forEach((e) => {
    if (e.dataset.gaitId === gaitId) e.classList.add("selected");
  });
}

/** Select a stored gait: URL, highlights, the query at its grid point (plots) and the player. */
export function selectGait(gaitId, { push = true, scroll = true } = {}) {
  const row = state.gaits.find((r) => r.gait_id === gaitId);
  if (!row) return false;
  setUrl([["gait", gaitId]], push);
  highlight(gaitId);
  driveViewer({ gait_id: gaitId });
  if (row.status === "solved" && row.grid && (state.library.families || {})[row.family]) {
    setQueryForm(row.family, row.grid);
    runQuery({ fromSelection: true });
  }
  if (scroll) $("#viewer-section").scrollIntoView({ behavior: "smooth", block: "start" });
  return true;
}

/** A query answered at `point`: the URL names it and the player plays it. */
export function selectPoint(family, point, { push = true } = {}) {
  setUrl([["family", family], ...Object.entries(point).map(([k, v]) => [k, String(v)])], push);
  highlight(null);
  driveViewer({ family, point });
}

/** Restore the selection of the URL (after the data loaded, and on back/forward). */
export function restoreFromUrl() {
  const p = new URLSearchParams(location.search);
  if (restoreRoute(p)) return true; // ?route=...: a planned route, played in the player
  if (p.get("gait")) return selectGait(p.get("gait"), { push: false }); // a shared link shows its player
  const family = p.get("family");
  if (family && (state.library.families || {})[family]) {
    const grid = {};
    for (const a of state.library.families[family].axes || []) {
      const v = parseFloat(p.get(a.name));
      if (Number.isFinite(v)) grid[a.name] = v;
    }
    setQueryForm(family, grid);
    runQuery({ push: false });
    $("#viewer-section").scrollIntoView({ block: "start" });
    return true;
  }
  return false;
}

window.addEventListener("popstate", () => {
  if (state.library) restoreFromUrl();
});
