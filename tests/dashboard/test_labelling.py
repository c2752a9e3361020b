"""Labelling in a real browser against a real service: a labeller creates a simulated label set from the form,
places an endpoint, draws a knot box, sets its class, places its two pull points and saves; after a reload
everything is there and the export holds it. Another labeller accepts a suggestion and saves it; a viewer gets
the page without tools."""

from __future__ import annotations

import re

import httpx
import pytest
from playwright.sync_api import Page, expect

from server.testing.live_server import LiveServer, wait_for
from tests.helpers.browser import sign_in

pytestmark = pytest.mark.slow


def _user(admin: httpx.Client, name: str, role: str) -> str:
    password = f"{name}-password"
    r = admin.post("/api/users", json={"username": name, "password": password, "role": role})
    assert r.status_code in (201, 409), r.text
    return password


def _ready(admin: httpx.Client, set_id: int) -> dict:
    return wait_for(
        lambda: (s := admin.get(f"/api/label-sets/{set_id}").json())["status"] != "generating" and s,
        900,
        "the simulated label set to be generated",
    )


def _open(page: Page) -> int:
    wait_for(lambda: page.evaluate("window.sgtmLabelReady || 0") > 0, 60, "the image to load")
    return int(page.evaluate("window.sgtmLabelReady"))


def _click(page: Page, x: float, y: float) -> None:
    p = page.evaluate(f"window.sgtmLabel.clientOf({x}, {y})")
    page.mouse.click(p["x"], p["y"])


def _drag(page: Page, a: tuple[float, float], b: tuple[float, float]) -> None:
    pa = page.evaluate(f"window.sgtmLabel.clientOf({a[0]}, {a[1]})")
    pb = page.evaluate(f"window.sgtmLabel.clientOf({b[0]}, {b[1]})")
    page.mouse.move(pa["x"], pa["y"])
    page.mouse.down()
    page.mouse.move((pa["x"] + pb["x"]) / 2, (pa["y"] + pb["y"]) / 2)
    page.mouse.move(pb["x"], pb["y"])
    page.mouse.up()


def test_a_labeller_labels_an_image_and_it_is_all_there_after_a_reload(
    server: LiveServer, page: Page, admin: httpx.Client, shots
) -> None:
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    sign_in(page, server.url, "lena", _user(admin, "lena", "labeler"))
    page.get_by_role("navigation").get_by_role("link", name="Label").click()
    form = page.locator("#new-set")
    form.get_by_label("Name").fill("browser set")
    form.get_by_label("the simulator", exact=True).check()
    form.get_by_label("Frames", exact=True).fill("1")
    form.get_by_label("tier 0").uncheck()
    form.get_by_label("tier 2").uncheck()
    page.get_by_role("button", name="Create label set").click()
    row = page.locator("#sets tr", has_text="browser set")
    expect(row).to_contain_text("simulator: 1 frames, tiers 1")
    set_id = int(row.get_attribute("data-set-id"))
    _ready(admin, set_id)
    page.reload()
    expect(row).to_contain_text("0 / 1 labelled")
    row.get_by_role("link", name="browser set").click()
    image_id = _open(page)

    page.keyboard.press("e")
    _click(page, 100, 120)
    page.keyboard.press("b")
    _drag(page, (300, 300), (420, 390))
    page.get_by_label("Knot class").select_option("figure8")
    page.keyboard.press("p")
    _click(page, 320, 320)
    _click(page, 400, 370)
    page.screenshot(path=shots / "labelling.png", full_page=True)
    page.keyboard.press("s")
    expect(page.locator("#save-state")).to_contain_text("saved · version 2")

    page.reload()
    assert _open(page) == image_id
    items = page.locator("#items")
    expect(items).to_contain_text(re.compile(r"endpoint \((99|100|101), (119|120|121)\)"))  # to the screen pixel
    expect(items).to_contain_text("figure8 knot · pull points 1, 2")
    doc = admin.get(f"/api/images/{image_id}").json()["annotation"]
    (end,) = doc["endpoints"]
    (knot,) = doc["knots"]
    assert abs(end["x"] - 100) < 1.5 and abs(end["y"] - 120) < 1.5 and end["visible"] is True
    assert knot["class"] == "figure8" and all(
        abs(a - b) < 1 for a, b in zip(knot["box"], [300, 300, 420, 390], strict=True)
    )
    placed = [v for p in knot["pull_points"] for v in p]
    assert all(abs(a - b) < 1.5 for a, b in zip(placed, [320, 320, 400, 370], strict=True)), placed  # in order
    coco = admin.get(f"/api/label-sets/{set_id}/export?format=coco").json()
    names = {c["id"]: c["name"] for c in coco["categories"]}
    assert sorted(names[a["category_id"]] for a in coco["annotations"]) == ["endpoint", "figure8"]
    expect(page.get_by_role("navigation").get_by_role("link", name="Label")).to_have_attribute("aria-current", "page")
    assert not errors, errors


