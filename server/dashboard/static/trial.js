// The trial page: live status, event log over SSE (resumed by the browser with Last-Event-ID after a drop),
// the latest frame with its overlay, a filmstrip, the action timeline, result metrics, failure modes, cancel,
// and the 3-D view (live through the service's relay, or the recording once finished).
"use strict";

const FINISHED = ["succeeded", "failed", "cancelled", "interrupted"];
const EVENT_TYPES = ["trial_started", "captured", "perceived", "stop_checked", "action_started", "plan_refused",
  "action_finished", "fault", "ground_truth", "trial_finished", "service"];
const boot = JSON.parse(document.getElementById("boot").textContent);
const id = boot.trial.id;
let trial = boot.trial;
let failures = boot.failures;
let frames = [];
let latestN = null;
const actions = new Map(); // "attempt:index" -> {attempt, index, primitive, start, duration, outcome}
const seen = new Set(); // event ids, so a replayed event is never shown twice
// For the benchmark: [event id, stored (ms since epoch, server clock), shown (browser clock)] per event shown,
// and when the stream first opened (events stored before it are backlog, not live).
window.sgtmShown = [];
window.sgtmOpenedAt = null;

function summary(ev) {
  const p = ev.payload;
  switch (ev.type) {
    case "trial_started": return `tier ${p.config.tier}, ${p.config.policy}, ${p.config.perception}; cap ${p.cap_s} s`;
    case "captured": return `frame ${p.frame_id} (${p.purpose})`;
    case "perceived": return `${p.endpoints.length} endpoints, ${p.knots.length} knots` +
      (p.knots.length ? ` (${p.knots.map((k) => `${k.class} ${Number(k.score).toFixed(2)}`).join(", ")})` : "") +
      `; ${(p.compute_s * 1000).toFixed(0)} ms`;
    case "stop_checked": return `segment ${p.segment}: ${p.result.decision} (${p.result.n_points} points), ${p.remaining_m} m left`;
    case "action_started": return `#${p.index} ${p.primitive}` + (p.reason ? ` — ${p.reason}` : "") +
      (p.recovery ? ` (recovery: ${p.recovery})` : "");
    case "plan_refused": return `${p.primitive} not attempted (${p.outcome}): ${p.detail}`;
    case "action_finished": return `#${p.index} ${p.primitive}: ${p.outcome} in ${p.duration_s.toFixed(1)} s`;
    case "fault": return `${p.kind}: ${p.detail}`;
    case "ground_truth": return `${p.n_knots} knot${p.n_knots === 1 ? "" : "s"} (${p.knot_type})` + (p.untangled ? " — untangled" : "");
    case "trial_finished": return `${p.reason}` + (p.safe_stop ? " (safe stop)" : "");
    case "service": return p.message;
    default: return "";
  }
}

function addEventRow(ev) {
  const tr = document.createElement("tr");
  tr.dataset.eventId = ev.id;
  tr.className = `ev-${ev.type}`;
  tr.innerHTML = `<td>${ev.id}</td><td>${Number(ev.t).toFixed(1)}</td><td>${esc(ev.type)}</td><td>${esc(summary(ev))}</td>`;
  const body = document.getElementById("events");
  body.insertBefore(tr, body.firstChild);
  const stamp = /(Z|[+-]\d\d:\d\d)$/.test(ev.created_at) ? ev.created_at : ev.created_at + "Z";
  window.sgtmShown.push([ev.id, Date.parse(stamp), Date.now()]);
}

function setStatus(t) {
  trial = t;
  const badge = document.querySelector("#trial-status [data-field=status]");
  badge.textContent = t.status;
  badge.className = `badge ${t.status}`;
  document.getElementById("current-primitive").textContent = t.current_primitive ? `running ${t.current_primitive}` : "";
  document.querySelector("[data-field=clock]").textContent = Number(t.clock_s).toFixed(1);
  document.querySelector("[data-field=attempt]").textContent = t.attempt;
  const cancel = document.getElementById("cancel");
  if (cancel) cancel.hidden = FINISHED.includes(t.status);
  const err = document.getElementById("trial-error");
  err.textContent = t.error || "";
  err.hidden = !t.error;
  if (t.result) renderMetrics(t.result);
  renderFailures();
}

