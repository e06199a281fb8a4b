// incusreg annotate: the page. State lives here (pose, pairs, mask, view settings); the server
// renders, picks, solves, runs the pipeline and writes the case. See docs/annotate.md.

import { View } from "./view.js";
import * as P from "./pose.js";
import { Mask, Stroke } from "./mask.js";
import * as Trust from "./trust.js";

const $ = (id) => document.getElementById(id);
const ROLES = [["ossicles", "Ossicles", "#eba93c"], ["facial_nerve", "Facial nerve", "#faeb28"], ["chorda", "Chorda", "#3cc8ff"]];
const SVG = "http://www.w3.org/2000/svg";

const app = {
  slot: 0, session: null, info: null, view: null, mask: null,
  pose: null, startPose: null, pairs: [], pending: null, polygon: [],
  opacity: 0.45, show: { ossicles: true, facial_nerve: true, chorda: true },
  showOverlay: true, showMask: true, tool: "pose",
  undo: [], redo: [], dirty: false, saving: false, autoTimer: null,
  auto: null, pnp: null, brush: 8, cursor: null, spaceDown: false,
  status: null,
};
window.annotator = app; // for the browser tests and the console

async function api(path, body) {
  const r = await fetch(path, body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  if (!r.ok) {
    let msg = r.statusText;
    try { msg = (await r.json()).error; } catch (_) { /* not JSON */ }
    throw new Error(msg);
  }
  return r;
}

function message(text, error) {
  const m = $("message");
  m.textContent = text || "";
  m.classList.toggle("error", !!error);
}

// ---------- undo / redo ----------

function push(entry) {
  app.undo.push(entry);
  if (app.undo.length > 300) app.undo.shift();
  app.redo = [];
  changed();
}

function undo() {
  const e = app.undo.pop();
  if (!e) return;
  e.undo();
  app.redo.push(e);
  changed();
}

function redo() {
  const e = app.redo.pop();
  if (!e) return;
  e.redo();
  app.undo.push(e);
  changed();
}

function changed() {
  app.dirty = true;
  $("undo").disabled = !app.undo.length;
  $("redo").disabled = !app.redo.length;
  showSaveState();
  scheduleAutosave();
}

// ---------- pose ----------

function setPose(p, record) {
  const before = app.pose;
  app.pose = { R: p.R.slice(), t: p.t.slice() };
  if (record && before) {
    const after = app.pose;
    push({ undo: () => setPose(before), redo: () => setPose(after) });
  }
  showPose();
  requestRender();
  drawMarks();
  showPairs();
  showPipelineBanner();
}

// Consecutive key steps within a moment are one undo step.
let keyRun = null;
function stepPose(p) {
  const now = performance.now();
  if (!keyRun || now - keyRun.at > 700) {
    const before = app.pose;
    keyRun = { before, at: now, entry: null };
    setPose(p, false);
    const run = keyRun;
    run.entry = { undo: () => setPose(run.before), redo: () => setPose(run.after) };
    run.after = app.pose;
    push(run.entry);
  } else {
    setPose(p, false);
    keyRun.after = app.pose;
    keyRun.at = now;
    changed();
  }
}

function showPose() {
  const [rx, ry, rz] = P.toEuler(app.pose.R);
  const vals = { tx: app.pose.t[0], ty: app.pose.t[1], tz: app.pose.t[2], rx, ry, rz };
  for (const [k, v] of Object.entries(vals)) if (document.activeElement !== $(k)) $(k).value = v.toFixed(k[0] === "t" ? 3 : 3);
}

function poseFromFields() {
  const n = (k) => parseFloat($(k).value);
  const v = ["tx", "ty", "tz", "rx", "ry", "rz"].map(n);
  if (v.some((x) => !Number.isFinite(x))) return;
  if (v[2] <= 0) { message("t_z must be positive: the ossicles are in front of the camera", true); return; }
  setPose({ R: P.fromEuler(v[3], v[4], v[5]), t: v.slice(0, 3) }, true);
}

function centroidCam() { return P.toCamera(app.pose, app.info.centroid); }

// ---------- rendering ----------

let renderBusy = false, renderAgain = false;
async function requestRender() {
  if (renderBusy) { renderAgain = true; return; }
  renderBusy = true;
  try {
    do {
      renderAgain = false;
      const img = $("overlay");
      if (!app.showOverlay) { img.hidden = true; continue; }
      const r = await api("/api/render", { slot: app.slot, pose: P.toBop(app.pose), show: app.show, opacity: app.opacity });
      if (r.status === 204) { img.hidden = true; continue; }
      const roi = r.headers.get("X-Roi").split(",").map(Number);
      const url = URL.createObjectURL(await r.blob());
      await new Promise((ok) => { img.onload = ok; img.onerror = ok; img.src = url; });
      if (img.dataset.url) URL.revokeObjectURL(img.dataset.url);
      img.dataset.url = url;
      Object.assign(img.style, { left: roi[0] + "px", top: roi[1] + "px", width: roi[2] + "px", height: roi[3] + "px" });
      img.hidden = false;
      app.overlayRoi = roi;
    } while (renderAgain);
  } catch (e) {
    message("render: " + e.message, true);
  } finally {
    renderBusy = false;
  }
}

// ---------- marks (pairs, pending point, polygon, brush cursor) in screen space ----------

function el(name, attrs, parent) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  parent.appendChild(e);
  return e;
}

