// The labelling page: one image of a label set on a canvas (zoom with the wheel, pan with Space or the middle
// button), endpoint / knot-box / pull-point tools with keyboard shortcuts, undo and redo, the suggestion drawn
// dashed and accepted with one key, saving under If-Match with a conflict panel on 412, and "next" leasing
// the next unlabelled image. A viewer gets the same picture without the tools.
"use strict";

const B = JSON.parse(document.getElementById("boot").textContent);
const canvas = document.getElementById("canvas");
const ctx = canvas.getContext("2d");
const HIT_PX = 9; // screen pixels within which a click picks an endpoint or a pull point
const COLORS = { endpoint: "#3ad16b", hidden: "#f0d030", knot: "#4aa3ff", pull: "#ff5db1", sug: "#f0a030", sel: "#ffffff" };

const S = {
  image: null,       // the ImageOut being labelled
  etag: null,
  doc: emptyDoc(),
  pic: null,         // the decoded image
  tool: "endpoint",
  sel: null,         // {kind: "endpoint" | "knot", i}
  pending: null,     // the first pull point, waiting for the second
  drag: null,        // a box being drawn {x0, y0, x1, y1}
  pan: null,         // {sx, sy, ox, oy}
  space: false,
  view: { scale: 1, ox: 0, oy: 0 },
  undo: [], redo: [],
  dirty: false,
};

// For the benchmark: [kind, ms] of every "open" (next image requested -> drawn) and "save" (PUT -> answered).
window.sgtmTimings = [];

function emptyDoc() { return { endpoints: [], knots: [], no_cable_visible: false, unusable: false }; }
function clone(x) { return JSON.parse(JSON.stringify(x)); }
function r2(v) { return Math.round(v * 100) / 100; }
function say(id, text) { document.getElementById(id).textContent = text; }

// ------------------------------------------------------------------ coordinates
function toImage(ev) {
  const rect = canvas.getBoundingClientRect();
  const cx = (ev.clientX - rect.left) * (canvas.width / rect.width);
  const cy = (ev.clientY - rect.top) * (canvas.height / rect.height);
  return { x: (cx - S.view.ox) / S.view.scale, y: (cy - S.view.oy) / S.view.scale, cx, cy };
}

// Client (page) coordinates of an image point: what a test clicks to label a known pixel.
function clientOf(x, y) {
  const rect = canvas.getBoundingClientRect();
  const k = rect.width / canvas.width;
  return { x: rect.left + (x * S.view.scale + S.view.ox) * k, y: rect.top + (y * S.view.scale + S.view.oy) * k };
}

function fit() {
  if (!S.image) return;
  const s = Math.min(canvas.width / S.image.width, canvas.height / S.image.height);
  S.view = { scale: s, ox: (canvas.width - S.image.width * s) / 2, oy: (canvas.height - S.image.height * s) / 2 };
}

function clampToImage(p) {
  return { x: r2(Math.min(Math.max(p.x, 0), S.image.width)), y: r2(Math.min(Math.max(p.y, 0), S.image.height)) };
}

// ------------------------------------------------------------------ drawing
function drawDoc(doc, dashed) {
  const k = S.view.scale;
  ctx.save();
  ctx.setLineDash(dashed ? [6, 4] : []);
  doc.knots.forEach((kn, i) => {
    const [x0, y0, x1, y1] = kn.box;
    const sel = !dashed && S.sel && S.sel.kind === "knot" && S.sel.i === i;
    ctx.strokeStyle = dashed ? COLORS.sug : sel ? COLORS.sel : COLORS.knot;
    ctx.lineWidth = sel ? 3 : 2;
    ctx.strokeRect(S.view.ox + x0 * k, S.view.oy + y0 * k, (x1 - x0) * k, (y1 - y0) * k);
    ctx.fillStyle = ctx.strokeStyle;
    ctx.font = "13px system-ui";
    ctx.fillText(kn.class, S.view.ox + x0 * k + 3, S.view.oy + y0 * k - 4);
    (kn.pull_points || []).forEach((p, j) => {
      const px = S.view.ox + p[0] * k, py = S.view.oy + p[1] * k;
      ctx.fillStyle = dashed ? COLORS.sug : COLORS.pull;
      ctx.beginPath(); ctx.arc(px, py, 6, 0, 2 * Math.PI); ctx.fill();
      ctx.fillStyle = "#000"; ctx.font = "bold 10px system-ui"; ctx.fillText(String(j + 1), px - 3, py + 4);
    });
  });
  doc.endpoints.forEach((e, i) => {
    const sel = !dashed && S.sel && S.sel.kind === "endpoint" && S.sel.i === i;
    const px = S.view.ox + e.x * k, py = S.view.oy + e.y * k;
    ctx.strokeStyle = dashed ? COLORS.sug : sel ? COLORS.sel : (e.visible ? COLORS.endpoint : COLORS.hidden);
    ctx.lineWidth = sel ? 3 : 2;
    ctx.beginPath(); ctx.arc(px, py, 8, 0, 2 * Math.PI); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(px - 11, py); ctx.lineTo(px + 11, py); ctx.moveTo(px, py - 11); ctx.lineTo(px, py + 11); ctx.stroke();
  });
  ctx.restore();
}

