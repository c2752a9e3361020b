"""Browser steps the dashboard tests share."""

from __future__ import annotations

from server.testing.live_server import ADMIN_PASSWORD


def sign_in(page, url: str, username: str = "admin", password: str = ADMIN_PASSWORD) -> None:
    page.goto(f"{url}/login")
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url(f"{url}/trials")
