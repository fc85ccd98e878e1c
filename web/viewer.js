/* gaitlib page: the embedded viser 3D player (an iframe), or why it is not there. */

import { $, el, state } from "./common.js";

export function renderViewer(url) {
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
