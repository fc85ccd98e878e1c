/* gaitlib browser page: coverage, gait table, interpolated queries, 3D player.
 *
 * Talks only to this server's REST API (see server/API.md). The entry module: it loads
 * the data, polls /api/health (a new generation reloads everything) and wires the
 * controls; the parts are ES modules: common.js (helpers), header.js, coverage.js,
 * table.js, query.js, plots.js, viewer.js (the embedded player), selection.js (the URL).
 */
import { $, POLL_MS, getJSON, isNum, state } from "./common.js";
import { renderCoverage, renderLegend } from "./coverage.js";
import { renderHeader, renderHealth } from "./header.js";
import { startPlayhead } from "./playhead.js";
import { fillQueryFamilies, renderAxisInputs, runQuery, setQueryListener } from "./query.js";
import { installRouteForm } from "./route.js";
import { restoreFromUrl, selectPoint } from "./selection.js";
import { fillFilters, renderTable, renderTableHead } from "./table.js";
import { fillGhostOptions, installGhostPicker, installViewerKeys, renderViewer } from "./viewer.js";

function showLoadError(msg) {
  const box = $("#load-error");
  box.textContent = msg || "";
  box.hidden = !msg;
}

async function loadAll() {
  // the player first: its iframe (viser's client, its websocket, the tab's session) loads while the data does
  const viewerAsked = getJSON("/api/viewer");
  viewerAsked.then((v) => renderViewer(v.url)).catch(() => null);
  const [lib, gaits, viewer] = await Promise.allSettled([
    getJSON("/api/library"),
    getJSON("/api/gaits?limit=10000"),
    viewerAsked,
  ]);
  const errors = [];
  if (lib.status === "fulfilled") {
    state.library = lib.value;
    renderHeader(lib.value);
    renderCoverage(lib.value);
    fillFilters(lib.value);
    fillQueryFamilies(lib.value);
  } else errors.push(`library: ${lib.reason.message}`);
  if (gaits.status === "fulfilled") {
    state.gaits = gaits.value.gaits || [];
    if (isNum(gaits.value.total) && gaits.value.total > state.gaits.length) {
      errors.push(`showing ${state.gaits.length} of ${gaits.value.total} gaits`);
    }
    renderTable();
  } else errors.push(`gaits: ${gaits.reason.message}`);
  if (viewer.status === "fulfilled") renderViewer(viewer.value.url);
  else {
    renderViewer(null);
    errors.push(`viewer: ${viewer.reason.message}`);
  }
  fillGhostOptions(state.gaits);
  showLoadError(errors.length ? `Could not load everything \u2013 ${errors.join("; ")}` : "");
}

async function pollHealth() {
  try {
    const h = await getJSON("/api/health");
    renderHealth(h, null);
    if (state.generation !== null && h.generation !== state.generation) {
      state.generation = h.generation;
      await loadAll();
      document.body.dataset.generation = String(h.generation);
    } else if (state.generation === null) {
      state.generation = h.generation;
      document.body.dataset.generation = String(h.generation);
    }
  } catch (e) {
    renderHealth(null, e);
  } finally {
    setTimeout(pollHealth, POLL_MS);
  }
}

function init() {
  setQueryListener(selectPoint);
  installViewerKeys();
  installGhostPicker();
  installRouteForm();
  renderLegend();
  renderTableHead();
  $("#q-family").addEventListener("change", (ev) => renderAxisInputs(ev.target.value, null));
  $("#query-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    runQuery();
  });
  $("#filter-family").addEventListener("change", renderTable);
  $("#filter-status").addEventListener("change", renderTable);
  $("#filter-walks").addEventListener("change", renderTable);
  loadAll()
    .then(() => {
      if (state.library) restoreFromUrl();
    })
    .finally(() => {
      document.body.dataset.loaded = "true";
    });
  pollHealth();
  startPlayhead();
}

if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init);
else init();