function drawMarks() {
  const svg = $("marks");
  svg.replaceChildren();
  if (!app.view) return;
  const s = (u, v) => app.view.toScreen(u, v);
  app.pairs.forEach((p, i) => {
    const [fx, fy] = s(p.uv[0], p.uv[1]);
    const q = P.project(app.info.camera, app.pose, p.point);
    if (q) {
      const [mx, my] = s(q[0], q[1]);
      el("line", { x1: fx, y1: fy, x2: mx, y2: my, stroke: "#ffffff", "stroke-width": 1, "stroke-dasharray": "3 3", opacity: 0.8 }, svg);
      el("circle", { cx: mx, cy: my, r: 4.5, fill: "none", stroke: "#eba93c", "stroke-width": 2 }, svg);
    }
    el("path", { d: `M${fx - 7} ${fy}H${fx + 7}M${fx} ${fy - 7}V${fy + 7}`, stroke: "#59e38f", "stroke-width": 2 }, svg);
    const t = el("text", { x: fx + 6, y: fy - 6, fill: "#59e38f", "font-size": 12, "font-weight": 600 }, svg);
    t.textContent = String(i + 1);
  });
  if (app.pending) {
    const [fx, fy] = s(app.pending[0], app.pending[1]);
    el("circle", { cx: fx, cy: fy, r: 9, fill: "none", stroke: "#59e38f", "stroke-width": 1.5, "stroke-dasharray": "2 2" }, svg);
    el("path", { d: `M${fx - 7} ${fy}H${fx + 7}M${fx} ${fy - 7}V${fy + 7}`, stroke: "#59e38f", "stroke-width": 2 }, svg);
  }
  if (app.polygon.length) {
    const pts = app.polygon.map((p) => s(p[0], p[1]));
    const c = app.cursor && app.tool === "polygon" ? [app.view.toScreen(app.cursor[0], app.cursor[1])] : [];
    el("polyline", { points: pts.concat(c).map((p) => p.join(",")).join(" "), fill: "rgba(70,230,120,0.15)", stroke: "#46e678", "stroke-width": 1.5 }, svg);
    pts.forEach((p, i) => el("circle", { cx: p[0], cy: p[1], r: i ? 3 : 5, fill: i ? "#46e678" : "none", stroke: "#46e678", "stroke-width": 1.5 }, svg));
  }
  if (app.cursor && (app.tool === "brush" || app.tool === "eraser")) {
    const [cx, cy] = s(app.cursor[0], app.cursor[1]);
    el("circle", { cx, cy, r: app.brush * app.view.scale, fill: "none", stroke: app.tool === "brush" ? "#46e678" : "#e0605a", "stroke-width": 1.2 }, svg);
  }
}

// ---------- pairs ----------

function residual(p) {
  const q = P.project(app.info.camera, app.pose, p.point);
  return q ? Math.hypot(q[0] - p.uv[0], q[1] - p.uv[1]) : NaN;
}

function setPairs(pairs, record) {
  const before = app.pairs;
  app.pairs = pairs;
  if (record) push({ undo: () => setPairs(before), redo: () => setPairs(pairs) });
  showPairs();
  drawMarks();
}