let refreshing = null;
function refresh() {
  if (refreshing) return refreshing;
  refreshing = (async () => {
    try {
      const [t, f] = await Promise.all([api("GET", `/api/trials/${id}`), api("GET", `/api/trials/${id}/failures`)]);
      failures = f;
      setStatus(t);
    } catch (e) {
      showError(null, e.message);
    } finally {
      refreshing = null;
    }
  })();
  return refreshing;
}

// ---------------------------------------------------------------- frames
function frameUrl(n, kind) { return `/api/trials/${id}/frames/${n}/${kind}`; }

function showFrame(n, bust) {
  const img = document.getElementById("latest-frame");
  const f = frames.find((x) => x.n === n);
  img.src = frameUrl(n, "overlay.png") + (bust ? `?v=${bust}` : "");
  img.hidden = false;
  document.getElementById("latest-caption").textContent = f ? `frame ${f.n} · ${f.purpose} · t = ${f.t.toFixed(1)} s` : "";
  document.querySelectorAll("#filmstrip img").forEach((el) => el.classList.toggle("current", Number(el.dataset.n) === n));
}

async function loadFrames(bust) {
  try {
    frames = await api("GET", `/api/trials/${id}/frames`);
  } catch (e) { return; }
  const strip = document.getElementById("filmstrip");
  for (const f of frames) {
    if (strip.querySelector(`img[data-n="${f.n}"]`)) continue;
    const img = document.createElement("img");
    img.loading = "lazy";
    img.dataset.n = f.n;
    img.alt = `frame ${f.n} (${f.purpose})`;
    img.title = `frame ${f.n} · ${f.purpose} · t = ${f.t.toFixed(1)} s`;
    img.src = frameUrl(f.n, "gray.png");
    img.addEventListener("click", () => { latestN = f.n; showFrame(f.n, bust); });
    strip.appendChild(img);
  }
  if (frames.length) {
    latestN = frames[frames.length - 1].n;
    showFrame(latestN, bust);
  }
}

// The shown frame goes into a label set (labelers): "Add to label set".
async function setupAddToSet() {
  const form = document.getElementById("add-to-set");
  if (!form) return;
  let sets;
  try { sets = await api("GET", "/api/label-sets"); } catch (e) { return; }
  const sel = document.getElementById("add-set");
  sel.innerHTML = sets.map((s) => `<option value="${s.id}">${esc(s.name)}</option>`).join("");
  form.hidden = !sets.length;
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    if (latestN === null) return;
    const state = document.getElementById("add-state");
    try {
      const img = await api("POST", `/api/label-sets/${sel.value}/images`, { trial_id: id, n: latestN });
      state.innerHTML = `frame ${latestN} added: <a href="/label/${sel.value}?image=${img.id}">label it</a>`;
    } catch (e) { state.textContent = e.message; }
  });
}

// ---------------------------------------------------------------- timeline and metrics
function renderTimeline() {
  const el = document.getElementById("timeline");
  if (!actions.size) return;
  const list = [...actions.values()].sort((a, b) => a.attempt - b.attempt || a.index - b.index);
  const total = Math.max(trial.clock_s, ...list.map((a) => a.start + (a.duration ?? 0)), 1);
  const attempts = new Set(list.map((a) => a.attempt)).size;
  const spans = [];
  el.innerHTML = list.map((a) => {
    const i = attempts > 1 ? `${a.attempt}.${a.index}` : a.index;
    const d = a.duration ?? Math.max(trial.clock_s - a.start, 0);
    spans.push([(100 * a.start) / total, Math.max((100 * d) / total, 0.5)]);
    const label = `#${i} ${a.primitive} · ${d.toFixed(1)} s` + (a.outcome ? ` · ${a.outcome}` : " · running");
    return `<div class="tl-row"><span class="tl-label">${esc(label)}</span><span class="tl-track">` +
      `<span class="tl-bar p-${esc(a.primitive)} ${a.outcome ? "o-" + esc(a.outcome) : "running"}" title="${esc(label)}"></span></span></div>`;
  }).join("");
  // positions through the CSSOM: the page CSP refuses style attributes in markup
  el.querySelectorAll(".tl-bar").forEach((bar, k) => {
    bar.style.left = `${spans[k][0]}%`;
    bar.style.width = `${spans[k][1]}%`;
  });
}

