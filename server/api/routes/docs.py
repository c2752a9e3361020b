"""The OpenAPI document and its Swagger page: for signed-in users, or for anyone when ``SGTM_PUBLIC_DOCS`` is set
(``make run`` sets it, so a newcomer can read them). Swagger UI is vendored in the dashboard's static files, so
the page works offline and under the dashboard's CSP."""

from __future__ import annotations

from html import escape

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from server.api.deps import optional_principal, services

router = APIRouter(include_in_schema=False)
SWAGGER = "/static/vendor/swagger-ui"


async def _allowed(request: Request) -> bool:
    return services(request).settings.public_docs or await optional_principal(request) is not None


@router.get("/api/openapi.json")
async def openapi_document(request: Request) -> JSONResponse:
    if not await _allowed(request):
        raise HTTPException(401, "not authenticated: the API document needs a login or a token (or SGTM_PUBLIC_DOCS)")
    return JSONResponse(request.app.openapi())


@router.get("/api/docs")
async def swagger_page(request: Request) -> Response:
    if not await _allowed(request):
        return RedirectResponse("/login?next=/api/docs", status_code=303)
    title = escape(f"{request.app.title}: API")
    return HTMLResponse(
        f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<link rel="stylesheet" href="{SWAGGER}/swagger-ui.css"></head>
<body><div id="swagger-ui"></div>
<script src="{SWAGGER}/swagger-ui-bundle.js"></script>
<script src="/static/api-docs.js"></script></body></html>"""
    )
