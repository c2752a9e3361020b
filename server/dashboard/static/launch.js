// The launch page: one trial, or the paper's protocol as a batch. The API validates; its messages show here.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const form = document.getElementById("trial-form");
  const tier = document.getElementById("tier");
  const showTierFields = () => {
    const t = tier.value;
    form.querySelector(".tier-knots").hidden = t === "0";
    form.querySelector(".tier-1").hidden = t !== "1";
    form.querySelector(".tier-2").hidden = t !== "2";
  };
  tier.addEventListener("change", showTierFields);
  showTierFields();

  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = form.querySelector(".error");
    showError(err, "");
    const t = Number(tier.value);
    const body = { tier: t, policy: form.policy.value, perception: form.perception.value, backend: form.backend.value };
    if (form.seed.value !== "") body.seed = Number(form.seed.value);
    if (form.time_cap_s.value !== "") body.time_cap_s = Number(form.time_cap_s.value);
    if (t > 0) {
      if (form.knot.value) body.knot = form.knot.value;
      if (form.tightness.value) body.tightness = form.tightness.value;
    }
    if (t === 1 && form.position.value) body.position = form.position.value;
    if (t === 2 && form.separation.value) body.separation = form.separation.value;
    const button = form.querySelector("button[type=submit]");
    button.disabled = true;
    try {
      const trial = await api("POST", "/api/trials", body);
      location.href = `/trials/${trial.id}`;
    } catch (e) {
      showError(err, e.message);
      button.disabled = false;
    }
  });

  const batch = document.getElementById("batch-form");
  batch.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = batch.querySelector(".error");
    showError(err, "");
    const tiers = [...batch.querySelectorAll("input[name=tiers]:checked")].map((i) => Number(i.value));
    if (!tiers.length) { showError(err, "Choose at least one tier."); return; }
    const body = { tiers, per_tier: Number(batch.per_tier.value), seed: Number(batch.seed.value),
                   policy: batch.policy.value, perception: batch.perception.value };
    try {
      const b = await api("POST", "/api/batches", body);
      location.href = `/trials?batch=${b.id}`;
    } catch (e) {
      showError(err, e.message);
    }
  });
});