function renderMetrics(r) {
  const rows = [
    ["Reason", r.reason], ["Untangled", r.untangled ? "yes" : "no"], ["Untangled at the end", r.untangled_at_end ? "yes" : "no"],
    ["Terminated", r.terminated ? (r.termination_correct ? "yes, verified" : "yes, falsely (still knotted)") : "no"],
    ["Actions", r.actions], ["Knots at the start", r.knots_initial], ["Knots untangled", r.knots_untangled],
    ["Time to untangle", r.time_to_untangle_s == null ? "–" : `${r.time_to_untangle_s} s`],
    ["Time to terminate", r.time_to_terminate_s == null ? "–" : `${r.time_to_terminate_s} s`],
    ["Per-knot times", (r.time_to_untangle_knots_s || []).map((t) => `${t} s`).join(", ") || "–"],
    ["Trial time", `${r.duration_s} s`], ["Wall time", `${r.wall_s} s`],
  ];
  document.getElementById("metrics").innerHTML = rows.map(([k, v]) => `<dt>${esc(k)}</dt><dd>${esc(v)}</dd>`).join("");
}

function renderFailures() {
  const ul = document.getElementById("failures");
  if (!failures.length) { ul.innerHTML = `<li class="muted">none recorded</li>`; return; }
  ul.innerHTML = failures.map((f) => {
    const who = f.source === "auto" ? "automatic" : `by ${f.author || "?"}`;
    const verdict = f.verdict ? ` · ${f.verdict}s #${f.refers_to}` : "";
    return `<li data-mode="${esc(f.mode)}"><strong>${esc(f.mode)}</strong> <small>${esc(who)}${esc(verdict)}</small>` +
      (f.note ? ` — ${esc(f.note)}` : "") + `</li>`;
  }).join("");
}

