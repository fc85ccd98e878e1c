/* gaitlib page: the embedded viser 3D player (an iframe) and how the page drives it.
 *
 * Each page load makes a token that its iframe carries in the websocket address viser's
 * client connects to (?websocket=ws://HOST:PORT/tab/TOKEN): the server then knows which
 * viser client sits in this tab, and POST /api/viewer/tabs/TOKEN plays what this page
 * selects there and nowhere else.  A request made before the iframe connected is kept by
 * the server and played when it does (a deep link in a fresh tab).
 */

import { $, el, getJSON, newToken, postJSON, state } from "./common.js";
import { notePlayer } from "./playhead.js";

state.tabToken = newToken();
document.body.dataset.tab = state.tabToken; // for tests and diagnostics

const LOOPBACK = { "127.0.0.1": "localhost", localhost: "127.0.0.1" };

/** The viewer's address under the other loopback name when the page is on one (127.0.0.1 and
 * localhost are different sites to Chromium): the player then renders in its own process, so
 * its WebGL (software rendering on a machine without a GPU) never stalls the page's clicks. */
export function playerUrl(url) {
  const u = new URL(url);
  if (u.hostname === location.hostname && LOOPBACK[u.hostname]) u.hostname = LOOPBACK[u.hostname];
  return u.toString();
}

/** True when WebGL renders in software (no GPU: SwiftShader, llvmpipe): every pixel then costs CPU. */
function softwareWebGL() {
  try {
    const gl = document.createElement("canvas").getContext("webgl");
    if (!gl) return true;
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    const name = String(info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();
    return /swiftshader|llvmpipe|software/i.test(name);
  } catch (e) {
    return false;
  }
}

/** The iframe's address: the player's page, told to connect on this tab's websocket path (and, with
 * software WebGL, to draw at half resolution, a quarter of the pixels, and without shadow maps, one
 * render pass instead of two: so it keeps up with playback). */
export function viewerFrameUrl(url, token) {
  const base = playerUrl(url);
  const software = softwareWebGL();
  const ws = base.replace(/^http/, "ws").replace(/\/$/, "") + "/tab/" + token + (software ? "/software" : "");
  return `${base}?websocket=${ws}` + (software ? "&fixedDpr=0.5" : "");
}

export function renderViewer(url) {
  const frame = $("#viser");
  const note = $("#viewer-note");
  if (url) {
    const src = viewerFrameUrl(url, state.tabToken);
    if (state.viewerUrl !== url) frame.src = src;
    frame.hidden = false;
    note.hidden = false;
    note.replaceChildren(
      "Click a coverage cell, a table row or query a point to play it here. Keys (outside the player): Space play/pause, \u2190/\u2192 one frame. ",
      el("a", { href: url, target: "_blank", rel: "noopener" }, "Open the viewer alone"), "."
    );
  } else {
    frame.hidden = true;
    frame.removeAttribute("src");
    note.hidden = false;
    note.textContent = "The 3D viewer is not running on this server (started with --no-viewer, or viser is not installed).";
  }
  $("#viewer-section").classList.toggle("no-viewer", !url);
  state.viewerUrl = url;
}

function showViewerStatus(doc, error) {
  const box = $("#viewer-status");
  box.classList.toggle("warn-box", Boolean(error || (doc && doc.warning)));
  if (error) box.textContent = `The player could not do that: ${error}`;
  else if (!doc.connected) box.textContent = "The player is connecting; it will play your selection when it is ready.";
  else box.textContent = `Playing in the player: ${doc.label}` + (doc.warning ? ` \u2013 \u26a0 ${doc.warning}` : "");
  box.dataset.label = (doc && doc.label) || "";
  box.hidden = false;
}

let driveSeq = 0;

/** Until the player connects (it then plays the kept request), ask what it shows every half second. */
async function waitForPlayer(seq) {
  for (let i = 0; i < 240 && seq === driveSeq; i++) {
    await new Promise((r) => setTimeout(r, 500));
    const doc = await getJSON(`/api/viewer/tabs/${state.tabToken}`).catch(() => null);
    notePlayer(doc);
    if (doc && doc.connected && doc.label && seq === driveSeq) {
      showViewerStatus(doc, null);
      return;
    }
  }
}
/** Ask this tab's viewer to play or do something ({gait_id} | {family, point} | {action} | {camera}). */
export async function driveViewer(what) {
  if (!state.viewerUrl) return null;
  const seq = ++driveSeq;
  try {
    const doc = await postJSON(`/api/viewer/tabs/${state.tabToken}`, what);
    notePlayer(doc);
    if (seq === driveSeq && (what.gait_id || what.family)) {
      showViewerStatus(doc, doc.ok === false ? doc.error : null);
      if (!doc.connected) waitForPlayer(seq);
    }
    return doc;
  } catch (e) {
    if (seq === driveSeq) showViewerStatus(null, e.message);
    return null;
  }
}

/** Space and the arrow keys drive the player when the focus is on the page, not in a form field. */
export function installViewerKeys() {
  document.addEventListener("keydown", (ev) => {
    const t = ev.target;
    if (!state.viewerUrl || ev.altKey || ev.ctrlKey || ev.metaKey) return;
    if (t && (t.closest("input, select, textarea, button, a, [tabindex]") || t.isContentEditable)) return;
    const act = { " ": { action: "toggle" }, ArrowLeft: { action: "step", frames: -1 }, ArrowRight: { action: "step", frames: 1 } }[ev.key];
    if (!act) return;
    ev.preventDefault();
    driveViewer(act);
  });
}

function showGhost(doc, error) {
  const box = $("#ghost-status");
  box.classList.toggle("flag", Boolean(error || (doc && doc.ghost_warning)));
  if (error) box.textContent = `No ghost: ${error}`;
  else if (!doc || !doc.connected) box.textContent = "";
  else box.textContent = doc.ghost ? `Ghost (light blue): ${doc.ghost}` + (doc.ghost_warning ? ` \u2013 \u26a0 ${doc.ghost_warning}` : "") : "";
  box.dataset.ghost = (doc && doc.ghost) || "";
}

/** Ask this tab's player to draw `ghost` ({gait_id} | {family, point} | null) over what it plays. */
export async function setGhost(ghost) {
  if (!state.viewerUrl) return;
  try {
    const doc = await postJSON(`/api/viewer/tabs/${state.tabToken}`, { ghost });
    notePlayer(doc);
    showGhost(doc, doc.ok === false ? doc.error : null);
  } catch (e) {
    showGhost(null, e.message);
  }
}

/** The ghost picker: every solved gait, and the query's point once a query answered. */
export function fillGhostOptions(gaits) {
  const sel = $("#ghost-select");
  const keep = sel.value;
  const ids = gaits.filter((g) => g.status === "solved").map((g) => g.gait_id);
  sel.replaceChildren(el("option", { value: "" }, "none"), ...ids.map((id) => el("option", { value: id }, id)));
  if (ids.includes(keep)) sel.value = keep;
  $("#viewer-tools").hidden = !state.viewerUrl;
}

export function installGhostPicker() {
  $("#ghost-select").addEventListener("change", (ev) => setGhost(ev.target.value ? { gait_id: ev.target.value } : null));
  $("#ghost-query").addEventListener("click", () => {
    const res = state.plotted;
    if (res) setGhost({ family: res.family, point: res.point });
  });
}