function showPairs() {
  const body = $("pairs").querySelector("tbody");
  body.replaceChildren();
  app.pairs.forEach((p, i) => {
    const tr = document.createElement("tr");
    const r = residual(p);
    const name = (ROLES.find((x) => x[0] === p.mesh) || [0, p.mesh])[1];
    tr.innerHTML = `<td>${i + 1}</td><td>${p.uv[0].toFixed(1)}, ${p.uv[1].toFixed(1)}</td><td>${name}</td>` +
      `<td class="res ${r < 2 ? "good" : r > 8 ? "bad" : ""}">${Number.isFinite(r) ? r.toFixed(2) + " px" : "—"}</td><td><button title="Delete this pair">✕</button></td>`;
    tr.querySelector("button").onclick = () => setPairs(app.pairs.filter((_, j) => j !== i), true);
    body.appendChild(tr);
  });
  $("solve").disabled = app.pairs.length < 4;
  $("pair-hint").textContent = app.pending
    ? "Now click the same landmark on the mesh."
    : app.pairs.length < 4
      ? `Tool 2: click a landmark on the frame, then the same landmark on the mesh (${app.pairs.length} of at least 4 pairs).`
      : `${app.pairs.length} pairs: Solve (Enter), or add more.`;
}

async function pairClick(uv) {
  if (!app.pending) {
    app.pending = uv;
    showPairs();
    drawMarks();
    return;
  }
  try {
    const r = await (await api("/api/pick", { slot: app.slot, pose: P.toBop(app.pose), show: app.show, uv })).json();
    if (!r.hit) { message("no mesh under that point: click on the rendered mesh", true); return; }
    const pair = { uv: app.pending, mesh: r.hit.mesh, face: r.hit.face, barycentric: r.hit.barycentric, point: r.hit.point };
    app.pending = null;
    setPairs(app.pairs.concat([pair]), true);
    message(`pair ${app.pairs.length}: ${pair.mesh} triangle ${pair.face}`);
  } catch (e) { message("pick: " + e.message, true); }
}

async function solve() {
  if (app.pairs.length < 4) return;
  try {
    const r = await (await api("/api/pnp", { slot: app.slot, pairs: app.pairs })).json();
    app.pnp = r.figures;
    setPose(P.fromBop(r.pose), true);
    showPnp();
    message(`solved from ${app.pairs.length} pairs: RMS ${r.figures.rmse_px.toFixed(2)} px`);
  } catch (e) { message(e.message, true); }
}

function figures(target, rows) {
  const t = $(target);
  t.replaceChildren();
  for (const [k, v, warn] of rows) {
    if (v === undefined || v === null) continue;
    const d = document.createElement("div");
    d.innerHTML = `<span>${k}</span><span class="${warn ? "warn" : ""}">${v}</span>`;
    t.appendChild(d);
  }
}

const f2 = (x, d = 2) => (typeof x === "number" ? x.toFixed(d) : x);

function showPnp() {
  const f = app.pnp;
  if (!f) { figures("pnp-figures", []); return; }
  figures("pnp-figures", [
    ["pairs", f.pairs], ["RMS residual", f2(f.rmse_px) + " px"],
    ["σ rotation", f2(f.std_rot_deg) + "°"],
    ["σ centroid x, y, z", f.std_centroid_mm.map((x) => f2(x, 3)).join(", ") + " mm"],
    ["mirror pose chosen", f.mirror_chosen ? "yes" : null],
  ]);
}

// ---------- automatic start ----------

function showAuto() {
  const e = app.auto;
  Trust.show($("trust"), e);
  showPipelineBanner();
  if (!e) { figures("auto-figures", []); return; }
  const h = e.hypothesis || {};
  const flags = (h.flags || []).join(", ");
  figures("auto-figures", [
    ["found", e.found ? "yes" : "no — " + (e.reason || ""), !e.found],
    ["hint", e.hint], ["mode", e.mode],
    ["inliers / correspondences", e.found ? `${e.inliers} / ${e.correspondences}` : null],
    ["reprojection RMS", e.found ? f2(e.reprojection_rmse_px) + " px" : null],
    ["σ rotation", e.found ? f2(e.std_rot_deg) + "°" : null],
    ["σ centroid x, y, z", e.found && e.std_centroid_mm ? e.std_centroid_mm.map((x) => f2(x, 3)).join(", ") + " mm" : null],
    ["hypothesis", h.source ? `${h.source} (margin ${f2(h.margin, 3)})` : null],
    ["flags", flags || null, !!flags],
    ["locator", e.locator ? `p = ${f2(e.locator.mean_probability)}${e.locator.unsure ? " (unsure)" : ""}` : null, e.locator && e.locator.unsure],
    ["time", e.timings_ms ? f2(e.timings_ms.total, 0) + " ms" : null],
  ]);
}