function draw() {
  ctx.fillStyle = "#111";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  if (!S.image) return;
  if (S.pic) {
    ctx.imageSmoothingEnabled = S.view.scale < 2;
    ctx.drawImage(S.pic, S.view.ox, S.view.oy, S.image.width * S.view.scale, S.image.height * S.view.scale);
  }
  if (S.image.suggestion) drawDoc(S.image.suggestion, true);
  drawDoc(S.doc, false);
  const k = S.view.scale;
  if (S.drag) {
    ctx.save(); ctx.strokeStyle = COLORS.knot; ctx.setLineDash([3, 3]);
    const { x0, y0, x1, y1 } = S.drag;
    ctx.strokeRect(S.view.ox + x0 * k, S.view.oy + y0 * k, (x1 - x0) * k, (y1 - y0) * k);
    ctx.restore();
  }
  if (S.pending) {
    ctx.fillStyle = COLORS.pull;
    ctx.beginPath(); ctx.arc(S.view.ox + S.pending.x * k, S.view.oy + S.pending.y * k, 6, 0, 2 * Math.PI); ctx.fill();
  }
  renderItems();
}

function renderItems() {
  const ol = document.getElementById("items");
  const rows = [];
  S.doc.endpoints.forEach((e, i) => rows.push({ kind: "endpoint", i, text: `endpoint (${e.x.toFixed(0)}, ${e.y.toFixed(0)})${e.visible ? "" : " · hidden"}` }));
  S.doc.knots.forEach((kn, i) => rows.push({ kind: "knot", i, text: `${kn.class} knot${kn.pull_points ? " · pull points 1, 2" : ""}` }));
  ol.innerHTML = rows.map((r) => `<li data-kind="${r.kind}" data-i="${r.i}" class="${S.sel && S.sel.kind === r.kind && S.sel.i === r.i ? "selected" : ""}">${esc(r.text)}</li>`).join("")
    || `<li class="muted">nothing labelled${S.image && S.image.suggestion ? " (a suggestion is shown dashed)" : ""}</li>`;
  document.getElementById("flag-no-cable").checked = !!S.doc.no_cable_visible;
  document.getElementById("flag-unusable").checked = !!S.doc.unusable;
}

// ------------------------------------------------------------------ editing
function change(fn) {
  S.undo.push(clone(S.doc));
  S.redo = [];
  fn(S.doc);
  S.dirty = true;
  say("save-state", "unsaved changes");
  draw();
}

function undo() { if (!S.undo.length) return; S.redo.push(clone(S.doc)); S.doc = S.undo.pop(); select(null); S.dirty = true; draw(); }
function redo() { if (!S.redo.length) return; S.undo.push(clone(S.doc)); S.doc = S.redo.pop(); select(null); S.dirty = true; draw(); }

// A new selection drops a half-placed pair of pull points: they belong to the box they were started in.
function select(sel) {
  S.sel = sel;
  S.pending = null;
  syncClass();
}

function setTool(t) {
  S.tool = t;
  S.pending = null;
  document.querySelectorAll("[data-tool]").forEach((b) => b.setAttribute("aria-pressed", String(b.dataset.tool === t)));
  if (t === "pull" && !(S.sel && S.sel.kind === "knot")) showError(document.getElementById("label-error"), "Select a knot box first, then click its two pull points.");
}

