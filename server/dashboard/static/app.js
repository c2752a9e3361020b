// Shared by every page: API calls with the CSRF header, readable API errors, sign-in and sign-out.
"use strict";

function csrfToken() {
  const m = document.cookie.match(/(?:^|;\s*)sgtm_csrf=([^;]+)/);
  return m ? decodeURIComponent(m[1]) : "";
}

// The API's error as one sentence: FastAPI sends {detail: "..."} or {detail: [{loc, msg}, ...]}.
function errorText(status, body) {
  let d = body && body.detail;
  if (Array.isArray(d)) {
    d = d.map((e) => (e.loc ? e.loc.filter((p) => p !== "body").join(".") + ": " : "") + e.msg).join("; ");
  }
  if (!d) d = { 401: "Your session has ended: sign in again.", 403: "You are not allowed to do this.",
                404: "Not found.", 413: "That is too large.", 429: "Too many attempts: wait a moment.",
                503: "The service is busy or its database is unavailable: try again." }[status] || `Request failed (${status}).`;
  return d;
}

async function api(method, url, body) {
  const opts = { method, headers: { Accept: "application/json" }, credentials: "same-origin" };
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  if (method !== "GET") opts.headers["X-CSRF-Token"] = csrfToken();
  let r;
  try {
    r = await fetch(url, opts);
  } catch (e) {
    throw new Error("The service cannot be reached. Check that it is running.");
  }
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (e) { data = null; }
  if (!r.ok) {
    const err = new Error(errorText(r.status, data));
    err.status = r.status;
    throw err;
  }
  return data;
}

function showError(el, message) {
  if (!el) el = document.getElementById("flash");
  el.textContent = message;
  el.hidden = !message;
}

function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c]));
}

document.addEventListener("DOMContentLoaded", () => {
  const out = document.getElementById("sign-out");
  if (out) out.addEventListener("click", async () => {
    try { await api("POST", "/api/auth/logout"); } catch (e) { /* already signed out */ }
    location.href = "/login";
  });
  const login = document.getElementById("login-form");
  if (login) login.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = document.getElementById("login-error");
    showError(err, "");
    try {
      await api("POST", "/api/auth/login", { username: login.username.value, password: login.password.value });
      location.href = login.dataset.next || "/trials";
    } catch (e) {
      showError(err, e.status === 401 ? "Wrong username or password." : e.message);
    }
  });
  // htmx requests (the live trials table) carry the CSRF header too, and show their errors.
  document.body.addEventListener("htmx:configRequest", (e) => { e.detail.headers["X-CSRF-Token"] = csrfToken(); });
  document.body.addEventListener("htmx:responseError", (e) => {
    if (e.detail.xhr.status === 401) {  // the session ended: to the login, coming back here after it
      location.href = "/login?next=" + encodeURIComponent(location.pathname + location.search);
      return;
    }
    showError(null, `Could not refresh (${e.detail.xhr.status}).`);
  });
  document.body.addEventListener("htmx:afterSwap", () => showError(null, ""));
});

// Polling parts (hx-trigger "every …" with data-poll-visible-only) skip their request while the tab is hidden.
document.addEventListener("htmx:confirm", (e) => {
  if (document.visibilityState !== "visible" && e.target.closest && e.target.closest("[data-poll-visible-only]")) {
    e.preventDefault();
  }
});