// The pipeline estimate whose pose the page is showing, if any: the last "Run pipeline", or in
// review mode the frame's own.
function shownEstimate() {
  const review = app.info && app.info.review ? app.info.review.estimate : null;
  return [app.auto, review].find((e) => e && e.found && e.cam_R_m2c && app.pose && P.samePose(app.pose, P.fromBop(e), 1e-9)) || null;
}

// Over the frame, while the pose shown is the pipeline's own: whether it is trusted, and why not.
function showPipelineBanner() {
  const b = $("pipeline-banner");
  const d = Trust.decision(shownEstimate());
  b.hidden = !d;
  if (b.hidden) return;
  b.dataset.state = d.state;
  const p = d.p === null ? "" : ` · P(right) ${d.p.toFixed(2)}`;
  b.querySelector("b").textContent = d.state === "trusted" ? "Pipeline pose: trusted" + p : d.state === "untrusted" ? "Pipeline pose: NOT trusted" + p : "Pipeline pose: no trust decision";
  b.querySelector("span").textContent = d.state === "trusted" ? "check it before accepting" : d.reasons.join("; ");
}

async function runAuto() {
  $("busy").hidden = false;
  try {
    const n = app.mask.count();
    const r = await (await api("/api/auto", { slot: app.slot, mask: n ? app.mask.toRle() : null })).json();
    app.auto = r.estimate;
    showAuto();
    if (r.pose) { setPose(P.fromBop(r.pose), true); message("started from the pipeline's pose"); }
    else { changed(); message("the pipeline found no incus: " + (r.estimate.reason || ""), true); }
  } catch (e) { message("pipeline: " + e.message, true); }
  finally { $("busy").hidden = true; }
}

// ---------- mask ----------

function maskRecord(rec) {
  if (!rec) return;
  const m = app.mask;
  push({ undo: () => { m.restore(rec.rect, rec.before); showMaskCount(); }, redo: () => { m.restore(rec.rect, rec.after); showMaskCount(); } });
  showMaskCount();
}

function showMaskCount() { $("mask-count").textContent = `${app.mask.count().toLocaleString()} px`; }

function closePolygon(subtract) {
  if (app.polygon.length >= 3) maskRecord(app.mask.polygon(app.polygon, subtract ? 0 : 1));
  app.polygon = [];
  drawMarks();
}

// ---------- save ----------

function state() {
  return {
    slot: app.slot, pose: P.toBop(app.pose), view: { opacity: app.opacity, show: app.show },
    pairs: app.pairs.map((p) => ({ uv: p.uv, mesh: p.mesh, face: p.face, barycentric: p.barycentric })),
    auto: app.auto, pnp: app.pnp, mask: app.mask.toRle(),
  };
}

function showSaveState(text, error) {
  const s = $("save-state");
  s.className = "save-state" + (error ? " error" : app.dirty ? " dirty" : "");
  s.textContent = text || (app.dirty ? "unsaved changes" : s.textContent);
}

async function save(status) {
  if (app.saving) return;
  app.saving = true;
  try {
    const body = state();
    if (app.session.mode === "review") body.status = status || (P.angleBetween(app.pose, app.reviewPose || app.pose) < 1e-9 ? "accepted" : "corrected");
    const r = await (await api("/api/save", body)).json();
    app.dirty = false;
    app.info.saved = true;
    if (app.session.mode === "review") { app.status = body.status; await refreshSession(); }
    showSaveState("saved " + new Date().toLocaleTimeString());
    message(`saved ${r.written.join(", ")} in ${r.folder}`);
  } catch (e) {
    showSaveState("save failed", true);
    message("save: " + e.message, true);
  } finally { app.saving = false; }
}

// Autosave writes the case AUTOSAVE_MS after the last change, and on leaving the page.
const AUTOSAVE_MS = 4000;

function autosaveWanted() {
  if (!$("autosave").checked || !app.session) return false;
  // In review mode a frame becomes a case only when accepted: autosave keeps accepted ones.
  return app.session.mode !== "review" || app.status === "accepted" || app.status === "corrected";
}

function scheduleAutosave() {
  clearTimeout(app.autoTimer);
  if (!autosaveWanted()) return;
  app.autoTimer = setTimeout(() => { if (app.dirty) save(app.session.mode === "review" ? "corrected" : undefined); }, AUTOSAVE_MS);
}

