/* gaitlib page: uPlot panels of an interpolated gait (q of the actuated joints, u). */

import { $, answerWarnings, el, state } from "./common.js";

export function clearPlots() {
  for (const p of state.plots) p.destroy();
  state.plots = [];
  $("#query-plot").replaceChildren();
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

export function drawPlots(res) {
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
  const flag = answerWarnings(res).length ? " \u26a0 uncertified" : "";
  const qcols = joints.map((n) => column(res.q, qn.indexOf(n)));
  state.plots.push(makePlot(`joint angles q (rad)${flag}`, "rad", res.t, joints, qcols, target));
  const ucols = un.map((n, j) => column(res.u, j));
  state.plots.push(makePlot(`joint torques u (N m)${flag}`, "N m", res.t, un, ucols, target));
}

let resizeTimer = null;
window.addEventListener("resize", () => {
  clearTimeout(resizeTimer);
  resizeTimer = setTimeout(() => {
    const w = Math.max(320, $("#query-plot").clientWidth - 4);
    for (const p of state.plots) p.setSize({ width: w, height: 260 });
  }, 150);
});
