// The Training pages: runs and models (launch a run, activate a model), and one run's live progress with its
// loss and validation curves, fed by the run's server-sent stream.
"use strict";

const HEADLINE = { endpoints: ["f1", "precision", "recall"], knots: ["ap50", "precision", "recall"], pullpoints: ["success"] };
const COLORS = ["#2563eb", "#dc2626", "#16a34a", "#9333ea"];

function boot() {
  return JSON.parse(document.getElementById("boot").textContent);
}

function fmt(v, digits = 3) {
  return v === null || v === undefined ? "–" : Number(v).toFixed(digits);
}

function metricText(role, m) {
  if (!m) return "–";
  return (HEADLINE[role] || []).filter((k) => m[k] !== null && m[k] !== undefined).map((k) => `${k} ${fmt(m[k])}`).join(", ") || "–";
}

// A line chart of series [{name, points: [[x, y], ...]}] into an SVG, with axes and a legend.
function lineChart(svg, series, xLabel) {
  const W = 480, H = 240, L = 48, R = 12, T = 12, B = 36;
  const pts = series.flatMap((s) => s.points);
  if (!pts.length) { svg.innerHTML = `<text x="${W / 2}" y="${H / 2}" text-anchor="middle" class="muted">no data yet</text>`; return; }
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(0, ...ys), y1 = Math.max(...ys);
  if (x1 === x0) x1 = x0 + 1;
  if (y1 === y0) y1 = y0 + 1;
  const sx = (x) => L + ((x - x0) / (x1 - x0)) * (W - L - R);
  const sy = (y) => H - B - ((y - y0) / (y1 - y0)) * (H - T - B);
  let out = `<line x1="${L}" y1="${H - B}" x2="${W - R}" y2="${H - B}" stroke="#999"/><line x1="${L}" y1="${T}" x2="${L}" y2="${H - B}" stroke="#999"/>`;
  for (const y of [y0, (y0 + y1) / 2, y1]) out += `<text x="${L - 4}" y="${sy(y) + 4}" text-anchor="end" font-size="11">${fmt(y, 2)}</text>`;
  for (const x of [x0, x1]) out += `<text x="${sx(x)}" y="${H - B + 14}" text-anchor="middle" font-size="11">${Math.round(x)}</text>`;
  out += `<text x="${(L + W - R) / 2}" y="${H - 4}" text-anchor="middle" font-size="11">${esc(xLabel)}</text>`;
  series.forEach((s, i) => {
    const c = COLORS[i % COLORS.length];
    if (s.points.length) {
      const d = s.points.map((p, j) => `${j ? "L" : "M"}${sx(p[0]).toFixed(1)},${sy(p[1]).toFixed(1)}`).join(" ");
      out += `<path d="${d}" fill="none" stroke="${c}" stroke-width="${s.width || 1.5}"/>`;
      if (s.points.length < 40) out += s.points.map((p) => `<circle cx="${sx(p[0]).toFixed(1)}" cy="${sy(p[1]).toFixed(1)}" r="2.5" fill="${c}"/>`).join("");
    }
    out += `<text x="${L + 8 + i * 110}" y="${T + 10}" font-size="11" fill="${c}">${esc(s.name)}</text>`;
  });
  svg.innerHTML = out;
}

// ------------------------------------------------------------------------------------------------ one run
function runPage(cfg) {
  const steps = []; // (step, loss) as they stream in
  let last = null, stream = null;
  window.sgtmTraining = { updates: 0, last: () => last };

  function render(run) {
    last = run;
    window.sgtmTraining.updates += 1;
    const p = run.progress || {};
    document.getElementById("status").textContent = run.status;
    const total = p.total_steps || 0;
    const bar = document.getElementById("progress");
    bar.max = total || 1;
    bar.value = p.step || 0;
    const parts = [`epoch ${p.epoch || 0}/${p.epochs || run.params.epochs}`, `step ${p.step || 0}${total ? "/" + total : ""}`];
    if (p.loss !== null && p.loss !== undefined) parts.push(`loss ${fmt(p.loss)}`);
    if (p.resumed_from_step) parts.push(`resumed at step ${p.resumed_from_step}`);
    document.getElementById("progress-text").textContent = parts.join(" · ");
    if (p.step && p.loss !== null && p.loss !== undefined && (!steps.length || steps[steps.length - 1][0] < p.step)) steps.push([p.step, p.loss]);
    const err = document.getElementById("run-error");
    showError(err, run.error ? `Stopped with an error: ${run.error}` : "");
    const hist = run.history || [];
    lineChart(document.getElementById("loss-chart"), [
      { name: "loss (live)", points: steps },
      { name: "epoch mean", points: hist.filter((h) => h.loss !== null).map((h) => [h.step, h.loss]), width: 2.5 },
    ], "step");
    const keys = HEADLINE[run.role] || [];
    lineChart(document.getElementById("val-chart"), keys.map((k) => ({
      name: k, points: hist.filter((h) => h.val && h.val[k] !== null && h.val[k] !== undefined).map((h) => [h.epoch, h.val[k]]),
    })), "epoch");
    document.getElementById("val-caption").textContent = `Validation per epoch: ${keys.join(", ")} (held-out images).`;
    document.querySelector("#epochs tbody").innerHTML = hist.map((h) =>
      `<tr><td>${h.epoch}</td><td>${h.step}</td><td>${fmt(h.loss)}</td><td>${esc(metricText(run.role, h.val))}</td><td>${fmt(h.seconds, 0)}</td></tr>`).join("");
    document.getElementById("provenance").textContent =
      `Label set ${run.label_set_id ?? "–"}, seed ${run.params.seed}, dataset ${run.dataset_hash ? run.dataset_hash.slice(0, 12) : "(hashed when training starts)"}.`;
    const active = run.status === "queued" || run.status === "running";
    document.getElementById("cancel").hidden = !(cfg.canOperate && active);
    document.getElementById("resume").hidden = !(cfg.canOperate && ["cancelled", "failed", "interrupted"].includes(run.status));
    const link = document.getElementById("model-link");
    if (run.model_id) { link.hidden = false; link.href = "/training#models"; link.textContent = `Model ${run.model_id} (see Models)`; }
  }

  function connect() {
    stream = new EventSource(`/api/training-runs/${cfg.run}`);
    stream.addEventListener("progress", (e) => render(JSON.parse(e.data)));
    stream.addEventListener("end", () => { stream.close(); api("GET", `/api/training-runs/${cfg.run}`).then(render).catch(() => {}); });
    stream.onerror = () => { if (stream.readyState === EventSource.CLOSED) setTimeout(connect, 2000); };
  }

  async function act(what) {
    try { render(await api("POST", `/api/training-runs/${cfg.run}/${what}`)); if (what === "resume") { stream.close(); connect(); } }
    catch (e) { showError(document.getElementById("run-error"), e.message); }
  }
  document.getElementById("cancel").addEventListener("click", () => act("cancel"));
  document.getElementById("resume").addEventListener("click", () => act("resume"));
  connect();
}