// Whether the save could be sent: keepalive bodies are limited (64 KiB in Chromium), so a larger
// one (a very ragged mask) is not tried and the page asks before leaving instead.
function saveOnLeaving() {
  const body = state();
  if (app.session.mode === "review") body.status = "corrected"; // as the timer's save
  const text = JSON.stringify(body);
  if (text.length > 60000) return false;
  clearTimeout(app.autoTimer);
  fetch("/api/save", { method: "POST", keepalive: true, headers: { "Content-Type": "application/json" }, body: text });
  return true;
}

// ---------- review ----------

async function refreshSession() {
  app.session = await (await api("/api/session")).json();
  const review = app.session.mode === "review";
  $("review-nav").hidden = !review;
  $("review-panel").hidden = !review;
  if (!review) return;
  const list = $("review-list");
  list.replaceChildren();
  app.session.frames.forEach((f, i) => {
    const li = document.createElement("li");
    const untrusted = f.found && f.trusted === false ? ' <small class="untrusted" title="the pipeline does not trust this pose">untrusted</small>' : "";
    li.innerHTML = `${f.name} <span class="badge ${f.status}">${f.status}</span>${f.found ? untrusted : " <small>(no pose)</small>"}`;
    li.className = i === app.slot ? "current" : "";
    li.onclick = () => openSlot(i);
    list.appendChild(li);
  });
  const cur = app.session.frames[app.slot];
  $("review-pos").textContent = `${app.slot + 1} / ${app.session.frames.length}`;
  $("review-status").textContent = cur.status;
  $("review-status").className = "badge " + cur.status;
  app.status = cur.status;
}

async function reject() {
  try {
    await api("/api/decide", { slot: app.slot, status: "rejected" });
    app.dirty = false;
    await refreshSession();
    message("rejected");
    if (app.slot + 1 < app.session.frames.length) openSlot(app.slot + 1);
  } catch (e) { message(e.message, true); }
}

async function accept() {
  await save();
  if (!app.dirty && app.slot + 1 < app.session.frames.length) openSlot(app.slot + 1);
}

// ---------- opening a frame ----------

// `app.opened` is the slot whose frame is fully shown (null while one is loading).
async function openSlot(slot) {
  app.opened = null;
  try {
    await loadSlot(slot);
    app.opened = slot;
  } catch (e) { message(e.message, true); }
}

async function loadSlot(slot) {
  if (app.dirty && app.info && (app.session.mode !== "review" || app.status === "accepted" || app.status === "corrected")) await save();
  app.slot = slot;
  const info = await (await api(`/api/case?slot=${slot}`)).json();
  app.info = info;
  const a = info.annotation;
  $("case-name").textContent = `${info.name} · ${info.width}×${info.height} · f ${info.camera.fx}`;
  const frame = $("frame");
  await new Promise((ok) => { frame.onload = ok; frame.onerror = ok; frame.src = `/api/frame.png?slot=${slot}&t=${Date.now()}`.replace(/&t=\d+/, ""); });
  if (!app.view || app.view.width !== info.width || app.view.height !== info.height) {
    app.view = new View($("viewport"), $("stage"), info.width, info.height);
    app.view.onChange(() => { drawMarks(); $("zoom").textContent = `zoom ${app.view.scale.toFixed(2)}×`; });
    app.mask = new Mask($("mask"), info.width, info.height);
    $("mask").style.width = info.width + "px";
    $("mask").style.height = info.height + "px";
  }
  app.mask.fromRle(a.mask);
  app.pose = P.fromBop(a.pose);
  app.startPose = app.pose;
  app.reviewPose = info.review.pipeline_pose ? P.fromBop(info.review.pipeline_pose) : null;
  app.pairs = a.pairs;
  app.pending = null;
  app.polygon = [];
  app.opacity = a.view.opacity;
  app.show = Object.assign({ ossicles: true, facial_nerve: true, chorda: true }, a.view.show);
  app.auto = a.auto;
  app.pnp = a.pnp;
  app.undo = []; app.redo = []; app.dirty = false;
  $("undo").disabled = $("redo").disabled = true;
  $("opacity").value = app.opacity;
  $("opacity-value").textContent = app.opacity.toFixed(2);
  buildMeshToggles();
  showSaveState(info.saved ? "saved case" : "new case");
  if (app.session.mode === "review") {
    Trust.show($("review-trust"), info.review.estimate);
    figures("review-estimate", [
      ["pipeline", info.review.estimate.found ? "found" : "nothing found", !info.review.estimate.found],
      ["reprojection RMS", info.review.estimate.reprojection_rmse_px !== undefined ? f2(info.review.estimate.reprojection_rmse_px) + " px" : null],
      ["σ rotation", info.review.estimate.std_rot_deg !== undefined ? f2(info.review.estimate.std_rot_deg) + "°" : null],
      ["flags", info.review.estimate.hypothesis && (info.review.estimate.hypothesis.flags || []).join(", ") || null, true],
    ]);
    await refreshSession();
  }
  showPose(); showPairs(); showPnp(); showAuto(); showMaskCount();
  zoomToOssicles();
  requestRender();
}