function hit(p) {
  const tol = HIT_PX / S.view.scale;
  const e = S.doc.endpoints.findIndex((q) => Math.hypot(q.x - p.x, q.y - p.y) <= tol);
  if (e >= 0) return { kind: "endpoint", i: e };
  let best = null;
  S.doc.knots.forEach((kn, i) => {
    const [x0, y0, x1, y1] = kn.box;
    if (p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1) {
      const area = (x1 - x0) * (y1 - y0);
      if (!best || area < best.area) best = { kind: "knot", i, area };
    }
  });
  return best && { kind: best.kind, i: best.i };
}

function inBox(kn, p) { const [x0, y0, x1, y1] = kn.box; return p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1; }

function onDown(ev) {
  if (!S.image) return;
  const p = toImage(ev);
  if (ev.button === 1 || S.space) {
    S.pan = { sx: p.cx, sy: p.cy, ox: S.view.ox, oy: S.view.oy };
    ev.preventDefault();
    return;
  }
  if (ev.button !== 0 || !B.canLabel) return;
  showError(document.getElementById("label-error"), "");
  const q = clampToImage(p);
  if (S.tool === "box") { S.drag = { x0: q.x, y0: q.y, x1: q.x, y1: q.y }; return; }
  if (S.tool === "pull") {
    const kn = S.sel && S.sel.kind === "knot" ? S.doc.knots[S.sel.i] : null;
    if (!kn) { showError(document.getElementById("label-error"), "Select a knot box first (click inside it)."); return; }
    if (!inBox(kn, q)) { showError(document.getElementById("label-error"), "A pull point must lie inside its knot box."); return; }
    if (!S.pending || S.pending.knot !== S.sel.i) { S.pending = { ...q, knot: S.sel.i }; draw(); return; }
    const first = S.pending, i = S.sel.i;
    S.pending = null;
    change((d) => { d.knots[i].pull_points = [[first.x, first.y], [q.x, q.y]]; });
    return;
  }
  const h = hit(p);
  if (h && (h.kind === "endpoint" || S.tool !== "endpoint")) { select(h); draw(); return; }
  change((d) => { d.endpoints.push({ x: q.x, y: q.y, visible: true }); });
  S.sel = { kind: "endpoint", i: S.doc.endpoints.length - 1 };
  draw();
}

function onMove(ev) {
  if (!S.image) return;
  const p = toImage(ev);
  if (S.pan) {
    S.view.ox = S.pan.ox + (p.cx - S.pan.sx);
    S.view.oy = S.pan.oy + (p.cy - S.pan.sy);
    draw();
  } else if (S.drag) {
    const q = clampToImage(p);
    S.drag.x1 = q.x; S.drag.y1 = q.y;
    draw();
  }
}

function onUp(ev) {
  if (S.pan) { S.pan = null; return; }
  if (!S.drag) return;
  const d = S.drag;
  S.drag = null;
  const box = [Math.min(d.x0, d.x1), Math.min(d.y0, d.y1), Math.max(d.x0, d.x1), Math.max(d.y0, d.y1)];
  if ((box[2] - box[0]) * S.view.scale < 4 || (box[3] - box[1]) * S.view.scale < 4) {
    select(hit(toImage(ev))); // a click, not a drag: select what is under it
    draw();
    return;
  }
  const cls = document.getElementById("knot-class").value;
  change((doc) => { doc.knots.push({ box, class: cls, pull_points: null }); });
  S.sel = { kind: "knot", i: S.doc.knots.length - 1 };
  draw();
}

function onWheel(ev) {
  if (!S.image) return;
  ev.preventDefault();
  const p = toImage(ev);
  const f = ev.deltaY < 0 ? 1.15 : 1 / 1.15;
  const scale = Math.min(Math.max(S.view.scale * f, 0.1), 20);
  S.view.ox = p.cx - p.x * scale;
  S.view.oy = p.cy - p.y * scale;
  S.view.scale = scale;
  draw();
}

function syncClass() {
  if (S.sel && S.sel.kind === "knot") document.getElementById("knot-class").value = S.doc.knots[S.sel.i].class;
}

function deleteSelection() {
  if (!S.sel) return;
  const { kind, i } = S.sel;
  change((d) => { (kind === "endpoint" ? d.endpoints : d.knots).splice(i, 1); });
  select(null);
  draw();
}

function toggleVisible() {
  if (!(S.sel && S.sel.kind === "endpoint")) return;
  const i = S.sel.i;
  change((d) => { d.endpoints[i].visible = !d.endpoints[i].visible; });
}

