/* gaitlib page: the header (library name, provenance, counts) and the health badge. */

import { $, STATUSES, el, fmtDate, plural } from "./common.js";

export function renderHeader(lib) {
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
  const w = lib.walks || {};
  if (w.usable !== undefined) counts.append(el("span", { class: "count usable", dataset: { usable: "true" }, title: "passed its check and walked" }, `${w.usable} usable`));
  for (const [key, walk, label] of [["walked", "walked", "walked"], ["fell", "fell", "fell"],
    ["not_simulated", "not-simulated", "not simulated"]]) {
    if (w[key] === undefined) continue;
    counts.append(el("span", { class: `count status-solved walk-${walk}`, dataset: { walk } }, `${w[key]} ${label}`));
  }
}

export function renderHealth(h, error) {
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