function zoomToOssicles() {
  // The ossicles' projected box, from the last render's window or the centroid.
  const c = P.project(app.info.camera, app.pose, app.info.centroid);
  if (!c) { app.view.fit(); return; }
  const half = 0.6 * app.info.extent_mm * app.info.camera.fx / centroidCam()[2];
  app.view.fit([c[0] - half, c[1] - half, c[0] + half, c[1] + half]);
}

function buildMeshToggles() {
  const box = $("mesh-toggles");
  box.replaceChildren();
  for (const [key, name, colour] of ROLES) {
    if (!app.info.meshes.some((m) => m.role === key)) continue;
    const l = document.createElement("label");
    l.className = "check";
    l.innerHTML = `<input type="checkbox" data-mesh="${key}"${app.show[key] ? " checked" : ""}><span class="swatch"></span>${name}`;
    l.querySelector(".swatch").style.background = colour;
    l.querySelector("input").onchange = (ev) => { app.show[key] = ev.target.checked; changed(); requestRender(); };
    box.appendChild(l);
  }
}

// ---------- tools and pointer ----------

function setTool(t) {
  app.tool = t;
  for (const b of document.querySelectorAll("#tools [data-tool]")) b.classList.toggle("active", b.dataset.tool === t);
  $("viewport").className = "tool-" + t;
  if (t !== "polygon") app.polygon = [];
  drawMarks();
}

// Pose drags (docs/annotate.md): degrees of turn per CSS pixel; Alt+wheel's depth step, a
// fraction of the ossicles' depth per wheel notch.
const DRAG_TURN = 0.3 * P.DEG;
const WHEEL_DEPTH = 0.002;

let drag = null;
function pointerDown(ev) {
  $("viewport").focus();
  const uv = app.view.toFrame(ev);
  const pan = ev.button === 1 || (ev.button === 0 && app.spaceDown);
  if (pan) { drag = { kind: "pan", last: app.view.local(ev) }; $("viewport").classList.add("panning"); return; }
  if (app.tool === "pose" && (ev.button === 0 || ev.button === 2)) {
    const kind = ev.button === 2 || ev.shiftKey ? "rotate" : ev.ctrlKey || ev.metaKey ? "roll" : "move";
    drag = { kind, start: app.pose, last: app.view.local(ev), uv };
    return;
  }
  if (ev.button !== 0) return;
  if (!app.view.inside(uv[0], uv[1])) return;
  if (app.tool === "pair") { pairClick(uv); return; }
  if (app.tool === "brush" || app.tool === "eraser") {
    const s = new Stroke(app.mask, app.brush, app.tool === "brush" ? 1 : 0);
    s.to(uv);
    drag = { kind: "stroke", stroke: s };
    return;
  }
  if (app.tool === "polygon") {
    if (app.polygon.length >= 3) {
      const [fx, fy] = app.view.toScreen(app.polygon[0][0], app.polygon[0][1]);
      const [sx, sy] = app.view.local(ev);
      if (Math.hypot(fx - sx, fy - sy) < 8) { closePolygon(ev.altKey); return; }
    }
    app.polygon.push(uv);
    drawMarks();
    return;
  }
  if (app.tool === "fill") maskRecord(app.mask.fill(uv[0], uv[1], ev.altKey ? 0 : 1));
}