function acceptSuggestion() {
  if (!S.image || !S.image.suggestion) { showError(document.getElementById("label-error"), "This image has no suggestion."); return; }
  const sug = clone(S.image.suggestion);
  change((d) => { Object.assign(d, emptyDoc(), sug); });
  select(null);
  say("save-state", "suggestion accepted: correct it, then save");
}

// ------------------------------------------------------------------ loading and saving
async function fetchImage(url) {
  const r = await fetch(url, { headers: { Accept: "application/json" }, credentials: "same-origin" });
  const data = await r.json().catch(() => null);
  if (!r.ok) { const e = new Error(errorText(r.status, data)); e.status = r.status; throw e; }
  return { image: data, etag: r.headers.get("ETag") };
}

function show(image, etag, t0) {
  S.image = image; S.etag = etag;
  S.doc = image.annotation ? clone(image.annotation) : emptyDoc();
  S.undo = []; S.redo = []; S.sel = null; S.pending = null; S.dirty = false;
  document.getElementById("conflict").hidden = true;
  say("image-status", `image ${image.id} · ${image.width} x ${image.height} · ${image.status} · version ${image.version}` +
    (image.trial_id ? ` · trial ${image.trial_id} frame ${image.frame_n}` : image.frame_n !== null ? ` · simulated frame ${image.frame_n}` : "") +
    (image.suggestion ? ` · suggestion from ${{ sim: "the simulator", model: "the model" }[image.suggestion_source] || "an import"}` : ""));
  say("save-state", image.labelled_by ? `labelled by ${image.labelled_by}` : "");
  const rev = document.getElementById("review");
  rev.hidden = !(B.canReview && image.annotation && image.status !== "reviewed");
  history.replaceState(null, "", `/label/${B.set.id}?image=${image.id}`);
  fit();
  const pic = new Image();
  pic.onload = () => {
    if (S.image !== image) return; // a later image was opened before this one arrived
    S.pic = pic; draw(); window.sgtmLabelReady = image.id;
    if (t0 !== undefined) window.sgtmTimings.push(["open", performance.now() - t0]);
  };
  pic.src = image.image_url;
  S.pic = null;
  draw();
}

async function loadNext(skip) {
  if (!B.canLabel) {
    const page = await api("GET", `/api/label-sets/${B.set.id}/images?limit=1`);
    if (!page.items.length) { say("image-status", "This set has no images yet."); return; }
    const { image, etag } = await fetchImage(`/api/images/${page.items[0].id}`);
    show(image, etag);
    return;
  }
  try {
    const t0 = performance.now();
    const { image, etag } = await fetchImage(`/api/label-sets/${B.set.id}/next` + (skip ? `?skip=${skip}` : ""));
    show(image, etag, t0);
  } catch (e) {
    if (e.status === 404) { say("image-status", "Every image of this set is labelled (or held by another labeller)."); S.image = null; draw(); return; }
    showError(null, e.message);
  }
}

async function save(force) {
  if (!S.image || !B.canLabel) return false;
  const err = document.getElementById("label-error");
  showError(err, "");
  const doc = clone(S.doc);
  doc.no_cable_visible = document.getElementById("flag-no-cable").checked;
  doc.unusable = document.getElementById("flag-unusable").checked;
  const t0 = performance.now();
  const r = await fetch(`/api/images/${S.image.id}/annotation`, {
    method: "PUT", credentials: "same-origin",
    headers: { "Content-Type": "application/json", Accept: "application/json", "If-Match": force || S.etag, "X-CSRF-Token": csrfToken() },
    body: JSON.stringify(doc),
  });
  const data = await r.json().catch(() => null);
  window.sgtmTimings.push(["save", performance.now() - t0]);
  if (r.status === 412) {
    const cur = data.current;
    S.conflict = { image: cur, etag: r.headers.get("ETag") };
    say("conflict-what", `It is at version ${cur.version}${cur.labelled_by ? `, saved by ${cur.labelled_by}` : ""}: ` +
      `${cur.annotation ? `${cur.annotation.endpoints.length} endpoints, ${cur.annotation.knots.length} knots` : "no labels"} ` +
      `(yours: ${doc.endpoints.length} endpoints, ${doc.knots.length} knots).`);
    document.getElementById("conflict").hidden = false;
    return false;
  }
  if (!r.ok) { showError(err, errorText(r.status, data)); return false; }
  S.dirty = false;
  S.image = data; S.etag = r.headers.get("ETag");
  say("save-state", `saved · version ${data.version}`);
  say("image-status", `image ${data.id} · ${data.width} x ${data.height} · ${data.status} · version ${data.version}`);
  document.getElementById("review").hidden = !(B.canReview && data.status !== "reviewed");
  refreshProgress();
  return true;
}