def test_a_suggestion_is_accepted_and_saved_and_a_viewer_only_looks(
    server: LiveServer, page: Page, admin: httpx.Client
) -> None:
    r = admin.post(
        "/api/label-sets", json={"name": "suggested", "source": {"kind": "sim", "n": 1, "tiers": [1], "seed": 3}}
    )
    assert r.status_code == 201, r.text
    set_id = r.json()["id"]
    assert _ready(admin, set_id)["images_total"] == 1
    sign_in(page, server.url, "sam", _user(admin, "sam", "labeler"))
    page.goto(f"{server.url}/label/{set_id}")
    image_id = _open(page)
    suggestion = admin.get(f"/api/images/{image_id}").json()["suggestion"]
    assert suggestion and suggestion["endpoints"]
    page.keyboard.press("a")
    expect(page.locator("#items")).to_contain_text("endpoint")
    page.keyboard.press("s")
    expect(page.locator("#save-state")).to_contain_text("saved")
    saved = admin.get(f"/api/images/{image_id}").json()
    assert saved["annotation"] == suggestion and saved["labelled_by"] == "sam"

    page.get_by_role("button", name="Sign out").click()
    page.wait_for_url(re.compile(r"/login"))
    sign_in(page, server.url, "vic", _user(admin, "vic", "viewer"))
    page.goto(f"{server.url}/label/{set_id}?image={image_id}")
    assert _open(page) == image_id
    expect(page.get_by_text("Read only")).to_be_visible()
    assert page.get_by_role("toolbar").count() == 0
    page.keyboard.press("s")  # no shortcut acts for a viewer
    page.wait_for_timeout(500)
    assert admin.get(f"/api/images/{image_id}").json()["version"] == saved["version"]


def test_undo_redo_delete_and_a_conflict_resolved_by_reloading(
    server: LiveServer, page: Page, admin: httpx.Client
) -> None:
    r = admin.post(
        "/api/label-sets", json={"name": "edits", "source": {"kind": "sim", "n": 1, "tiers": [0], "seed": 9}}
    )
    set_id = r.json()["id"]
    _ready(admin, set_id)
    sign_in(page, server.url, "ed", _user(admin, "ed", "labeler"))
    page.goto(f"{server.url}/label/{set_id}")
    image_id = _open(page)
    items = page.locator("#items li[data-kind]")
    page.keyboard.press("e")
    _click(page, 50, 50)
    _click(page, 150, 150)
    expect(items).to_have_count(2)
    page.keyboard.press("Control+z")
    expect(items).to_have_count(1)
    page.keyboard.press("Control+Shift+z")
    expect(items).to_have_count(2)
    _click(page, 50, 50)  # on the first end: selects it
    page.keyboard.press("Delete")
    expect(items).to_have_count(1)
    expect(items.first).to_contain_text(re.compile(r"\((149|150|151), (149|150|151)\)"))  # the second end stays
    page.keyboard.press("s")
    expect(page.locator("#save-state")).to_contain_text("saved · version 2")

    theirs = {"endpoints": [{"x": 300, "y": 300}, {"x": 310, "y": 310}, {"x": 320, "y": 320}]}
    assert admin.put(f"/api/images/{image_id}/annotation", json=theirs, headers={"If-Match": '"2"'}).status_code == 200
    _click(page, 400, 400)
    page.keyboard.press("s")
    conflict = page.get_by_role("alertdialog", name="Save conflict")
    expect(conflict).to_be_visible()
    expect(conflict).to_contain_text("version 3, saved by admin: 3 endpoints")
    conflict.get_by_role("button", name="Reload theirs").click()
    expect(conflict).to_be_hidden()
    expect(items).to_have_count(3)
    assert admin.get(f"/api/images/{image_id}").json()["annotation"]["endpoints"][0]["x"] == 300.0
