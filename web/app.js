/* gaitlib browser page: coverage, gait table, interpolated queries, 3D player.
 *
 * Talks only to this server's REST API (see server/API.md). All text that comes
 * from the API is inserted with textContent / attributes, never as HTML.
 */
(function () {
  "use strict";

  const STATUSES = ["solved", "failed", "infeasible", "timeout", "missing"];
  const AXIS_UNITS = { speed: "m/s", rise: "m", gap: "m" };
  // ?poll=SECONDS overrides the health poll interval (default 5 s).
  const POLL_MS = (() => {
    const s = parseFloat(new URLSearchParams(location.search).get("poll"));
    return Number.isFinite(s) && s > 0 ? s * 1000 : 5000;
  })();

  const state = {
    generation: null,
    library: null,
    gaits: [],
    sort: { key: "gait_id", dir: 1 },
    viewerUrl: undefined,
    plots: [],
    queryParams: null,
  };

  // ------------------------------------------------------------ helpers
  const $ = (sel) => document.querySelector(sel);

  /** Create an element; string/number children become text nodes. */
  function el(tag, attrs, ...children) {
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

  class ApiError extends Error {
    constructor(message, status, field) {
      super(message);
      this.status = status;
      this.field = field;
    }
  }

  /** GET a JSON endpoint; a non-2xx answer throws ApiError with the server's `detail`. */
  async function getJSON(url) {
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

  const isNum = (x) => typeof x === "number" && Number.isFinite(x);

  function fmtFixed(x, digits) {
    return isNum(x) ? x.toFixed(digits) : "\u2013";
  }
  function fmtSci(x) {
    return isNum(x) ? x.toExponential(2) : "\u2013";
  }
  function fmtInt(x) {
    return isNum(x) ? String(Math.round(x)) : "\u2013";
  }
  /** An axis value: signed for terrain axes (rise, gap), plain for speed. */
  function fmtAxis(name, v) {
    if (!isNum(v)) return String(v);
    const s = v.toFixed(3);
    return name !== "speed" && v > 0 ? "+" + s : s;
  }
  function fmtGrid(grid) {
    if (!grid) return "";
    return Object.entries(grid).map(([k, v]) => `${k}=${fmtAxis(k, v)}`).join(", ");
  }
  function fmtDate(iso) {
    if (!iso) return "\u2013";
    const d = new Date(iso);
    return isNaN(d) ? String(iso) : d.toISOString().replace("T", " ").replace(/\.\d+Z$/, "Z").replace(/:\d\dZ$/, "Z");
  }
  function plural(n, word) {
    return `${n} ${word}${n === 1 ? "" : "s"}`;
  }
  function statusBadge(status) {
    return el("span", { class: `badge status-${status}` }, status);
  }

  function showLoadError(msg) {
    const box = $("#load-error");
    box.textContent = msg || "";
    box.hidden = !msg;
  }

  // ------------------------------------------------------------ header
  function renderHeader(lib) {
    $("#lib-name").textContent = lib.library || "";
    document.title = `gaitlib \u2013 ${lib.library || ""}`;
    const prov = $("#provenance");
    prov.replaceChildren();
    const add = (label, value, title) => {
      prov.append(el("div", null, el("dt", null, label), el("dd", { title: title || null }, value)));
    };
    add("created", fmtDate(lib.created), lib.created);
    add("generator", lib.generator_version || "\u2013");
    const commit = lib.git_commit || "";
    add("commit", commit ? commit.slice(0, 10) : "\u2013", commit);
    if (lib.robot_urdf_sha256) add("robot URDF", lib.robot_urdf_sha256.slice(0, 10), `sha256 ${lib.robot_urdf_sha256}`);

    const counts = $("#counts");
    counts.replaceChildren(el("span", { class: "count total" }, plural(lib.n_gaits, "gait")));
    for (const s of STATUSES) {
      const n = (lib.counts || {})[s];
      if (n === undefined) continue;
      counts.append(el("span", { class: `count status-${s}`, dataset: { status: s } }, `${n} ${s}`));
    }
  }

  function renderHealth(h, error) {
    const box = $("#health");
    const text = $("#health-text");
    if (error) {
      box.dataset.state = "down";
      text.textContent = `server: ${error.message}`;
      box.title = "";
      return;
    }
    box.dataset.state = h.status !== "ok" ? "down" : h.reload_error ? "warn" : "ok";
    text.textContent = `${h.status} \u00b7 generation ${h.generation} \u00b7 loaded ${fmtDate(h.loaded_at)}`;
    let title = `library ${h.library}, ${h.n_gaits} gaits, loaded at ${h.loaded_at}`;
    if (h.reload_error) {
      text.textContent += " \u00b7 reload failed";
      title += `\nthe replaced file could not be loaded (still serving the previous one): ${h.reload_error}`;
    }
    box.title = title;
  }

  // ------------------------------------------------------------ coverage
  function renderLegend() {
    const legend = $("#legend");
    legend.replaceChildren(
      ...STATUSES.map((s) => el("span", { class: "legend-item" }, el("span", { class: `swatch status-${s}` }), s))
    );
  }

  function cellTitle(family, cell) {
    const lines = [`${family}: ${fmtGrid(cell.grid)}`, `status: ${cell.status}`];
    if (cell.gait_id) lines.push(`gait: ${cell.gait_id}`);
    if (cell.reason) lines.push(`reason: ${cell.reason}`);
    return lines.join("\n");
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
    const head = el("tr", null, el("th", { class: "corner" }, rowAxes.map((i) => axes[i].name).join(" / ") || ""));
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
        const td = el("td", {
          class: `cell status-${cell.status}` + (cell.status === "solved" ? " clickable" : ""),
          title: cellTitle(name, cell),
          tabindex: cell.status === "solved" ? "0" : null,
          dataset: {
            status: cell.status,
            gaitId: cell.gait_id || "",
            grid: JSON.stringify(cell.grid),
            index: idx.join(","),
          },
        });
        if (cell.status === "solved") {
          const pick = () => selectCell(name, cell);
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
      const unit = AXIS_UNITS[colAxis.name];
      table.append(el("caption", { class: "axis-caption" }, unit ? `${colAxis.name} (${unit})` : colAxis.name));
    }

    const c = fam.counts || {};
    const summary = STATUSES.filter((s) => c[s]).map((s) => `${c[s]} ${s}`).join(", ");
    const extra = (fam.off_grid || []).length ? ` \u00b7 ${fam.off_grid.length} off-grid` : "";
    return el(
      "div",
      { class: "family-coverage", id: `coverage-${name}`, dataset: { family: name } },
      el("h3", null, name, " ", el("span", { class: "muted" }, `${plural(fam.total ?? 0, "gait")}${summary ? ": " + summary : ""}${extra}`)),
      el("div", { class: "cov-scroll" }, table)
    );
  }

  function renderCoverage(lib) {
    const root = $("#coverage");
    const fams = lib.families || {};
    const names = Object.keys(fams).sort();
    root.replaceChildren(...names.map((n) => renderFamilyCoverage(n, fams[n])));
    if (!names.length) root.append(el("p", { class: "hint" }, "This library has no families."));
  }

  function selectCell(family, cell) {
    document.querySelectorAll(".cell.selected").forEach((e) => e.classList.remove("selected"));
    document.querySelectorAll(`.cell[data-gait-id]`).forEach((e) => {
      if (e.dataset.gaitId === cell.gait_id) e.classList.add("selected");
    });
    highlightRow(cell.gait_id);
    setQueryForm(family, cell.grid);
    $("#query-section").scrollIntoView({ behavior: "smooth", block: "start" });
    runQuery();
  }

  // ------------------------------------------------------------ gait table
  const COLUMNS = [
    { key: "gait_id", label: "gait id", type: "str" },
    { key: "family", label: "family", type: "str" },
    { key: "grid", label: "grid point", type: "grid", render: (r) => fmtGrid(r.grid) },
    { key: "status", label: "status", type: "str", render: (r) => statusBadge(r.status) },
    { key: "solve_time_s", label: "solve time (s)", type: "num", render: (r) => fmtFixed(r.solve_time_s, 1) },
    { key: "iterations", label: "iterations", type: "num", render: (r) => fmtInt(r.iterations) },
    { key: "peak_torque_nm", label: "peak torque (N m)", type: "num", render: (r) => fmtFixed(r.peak_torque_nm, 1) },
    { key: "max_dynamics_residual", label: "max dyn. residual", type: "num", render: (r) => fmtSci(r.max_dynamics_residual) },
    { key: "speed_mps", label: "speed (m/s)", type: "num", render: (r) => fmtFixed(r.speed_mps, 3) },
    { key: "sim_success", label: "sim", type: "bool", render: renderSim },
    { key: "reason", label: "failure reason", type: "str", render: (r) => el("span", { class: "reason", title: r.reason || null }, r.reason || "") },
  ];

  function renderSim(r) {
    if (r.sim_success === null || r.sim_success === undefined) return el("span", { class: "muted", title: "not simulated" }, "\u2013");
    if (r.sim_success) return el("span", { class: "sim-ok", title: r.sim_reason || "walked every stride" }, "walked");
    return el("span", { class: "sim-fail", title: r.sim_reason || "failed (no reason given)" }, "failed");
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

  function renderTableHead() {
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

  function renderTable() {
    renderTableHead();
    const fam = $("#filter-family").value;
    const st = $("#filter-status").value;
    const rows = state.gaits.filter((r) => (!fam || r.family === fam) && (!st || r.status === st));
    const body = $("#gaits-table tbody");
    body.replaceChildren(
      ...sortedRows(rows).map((r) =>
        el(
          "tr",
          { dataset: { gaitId: r.gait_id, status: r.status, family: r.family } },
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

  function highlightRow(gaitId) {
    document.querySelectorAll("#gaits-table tbody tr.selected").forEach((e) => e.classList.remove("selected"));
    document.querySelectorAll("#gaits-table tbody tr").forEach((tr) => {
      if (tr.dataset.gaitId === gaitId) tr.classList.add("selected");
    });
  }

  function fillFilters(lib) {
    const fsel = $("#filter-family");
    const keep = fsel.value;
    fsel.replaceChildren(el("option", { value: "" }, "all"), ...Object.keys(lib.families || {}).sort().map((n) => el("option", { value: n }, n)));
    fsel.value = keep && (lib.families || {})[keep] ? keep : "";
    const ssel = $("#filter-status");
    const keepS = ssel.value;
    ssel.replaceChildren(el("option", { value: "" }, "all"), ...STATUSES.filter((s) => s !== "missing").map((s) => el("option", { value: s }, s)));
    ssel.value = keepS;
  }

  // ------------------------------------------------------------ query form
  /** A step for an axis input: a tenth of the grid spacing, rounded down to a power of ten. */
  function axisStep(values) {
    let d = Infinity;
    for (let i = 1; i < values.length; i++) d = Math.min(d, Math.abs(values[i] - values[i - 1]));
    if (!Number.isFinite(d) || d === 0) d = Math.max(Math.abs(values[0] || 0), 0.1);
    return Math.pow(10, Math.floor(Math.log10(d / 10)));
  }


  function renderAxisInputs(family, grid) {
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
      const unit = AXIS_UNITS[a.name] || "";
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

  function fillQueryFamilies(lib) {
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

  function setQueryForm(family, grid) {
    $("#q-family").value = family;
    renderAxisInputs(family, grid);
  }

  function queryParams() {
    const p = new URLSearchParams();
    p.set("family", $("#q-family").value);
    document.querySelectorAll("#q-axes input").forEach((i) => p.set(i.name, i.value.trim()));
    p.set("rate_hz", $("#q-rate").value.trim());
    if ($("#q-feasibility").checked) p.set("feasibility", "true");
    return p;
  }

  function showQueryError(msg) {
    const box = $("#query-error");
    box.textContent = msg || "";
    box.hidden = !msg;
  }

  function clearPlots() {
    for (const p of state.plots) p.destroy();
    state.plots = [];
    $("#query-plot").replaceChildren();
  }

  let querySeq = 0;
  async function runQuery() {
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
      renderQueryResult(res, params);
    } catch (e) {
      if (seq !== querySeq) return;
      $("#query-result").hidden = true;
      clearPlots();
      const where = e.field ? ` (field: ${e.field})` : "";
      showQueryError(e.status ? `Error ${e.status}: ${e.message}${where}` : e.message);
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
    const src = el("ul", { class: "sources" });
    for (const s of res.sources || []) {
      src.append(el("li", { dataset: { gaitId: s.gait_id } }, el("code", null, s.gait_id), ` \u00d7 ${fmtFixed(s.weight, 3)}`));
    }
    add("sources", src);
    if (res.feasibility && isNum(res.feasibility.max_dynamics_residual)) {
      add("max dyn. residual", fmtSci(res.feasibility.max_dynamics_residual));
    }
    const link = $("#csv-link");
    const csvParams = new URLSearchParams(params);
    csvParams.delete("feasibility"); // the CSV endpoint takes the trajectory parameters only
    link.href = `/api/query.csv?${csvParams}`;
    const name = `${res.family}-${Object.entries(res.point || {}).map(([k, v]) => `${k}${fmtAxis(k, v)}`).join("-")}.csv`;
    link.setAttribute("download", name);
    $("#query-result").hidden = false;
    drawPlots(res);
  }

  // ------------------------------------------------------------ plots
  const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2"];

  /** Colour by joint (hip/knee/ankle), dashed for the right side, so both plots match. */
  function seriesStyles(names) {
    const bases = [];
    return names.map((n) => {
      const m = /^(left|right)_(.+)$/.exec(n);
      const base = m ? m[2] : n;
      if (!bases.includes(base)) bases.push(base);
      const stroke = PALETTE[bases.indexOf(base) % PALETTE.length];
      return { label: n, stroke, width: 1.6, dash: m && m[1] === "right" ? [6, 4] : undefined, points: { show: false } };
    });
  }

  function column(rows, j) {
    return rows.map((r) => r[j]);
  }

  function makePlot(title, unit, t, names, cols, target) {
    const width = Math.max(320, target.clientWidth - 4);
    const styles = seriesStyles(names);
    const opts = {
      title,
      width,
      height: 260,
      scales: { x: { time: false } },
      axes: [
        { label: "t (s)" },
        { label: unit, size: 60, values: (u, vals) => vals.map((v) => +v.toFixed(3)) },
      ],
      series: [{ label: "t (s)", value: (u, v) => (v === null ? "\u2013" : v.toFixed(3)) }].concat(
        styles.map((s) => ({ ...s, value: (u, v) => (v === null ? "\u2013" : v.toFixed(3)) }))
      ),
      legend: { live: true },
    };
    const wrap = el("div", { class: "plot", dataset: { plot: title } });
    target.append(wrap);
    return new uPlot(opts, [t, ...cols], wrap);
  }

  function drawPlots(res) {
    clearPlots();
    const target = $("#query-plot");
    if (typeof uPlot === "undefined") {
      target.append(el("p", { class: "error-box" }, "uPlot did not load: cannot draw the plots"));
      return;
    }
    const qn = res.q_names || [];
    const un = res.u_names || [];
    // actuated joints: the u columns that name a q coordinate; else every non-base coordinate
    let joints = un.filter((n) => qn.includes(n));
    if (!joints.length) joints = qn.filter((n) => !/^base/.test(n));
    const qcols = joints.map((n) => column(res.q, qn.indexOf(n)));
    state.plots.push(makePlot("joint angles q", "rad", res.t, joints, qcols, target));
    const ucols = un.map((n, j) => column(res.u, j));
    state.plots.push(makePlot("joint torques u", "N m", res.t, un, ucols, target));
  }

  let resizeTimer = null;
  window.addEventListener("resize", () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => {
      const w = Math.max(320, $("#query-plot").clientWidth - 4);
      for (const p of state.plots) p.setSize({ width: w, height: 260 });
    }, 150);
  });

  // ------------------------------------------------------------ viewer
  function renderViewer(url) {
    const frame = $("#viser");
    const note = $("#viewer-note");
    if (url) {
      if (state.viewerUrl !== url) frame.src = url;
      frame.hidden = false;
      note.hidden = false;
      note.replaceChildren("The viser viewer (", el("a", { href: url, target: "_blank", rel: "noopener" }, "open in its own tab"), ").");
    } else {
      frame.hidden = true;
      frame.removeAttribute("src");
      note.hidden = false;
      note.textContent = "The 3D viewer is not running on this server (started with --no-viewer, or viser is not installed).";
    }
    $("#viewer-section").classList.toggle("no-viewer", !url);
    state.viewerUrl = url;
  }

  // ------------------------------------------------------------ loading
  async function loadAll() {
    const [lib, gaits, viewer] = await Promise.allSettled([
      getJSON("/api/library"),
      getJSON("/api/gaits?limit=10000"),
      getJSON("/api/viewer"),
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
    renderLegend();
    renderTableHead();
    $("#q-family").addEventListener("change", (ev) => renderAxisInputs(ev.target.value, null));
    $("#query-form").addEventListener("submit", (ev) => {
      ev.preventDefault();
      runQuery();
    });
    $("#filter-family").addEventListener("change", renderTable);
    $("#filter-status").addEventListener("change", renderTable);
    loadAll().finally(() => {
      document.body.dataset.loaded = "true";
    });
    pollHealth();
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init);
  else init();
})();