async function refreshProgress() {
  try {
    const s = await api("GET", `/api/label-sets/${B.set.id}`);
    say("set-progress", `${s.images_labelled} / ${s.images_total} labelled · ${s.images_reviewed} reviewed` + (s.status === "generating" ? " · generating" : ""));
  } catch (e) { /* the page still works */ }
}

async function next() {
  const current = S.image ? S.image.id : null;
  if (S.dirty) {
    if (!(await save())) return;
    await loadNext();
  } else {
    await loadNext(current); // nothing to save: pass this image over (its lease ends) instead of reopening it
  }
}

// ------------------------------------------------------------------ wiring
function bind(id, fn) { const el = document.getElementById(id); if (el) el.addEventListener("click", fn); }

document.addEventListener("DOMContentLoaded", async () => {
  window.sgtmLabel = { clientOf, state: S };
  canvas.addEventListener("mousedown", onDown);
  window.addEventListener("mousemove", onMove);
  window.addEventListener("mouseup", onUp);
  canvas.addEventListener("wheel", onWheel, { passive: false });
  canvas.addEventListener("auxclick", (e) => e.preventDefault());
  document.querySelectorAll("[data-tool]").forEach((b) => b.addEventListener("click", () => setTool(b.dataset.tool)));
  bind("toggle-visible", toggleVisible);
  bind("delete", deleteSelection);
  bind("undo", undo);
  bind("redo", redo);
  bind("accept", acceptSuggestion);
  bind("save", () => save());
  bind("next", next);
  bind("conflict-reload", () => { const c = S.conflict; if (c) show(c.image, c.etag); });
  bind("conflict-overwrite", async () => { const c = S.conflict; if (c && (await save(c.etag))) document.getElementById("conflict").hidden = true; });
  bind("review", async () => {
    try {
      const data = await api("POST", `/api/images/${S.image.id}/review`);
      S.image = data; document.getElementById("review").hidden = true;
      say("save-state", `reviewed by ${data.reviewed_by}`); refreshProgress();
    } catch (e) { showError(document.getElementById("label-error"), e.message); }
  });
  const cls = document.getElementById("knot-class");
  if (cls) cls.addEventListener("change", () => {
    if (S.sel && S.sel.kind === "knot") { const i = S.sel.i; change((d) => { d.knots[i].class = cls.value; }); }
    cls.blur(); canvas.focus(); // the shortcuts belong to the canvas again, not to the select's type-ahead
  });
  ["flag-no-cable", "flag-unusable"].forEach((id) => document.getElementById(id).addEventListener("change", (e) => {
    const key = id === "flag-no-cable" ? "no_cable_visible" : "unusable";
    const v = e.target.checked;
    change((d) => { d[key] = v; });
    e.target.blur(); canvas.focus(); // Space pans again instead of toggling the box
  }));
  document.getElementById("items").addEventListener("click", (e) => {
    const li = e.target.closest("li[data-kind]");
    if (li) { select({ kind: li.dataset.kind, i: Number(li.dataset.i) }); draw(); }
  });
  document.addEventListener("keydown", (e) => {
    if (e.target.closest("input[type=text], input[type=number], input:not([type]), textarea")) return;
    if (e.key === " ") { S.space = true; e.preventDefault(); return; }
    if (!B.canLabel) return;
    const key = e.key.toLowerCase();
    if ((e.ctrlKey || e.metaKey) && key === "z") { e.preventDefault(); (e.shiftKey ? redo : undo)(); return; }
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const act = { e: () => setTool("endpoint"), b: () => setTool("box"), p: () => setTool("pull"), v: toggleVisible,
      a: acceptSuggestion, s: () => save(), n: next, delete: deleteSelection, backspace: deleteSelection }[key];
    if (act) { e.preventDefault(); act(); }
  });
  document.addEventListener("keyup", (e) => { if (e.key === " ") S.space = false; });
  window.addEventListener("beforeunload", (e) => { if (S.dirty) { e.preventDefault(); e.returnValue = ""; } });
  refreshProgress();
  if (B.image) {
    try { const { image, etag } = await fetchImage(`/api/images/${B.image}`); show(image, etag); }
    catch (e) { showError(null, e.message); }
  } else {
    await loadNext();
  }
});
