"""Security headers on every response: no MIME sniffing, same-origin referrers, and for HTML pages a CSP that
runs only this service's own scripts (no inline script, nothing from elsewhere). A page that sets its own CSP
keeps it: the 3-D viewer's sandbox is stricter."""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

PAGE_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; frame-src 'self'; frame-ancestors 'self'; base-uri 'self'; form-action 'self'; "
    "object-src 'none'"
)
ALWAYS = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"same-origin")]  # no route sets them
CSP_HEADER = (b"content-security-policy", PAGE_CSP.encode())


class SecurityHeaders:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                html = has_csp = False
                for n, v in headers:
                    n = n.lower()
                    if n == b"content-type":
                        html = v.startswith(b"text/html")
                    elif n == b"content-security-policy":
                        has_csp = True
                headers += ALWAYS
                if html and not has_csp:
                    headers.append(CSP_HEADER)
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)