function pointerMove(ev) {
  const uv = app.view.toFrame(ev);
  app.cursor = uv;
  $("cursor").textContent = `u ${uv[0].toFixed(1)}  v ${uv[1].toFixed(1)}`;
  if (!drag) { if (app.tool !== "pose" && app.tool !== "pair") drawMarks(); return; }
  if (drag.kind === "stroke") { drag.stroke.to(uv); drawMarks(); return; }
  const here = app.view.local(ev);
  const dx = here[0] - drag.last[0], dy = here[1] - drag.last[1];
  if (drag.kind === "pan") { app.view.panBy(dx, dy); drag.last = here; return; }
  const K = app.info.camera, c = centroidCam();
  let p = app.pose;
  if (drag.kind === "move") {
    // The centroid follows the cursor: a screen step of d CSS px is d / scale frame px.
    const s = app.view.scale;
    p = P.translate(p, [dx / s * c[2] / K.fx, dy / s * c[2] / K.fy, 0]);
  } else if (drag.kind === "rotate") {
    // Trackball-like: the side facing the camera follows the cursor, 0.3° per CSS pixel. The
    // camera looks along +z, so that side moves to +x under a turn of -dx about y, and to +y
    // under a turn of +dy about x.
    p = P.rotateAbout(p, P.axisAngle([0, 1, 0], -dx * DRAG_TURN), c);
    p = P.rotateAbout(p, P.axisAngle([1, 0, 0], dy * DRAG_TURN), c);
  } else if (drag.kind === "roll") {
    const q = P.project(K, p, app.info.centroid);
    const [ox, oy] = app.view.toScreen(q[0], q[1]);
    const a0 = Math.atan2(drag.last[1] - oy, drag.last[0] - ox), a1 = Math.atan2(here[1] - oy, here[0] - ox);
    p = P.rotateAbout(p, P.axisAngle([0, 0, 1], a1 - a0), c);
  }
  drag.last = here;
  setPose(p, false);
}

function pointerUp() {
  if (!drag) return;
  const d = drag;
  drag = null;
  $("viewport").classList.remove("panning");
  if (d.kind === "stroke") { maskRecord(d.stroke.finish()); return; }
  if (d.kind === "move" || d.kind === "rotate" || d.kind === "roll") {
    const before = d.start, after = app.pose;
    if (before !== after) push({ undo: () => setPose(before), redo: () => setPose(after) });
  }
}

function wheel(ev) {
  ev.preventDefault();
  if (app.tool === "pose" && ev.altKey) {
    const c = centroidCam();
    stepPose(P.translate(app.pose, [0, 0, (ev.deltaY > 0 ? 1 : -1) * WHEEL_DEPTH * c[2]]));
    return;
  }
  const [sx, sy] = app.view.local(ev);
  app.view.zoomAt(sx, sy, Math.pow(1.0015, -ev.deltaY));
}

function keyDown(ev) {
  if (ev.target instanceof HTMLInputElement && ev.target.type !== "checkbox" && ev.target.type !== "range") return;
  const k = ev.key, ctrl = ev.ctrlKey || ev.metaKey;
  if (ctrl && (k === "z" || k === "Z")) { ev.preventDefault(); ev.shiftKey ? redo() : undo(); return; }
  if (ctrl && k === "y") { ev.preventDefault(); redo(); return; }
  if (ctrl && k === "s") { ev.preventDefault(); app.session.mode === "review" ? accept() : save(); return; }
  if (ctrl) return;
  if (k === " ") { app.spaceDown = true; ev.preventDefault(); return; }
  const tools = { 1: "pose", 2: "pair", 3: "brush", 4: "eraser", 5: "polygon", 6: "fill" };
  if (tools[k]) { setTool(tools[k]); return; }
  const lower = k.length === 1 ? k.toLowerCase() : k;
  if (P.KEYS[lower]) {
    ev.preventDefault();
    const factor = ev.shiftKey ? 10 : ev.altKey ? 0.1 : 1;
    stepPose(P.keyStep(app.pose, app.info.centroid, lower, factor));
    return;
  }
  switch (lower) {
    case "Enter": if (app.tool === "polygon") closePolygon(ev.altKey); else solve(); break;
    case "Escape": app.pending = null; app.polygon = []; showPairs(); drawMarks(); $("help").hidden = true; break;
    case "Backspace":
      if (app.tool === "polygon" && app.polygon.length) { app.polygon.pop(); drawMarks(); }
      else if (app.pending) { app.pending = null; showPairs(); drawMarks(); }
      else if (app.pairs.length) setPairs(app.pairs.slice(0, -1), true);
      break;
    case "[": setBrush(app.brush - 1); break;
    case "]": setBrush(app.brush + 1); break;
    case "o": $("show-overlay").click(); break;
    case "m": $("show-mask").click(); break;
    case "z": zoomToOssicles(); break;
    case "Home": app.view.fit(); break;
    case "+": case "=": app.view.zoomAt(app.view.viewport.clientWidth / 2, app.view.viewport.clientHeight / 2, 1.25); break;
    case "-": app.view.zoomAt(app.view.viewport.clientWidth / 2, app.view.viewport.clientHeight / 2, 0.8); break;
    case "?": $("help").hidden = !$("help").hidden; break;
    case "y": if (app.session.mode === "review") accept(); break;
    case "n": if (app.session.mode === "review") reject(); break;
    case "PageDown": if (app.session.mode === "review" && app.slot + 1 < app.session.frames.length) openSlot(app.slot + 1); break;
    case "PageUp": if (app.session.mode === "review" && app.slot > 0) openSlot(app.slot - 1); break;
    default: return;
  }
  ev.preventDefault();
}

