/* gaitlib page: uPlot panels of an interpolated gait (q of the actuated joints, u), with each
 * foot's stance shaded (from the answer's modes) and a playhead at the player's time when the
 * player plays the gait the plots show (web/playhead.js moves it). */

import { $, answerWarnings, el, state } from "./common.js";

export function clearPlots() {
  for (const p of state.plots) p.destroy();
  state.plots = [];
  $("#query-plot").replaceChildren();
}

// ------------------------------------------------------------ plots
const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2"];
// stance shading: the player's side colours (server/viewer/scene.py SIDE_COLORS), light
export const STANCE_FILL = { left: "rgba(31, 119, 180, 0.13)", right: "rgba(255, 127, 14, 0.15)" };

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

/** The stance intervals of an answer: [{side, t0, t1}] from each sample's mode and each mode's stance side
 * (a mode runs from its first sample to the next mode's first sample; the last to the end). */
export function stanceIntervals(res) {
  const t = res.t || [];
  const mode = res.mode || [];
  const stance = res.stance || [];
  const out = [];
  for (let i = 0; i < t.length && i < mode.length; i++) {
    const side = stance[mode[i]];
    if (!side) continue;
    const last = out[out.length - 1];
    if (last && last.side === side) last.t1 = t[i];
    else {
      if (last) last.t1 = t[i];
      out.push({ side, t0: t[i], t1: t[i] });
    }
  }
  return out;
}

/** uPlot hook: shade each stance interval over the full height of the plotting area, under the series. */
function shadeStance(intervals) {
  return (u) => {
    const { ctx, bbox } = u;
    ctx.save();
    for (const iv of intervals) {
      const x0 = u.valToPos(iv.t0, "x", true);
      const x1 = u.valToPos(iv.t1, "x", true);
      ctx.fillStyle = STANCE_FILL[iv.side] || "transparent";
      ctx.fillRect(Math.min(x0, x1), bbox.top, Math.abs(x1 - x0), bbox.height);
    }
    ctx.restore();
  };
}

function makePlot(title, unit, t, names, cols, target, intervals) {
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
    hooks: { drawClear: [shadeStance(intervals)] },
  };
  const stance = intervals.map((iv) => `${iv.side[0].toUpperCase()}:${iv.t0.toFixed(3)}-${iv.t1.toFixed(3)}`).join(" ");
  const wrap = el("div", { class: "plot", dataset: { plot: title, stance } });
  target.append(wrap);
  const u = new uPlot(opts, [t, ...cols], wrap);
  const head = el("div", { class: "playhead", hidden: true, title: "the player's time in this stride" });
  u.over.append(head);
  wrap.uplot = u; // for the playhead and the browser tests
  return u;
}

/** Put the playhead of every plot at stride time `t` (s; null hides it). */
export function setPlayhead(t) {
  for (const u of state.plots) {
    const head = u.over.querySelector(".playhead");
    if (!head) continue;
    const show = t !== null && Number.isFinite(t);
    head.hidden = !show;
    if (!show) continue;
    head.style.left = `${u.valToPos(t, "x")}px`;
    head.dataset.t = t.toFixed(4);
  }
}

function stanceLegend() {
  return el("p", { class: "hint stance-legend" }, "Shaded: ",
    el("span", { class: "swatch", style: `background:${STANCE_FILL.left}` }), " left foot in stance, ",
    el("span", { class: "swatch", style: `background:${STANCE_FILL.right}` }), " right foot in stance; the line: the player's time.");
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
  const intervals = stanceIntervals(res);
  if (intervals.length) target.append(stanceLegend());
  const qcols = joints.map((n) => column(res.q, qn.indexOf(n)));
  state.plots.push(makePlot(`joint angles q (rad)${flag}`, "rad", res.t, joints, qcols, target, intervals));
  const ucols = un.map((n, j) => column(res.u, j));
  state.plots.push(makePlot(`joint torques u (N m)${flag}`, "N m", res.t, un, ucols, target, intervals));
  state.plotted = res;
  const ghost = $("#ghost-query");
  if (ghost) ghost.disabled = false;
}

let resizeTimer = null;
window.addEventListener("resize", () => {
  clearTimeout(resizeTimer);
  resizeTimer = setTimeout(() => {
    const w = Math.max(320, $("#query-plot").clientWidth - 4);
    for (const p of state.plots) p.setSize({ width: w, height: 260 });
  }, 150);
});
