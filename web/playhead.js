/* gaitlib page: the playhead in the page's plots follows the embedded player.
 *
 * The player's state (GET /api/viewer/tabs/TOKEN: its play time, speed, strides, loop and what it
 * plays) is read every second, and after every request the page makes; between reads the
 * playhead moves on the page's clock.  It shows only while the player plays the gait the plots
 * show (the same stored gait, or the same family and point).
 */

import { getJSON, state } from "./common.js";
import { setPlayhead } from "./plots.js";

const SYNC_MS = 1000;
let player = null; // the last state read
let readAt = 0; // performance.now() when it was read

/** Note the player's state (a GET or POST answer of /api/viewer/tabs/TOKEN). */
export function notePlayer(doc) {
  if (!doc) return;
  player = doc;
  readAt = performance.now();
}

/** True when the player plays the answer the plots show. */
function samePlay(doc, res) {
  const src = doc && doc.connected && doc.source;
  if (!src || !res) return false;
  if (src.gait_id) return Boolean(res.exact) && (res.sources || []).some((s) => s.gait_id === src.gait_id);
  if (src.family !== res.family) return false;
  const p = src.point || {};
  return Object.entries(res.point || {}).every(([k, v]) => Math.abs(p[k] - v) < 1e-9);
}

/** The player's time within its stride now (s from the stride's start), extrapolated from the last read. */
export function strideTime(doc, now) {
  const T = doc.duration;
  if (!(T > 0)) return null;
  const total = T * Math.max(1, doc.strides || 1);
  let t = doc.t_play + (doc.playing ? ((now - readAt) / 1000) * (doc.speed || 1) : 0);
  t = doc.loop ? ((t % total) + total) % total : Math.min(Math.max(t, 0), total);
  const k = Math.min(Math.floor(t / T), Math.max(1, doc.strides || 1) - 1);
  return t - k * T;
}

function frame(now) {
  const res = state.plotted;
  if (state.plots.length && res && samePlay(player, res)) {
    const t = strideTime(player, now);
    setPlayhead(t === null ? null : (res.t && res.t.length ? res.t[0] : 0) + t);
  } else setPlayhead(null);
  requestAnimationFrame(frame);
}

async function sync() {
  if (state.viewerUrl && state.plots.length && !document.hidden) {
    const doc = await getJSON(`/api/viewer/tabs/${state.tabToken}`).catch(() => null);
    if (doc) notePlayer(doc);
  }
  setTimeout(sync, SYNC_MS);
}

export function startPlayhead() {
  requestAnimationFrame(frame);
  sync();
}