// ------------------------------------------------------------------------------------------ runs and models
function listPage(cfg) {
  let timer = null;

  async function refresh() {
    let runs, models;
    try { [runs, models] = await Promise.all([api("GET", "/api/training-runs"), api("GET", "/api/models")]); }
    catch (e) { showError(document.getElementById("models-error"), e.message); return; }
    const runBody = document.querySelector("#runs tbody");
    runBody.innerHTML = runs.length ? runs.map((r) => {
      const p = r.progress || {};
      const best = r.history && r.history.length ? metricText(r.role, r.history.reduce((a, h) => h.val ? h : a, null)?.val) : "–";
      return `<tr><td><a href="/training/${r.id}">${r.id}</a></td><td>${esc(r.role)}</td><td>${esc(r.arch)}</td><td>${r.label_set_id ?? "–"}</td>` +
        `<td><span class="badge">${esc(r.status)}</span></td><td>${p.step || 0}/${p.total_steps || "?"} steps</td><td>${esc(best)}</td>` +
        `<td>${r.model_id ? r.model_id : "–"}</td></tr>`;
    }).join("") : `<tr><td colspan="8" class="muted">No training runs yet.</td></tr>`;
    const modelBody = document.querySelector("#models tbody");
    modelBody.innerHTML = models.length ? models.map((m) =>
      `<tr><td>${m.id} ${esc(m.name)}</td><td>${esc(m.role)}</td><td>${esc(m.arch)}</td><td>${esc(m.source)}</td>` +
      `<td>${esc(metricText(m.role, m.metrics))}</td><td><code>${esc(m.sha256.slice(0, 12))}</code></td>` +
      `<td>${m.active ? "<strong>active</strong>" : (cfg.canOperate ? `<button type="button" data-activate="${m.id}">Activate</button>` : "")}</td></tr>`).join("")
      : `<tr><td colspan="7" class="muted">No models registered.</td></tr>`;
    clearTimeout(timer);
    if (runs.some((r) => r.status === "queued" || r.status === "running")) timer = setTimeout(refresh, 3000);
  }

  document.querySelector("#models").addEventListener("click", async (e) => {
    const id = e.target.dataset && e.target.dataset.activate;
    if (!id) return;
    try { await api("POST", `/api/models/${id}/activate`); showError(document.getElementById("models-error"), ""); }
    catch (err) { showError(document.getElementById("models-error"), err.message); }
    refresh();
  });

  const form = document.getElementById("new-run");
  if (form) {
    const role = form.elements.role, arch = form.elements.arch;
    const fillArch = () => {
      arch.innerHTML = cfg.archs[role.value].map((a) =>
        `<option value="${esc(a)}" ${a === cfg.defaults[role.value] ? "selected" : ""}>${esc(a)}${a === cfg.defaults[role.value] ? " (compact default)" : " (paper)"}</option>`).join("");
    };
    role.addEventListener("change", fillArch);
    fillArch();
    api("GET", "/api/label-sets").then((sets) => {
      form.elements.label_set_id.innerHTML = sets.map((s) => `<option value="${s.id}">${s.id}: ${esc(s.name)} (${s.images_total} images)</option>`).join("");
    }).catch((e) => showError(form.querySelector(".error"), e.message));
    form.addEventListener("submit", async (e) => {
      e.preventDefault();
      const body = {
        role: role.value, arch: arch.value, label_set_id: Number(form.elements.label_set_id.value),
        epochs: Number(form.elements.epochs.value), seed: Number(form.elements.seed.value),
      };
      if (form.elements.max_minutes.value) body.max_minutes = Number(form.elements.max_minutes.value);
      try { const run = await api("POST", "/api/training-runs", body); location.href = `/training/${run.id}`; }
      catch (err) { showError(form.querySelector(".error"), err.message); }
    });
  }
  refresh();
}

document.addEventListener("DOMContentLoaded", () => {
  const cfg = boot();
  if (cfg.run) runPage(cfg); else listPage(cfg);
});