function setBrush(n) {
  app.brush = Math.max(1, Math.min(60, n));
  $("brush-size").value = app.brush;
  $("brush-value").textContent = app.brush + " px";
  drawMarks();
}

// ---------- wiring ----------

function wire() {
  const vp = $("viewport");
  vp.addEventListener("pointerdown", (ev) => { vp.setPointerCapture(ev.pointerId); pointerDown(ev); });
  vp.addEventListener("pointermove", pointerMove);
  vp.addEventListener("pointerup", pointerUp);
  vp.addEventListener("pointercancel", pointerUp);
  vp.addEventListener("pointerleave", () => { app.cursor = null; drawMarks(); });
  vp.addEventListener("contextmenu", (ev) => ev.preventDefault());
  vp.addEventListener("wheel", wheel, { passive: false });
  window.addEventListener("keydown", keyDown);
  window.addEventListener("keyup", (ev) => { if (ev.key === " ") app.spaceDown = false; });
  window.addEventListener("resize", () => drawMarks());
  // Leaving the page: with autosave on, unsaved work is sent with a keepalive request (which the
  // browser finishes after the page is gone); with it off, the browser asks first.
  window.addEventListener("beforeunload", (ev) => {
    if (!app.dirty) return;
    if (!(autosaveWanted() && saveOnLeaving())) ev.preventDefault();
  });
  for (const b of document.querySelectorAll("#tools [data-tool]")) b.onclick = () => setTool(b.dataset.tool);
  $("fit").onclick = () => app.view.fit();
  $("zoom-incus").onclick = zoomToOssicles;
  $("opacity").oninput = (ev) => { app.opacity = parseFloat(ev.target.value); $("opacity-value").textContent = app.opacity.toFixed(2); requestRender(); };
  $("opacity").onchange = () => changed();
  $("show-overlay").onchange = (ev) => { app.showOverlay = ev.target.checked; requestRender(); };
  $("show-mask").onchange = (ev) => { app.showMask = ev.target.checked; $("mask").hidden = !app.showMask; };
  for (const k of ["tx", "ty", "tz", "rx", "ry", "rz"]) $(k).onchange = poseFromFields;
  $("reset-pose").onclick = () => setPose(app.startPose, true);
  $("solve").onclick = solve;
  $("clear-pairs").onclick = () => { app.pending = null; setPairs([], true); };
  $("auto").onclick = runAuto;
  $("brush-size").oninput = (ev) => setBrush(parseInt(ev.target.value, 10));
  $("clear-mask").onclick = () => maskRecord(app.mask.clear());
  $("undo").onclick = undo;
  $("redo").onclick = redo;
  $("save").onclick = () => (app.session.mode === "review" ? accept() : save());
  $("autosave").onchange = scheduleAutosave;
  $("help-button").onclick = () => { $("help").hidden = false; };
  $("help-close").onclick = () => { $("help").hidden = true; };
  $("accept").onclick = accept;
  $("reject").onclick = reject;
  $("prev").onclick = () => app.slot > 0 && openSlot(app.slot - 1);
  $("next").onclick = () => app.slot + 1 < app.session.frames.length && openSlot(app.slot + 1);
}

async function main() {
  wire();
  setTool("pose");
  setBrush(app.brush);
  try {
    await refreshSession();
    await loadSlot(0);
    app.opened = 0;
    app.ready = true;
  } catch (e) { message(e.message, true); }
}

main();
