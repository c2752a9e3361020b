// The label sets page: every set with its progress (refreshed while one is generating) and the form that
// creates one from trial frames, from the simulator, or empty.
"use strict";

const setsBoot = JSON.parse(document.getElementById("boot").textContent);

function sourceText(src) {
  if (src.kind === "trials") return `trials ${src.trial_ids.join(", ")}${src.every > 1 ? `, every ${src.every}th frame` : ""}`;
  if (src.kind === "sim") return `simulator: ${src.n} frames, tiers ${src.tiers.join("/")}, seed ${src.seed}`;
  return "added by hand";
}

async function loadSets() {
  let sets;
  try { sets = await api("GET", "/api/label-sets"); } catch (e) { showError(null, e.message); return; }
  const body = document.querySelector("#sets tbody");
  if (!sets.length) {
    body.innerHTML = `<tr><td colspan="6" class="muted">No label sets yet.</td></tr>`;
    return;
  }
  body.innerHTML = sets.map((s) => {
    const status = s.status === "generating" && s.source.kind === "sim"
      ? `generating ${s.images_total} / ${s.source.n}` : s.status;
    return `<tr data-set-id="${s.id}">
      <td><a href="/label/${s.id}">${esc(s.name)}</a></td>
      <td>${esc(sourceText(s.source))}</td>
      <td><span class="badge ${s.status === "ready" ? "succeeded" : s.status === "generating" ? "running" : "failed"}">${esc(status)}</span>
        ${s.error ? `<div class="error">${esc(s.error)}</div>` : ""}</td>
      <td class="progress">${s.images_labelled} / ${s.images_total} labelled · ${s.images_reviewed} reviewed</td>
      <td>${esc(s.created_by || "")} <span class="muted">${new Date(s.created_at).toLocaleString()}</span></td>
      <td><a href="/api/label-sets/${s.id}/export?format=coco">COCO</a> ·
          <a href="/api/label-sets/${s.id}/export?format=labelstudio">Label Studio</a> ·
          <a href="/api/label-sets/${s.id}/export?format=coco&suggestions=true">COCO with suggestions</a></td></tr>`;
  }).join("");
  if (sets.some((s) => s.status === "generating")) setTimeout(loadSets, 3000);
}

function setupForm() {
  const form = document.getElementById("new-set");
  if (!form) return;
  const kind = () => form.querySelector("input[name=kind]:checked").value;
  form.querySelectorAll("input[name=kind]").forEach((r) => r.addEventListener("change", () => {
    form.querySelectorAll("[data-kind]").forEach((el) => { el.hidden = el.dataset.kind !== kind(); });
  }));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = form.querySelector(".error");
    showError(err, "");
    const k = kind();
    let source = { kind: k };
    if (k === "trials") {
      const ids = form.trial_ids.value.split(/[\s,]+/).filter(Boolean).map(Number);
      if (!ids.length || ids.some((x) => !Number.isInteger(x))) { showError(err, "Trial ids: give whole numbers, comma separated."); return; }
      source = { kind: k, trial_ids: ids, every: Number(form.every.value) };
    } else if (k === "sim") {
      const tiers = [...form.querySelectorAll("input[name=tiers]:checked")].map((c) => Number(c.value));
      source = { kind: k, n: Number(form.n.value), tiers, seed: Number(form.seed.value) };
    }
    try {
      const s = await api("POST", "/api/label-sets", { name: form.name.value, source });
      location.href = s.status === "generating" ? "/label" : `/label/${s.id}`;
    } catch (e) { showError(err, e.message); }
  });
}

document.addEventListener("DOMContentLoaded", () => { loadSets(); setupForm(); });