// ---------------------------------------------------------------- 3-D view
let viewerMode = null;
// The view runs in a sandboxed iframe: an opaque origin in its own renderer process, so its WebGL work never
// stalls this page. It has no cookies; its paths carry a ticket for this user and trial.
async function updateViewer() {
  let v;
  try { v = await api("GET", `/api/trials/${id}/viewer`); } catch (e) { return; }
  const frame = document.getElementById("viewer"), note = document.getElementById("viewer-note");
  if (v.live && viewerMode !== "live") {
    const ws = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}${v.websocket_path}`;
    frame.src = `/viewer/?websocket=${encodeURIComponent(ws)}`;
    viewerMode = "live";
    note.textContent = "Live: point cloud, ground-truth cable, detections, grippers and the stop-condition crop.";
  } else if (!v.live && v.replay_path && viewerMode !== "replay") {
    frame.src = `/viewer/?playbackPath=${encodeURIComponent(location.origin + v.replay_path)}`;
    viewerMode = "replay";
    note.innerHTML = `Replay of the recording (<a href="${esc(v.recording)}">download .viser</a>).`;
  } else if (!v.live && !v.replay_path && !v.closing && FINISHED.includes(trial.status)) {
    if (viewerMode !== "none") frame.removeAttribute("src");
    viewerMode = "none";
    note.textContent = "This trial has no 3-D recording.";
  } else if (!v.live && !v.replay_path && viewerMode === null) {
    note.textContent = v.closing ? "Saving the 3-D recording…" : "The 3-D view starts with the trial.";
  }
}

// ---------------------------------------------------------------- the stream
window.sgtmDuplicates = 0; // events the server sent twice (a resume that overlapped): should stay 0
// A replayed backlog brings many events at once: fetch the frame list and redraw the overlay once per burst.
const pending = new Map();
function later(key, fn) {
  clearTimeout(pending.get(key));
  pending.set(key, setTimeout(() => { pending.delete(key); fn(); }, 250));
}

function handle(ev) {
  if (seen.has(ev.id)) { window.sgtmDuplicates += 1; return; }
  seen.add(ev.id);
  addEventRow(ev);
  const p = ev.payload;
  const key = `${ev.attempt}:${p.index}`;
  if (ev.type === "action_started") {
    actions.set(key, { attempt: ev.attempt, index: p.index, primitive: p.primitive, start: ev.t, duration: null,
                       outcome: null });
    trial.current_primitive = p.primitive;
    document.getElementById("current-primitive").textContent = `running ${p.primitive}`;
    renderTimeline();
  } else if (ev.type === "action_finished") {
    const a = actions.get(key) || { attempt: ev.attempt, index: p.index, primitive: p.primitive,
                                    start: ev.t - p.duration_s };
    a.duration = p.duration_s;
    a.outcome = p.outcome;
    actions.set(key, a);
    trial.current_primitive = null;
    document.getElementById("current-primitive").textContent = "";
    renderTimeline();
  } else if (ev.type === "captured") {
    later("frames", () => loadFrames(ev.id));
  } else if (ev.type === "perceived" || ev.type === "stop_checked") {
    later("overlay", () => { if (latestN !== null) showFrame(latestN, ev.id); });
  } else if (ev.type === "trial_finished") {
    renderMetrics(p.result);
  }
  trial.clock_s = ev.t;
  document.querySelector("[data-field=clock]").textContent = Number(ev.t).toFixed(1);
  if (["trial_started", "trial_finished", "service", "fault"].includes(ev.type)) refresh().then(updateViewer);
}

let stream = null;
let lastId = 0;
let retryMs = 1000;
function connect() {
  const state = document.getElementById("stream-state");
  // Resuming: the browser sends Last-Event-ID itself when it reconnects; a stream opened anew asks for ?after=.
  const es = new EventSource(`/api/trials/${id}/events` + (lastId ? `?after=${lastId}` : ""));
  stream = es;
  const onEvent = (m) => {
    const ev = JSON.parse(m.data);
    lastId = Math.max(lastId, ev.id);
    handle(ev);
  };
  EVENT_TYPES.forEach((t) => es.addEventListener(t, onEvent));
  es.onmessage = onEvent; // events sent without a name
  es.onopen = () => {
    state.textContent = "live";
    retryMs = 1000;
    if (window.sgtmOpenedAt === null) window.sgtmOpenedAt = Date.now();
  };
  es.onerror = async () => {
    state.textContent = "reconnecting…";
    // The browser retries by itself (sending Last-Event-ID) unless the server refused the stream outright.
    if (es.readyState !== EventSource.CLOSED || stream !== es) return;
    try {
      await api("GET", "/api/me");
    } catch (e) {
      if (e.status === 401) { location.href = "/login?next=" + encodeURIComponent(location.pathname); return; }
    }
    retryMs = Math.min(retryMs * 2, 30000);
    setTimeout(() => { if (stream === es) connect(); }, retryMs);
  };
  es.addEventListener("end", () => {
    es.close();
    stream = null;
    state.textContent = "complete";
    refresh().then(updateViewer);
    loadFrames(Date.now());
  });
}
// A dropped connection, on demand (the browser tests use it): the new stream resumes after the last event seen.
window.sgtmReconnect = () => { if (stream) { stream.close(); connect(); } };

document.addEventListener("DOMContentLoaded", () => {
  setStatus(trial);
  loadFrames(0);
  setupAddToSet();
  connect();
  updateViewer();
  // queued trials have no events yet, and the viewer appears when the trial starts: poll lightly until finished
  const poll = setInterval(() => {
    if (FINISHED.includes(trial.status) && (viewerMode === "replay" || viewerMode === "none")) {
      clearInterval(poll);
      return;
    }
    if (trial.status === "queued") refresh();
    updateViewer();
  }, 3000);
  const cancel = document.getElementById("cancel");
  if (cancel) cancel.addEventListener("click", async () => {
    if (!confirm("Cancel this trial? A running robot stops at its next safe point.")) return;
    cancel.disabled = true;
    try { setStatus(await api("POST", `/api/trials/${id}/cancel`)); } catch (e) { showError(null, e.message); }
    cancel.disabled = false;
  });
  const form = document.getElementById("failure-form");
  if (form) form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = form.querySelector(".error");
    showError(err, "");
    try {
      await api("POST", `/api/trials/${id}/failures`, { mode: form.mode.value, note: form.note.value });
      form.note.value = "";
      await refresh();
    } catch (e) { showError(err, e.message); }
  });
});
