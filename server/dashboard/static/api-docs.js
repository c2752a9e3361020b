// The Swagger page of /api/docs, from the swagger-ui files the package ships (the CSP forbids inline script).
"use strict";
window.addEventListener("load", () => {
  window.SwaggerUIBundle({ url: "/api/openapi.json", dom_id: "#swagger-ui", deepLinking: true });
});
