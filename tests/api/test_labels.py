"""Labelling through the API on both databases: label sets from a finished trial's stored frames, the document
saved under If-Match (412 when stale, 428 without), every invalid document refused naming its field with nothing
stored, leases, review rights, and COCO / Label Studio export then import giving back the same documents."""

from __future__ import annotations

import asyncio
import json

import pytest
from sqlalchemy import select, update

from server.db.base import utcnow
from server.db.models import Image, SuggestionSource
from server.sim import png
from server.sim.render import Renderer
from server.sim.world import World
from tests.helpers.api import Api
from tests.helpers.trials import finish_trial, trial_result

W, H = 1032, 772
KNOT = {"box": [100, 100, 200, 180], "class": "figure8", "pull_points": [[120, 110], [190, 170]]}
DOC = {
    "endpoints": [{"x": 10.5, "y": 20.25, "visible": True}, {"x": 500, "y": 300, "visible": False}],
    "knots": [KNOT, {"box": [600, 400, 700, 500], "class": "other"}],
    "no_cable_visible": False,
    "unusable": True,
}
STORED = {  # DOC as stored: every field present, coordinates as floats
    **DOC,
    "endpoints": [{"x": 10.5, "y": 20.25, "visible": True}, {"x": 500.0, "y": 300.0, "visible": False}],
    "knots": [
        {"box": [100.0, 100.0, 200.0, 180.0], "class": "figure8", "pull_points": [[120.0, 110.0], [190.0, 170.0]]},
        {"box": [600.0, 400.0, 700.0, 500.0], "class": "other", "pull_points": None},
    ],
}


@pytest.fixture(scope="module")
def frame_png() -> bytes:
    """A real rendered camera frame of the simulated cable."""
    return png.encode_gray(Renderer().render_world(World()).gray)


async def _trial_with_frames(api: Api, frame_png: bytes, n: int) -> int:
    """A finished trial whose ``n`` captures are stored as the runner stores them (files and frame rows)."""
    from server.jobs.ingest import TrialIngest

    tid = (await api.client.post("/api/trials", json={"tier": 0, "seed": 3}, headers=api.auth("operator"))).json()["id"]
    await finish_trial(api, tid, trial_result(0, True, []))
    svc = api.app.state.services
    ing = TrialIngest(svc.sm, svc.bus, svc.settings.data_dir, tid, 1)
    for k in range(n):
        path = ing.dir / "frames" / f"{k:05d}_gray.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(frame_png)
        await ing.event({"type": "captured", "seq": 10 + k, "t": float(k), "frame_id": k, "purpose": "perceive"})
    return tid


async def _set_from(api: Api, tid: int, every: int = 1, name: str = "frames") -> dict:
    r = await api.client.post(
        "/api/label-sets",
        json={"name": name, "source": {"kind": "trials", "trial_ids": [tid], "every": every}},
        headers=api.auth("labeler"),
    )
    assert r.status_code == 201, r.text
    return r.json()


async def test_a_set_from_a_trial_is_labelled_saved_and_reviewed(api: Api, frame_png: bytes) -> None:
    c, lab, op = api.client, api.auth("labeler"), api.auth("operator")
    tid = await _trial_with_frames(api, frame_png, 5)
    ls = await _set_from(api, tid, every=2)
    assert (ls["status"], ls["images_total"], ls["images_labelled"], ls["created_by"]) == ("ready", 3, 0, "labeler")
    page = (await c.get(f"/api/label-sets/{ls['id']}/images", headers=lab)).json()
    assert page["total"] == 3 and {i["status"] for i in page["items"]} == {"unlabelled"}
    assert (page["items"][0]["width"], page["items"][0]["height"]) == (W, H)

    r = await c.get(f"/api/label-sets/{ls['id']}/next", headers=lab)
    img = r.json()
    assert r.status_code == 200 and r.headers["etag"] == f'"{img["version"]}"' and img["leased_by"] == "labeler"
    assert img["frame_n"] == 0 and img["annotation"] is None
    png_r = await c.get(img["image_url"], headers=lab)
    assert png_r.headers["content-type"] == "image/png" and png_r.content == frame_png

    url = f"/api/images/{img['id']}/annotation"
    assert (await c.put(url, json=DOC, headers=lab)).status_code == 428
    saved = await c.put(url, json=DOC, headers={**lab, "If-Match": r.headers["etag"]})
    assert saved.status_code == 200, saved.text
    body = saved.json()
    assert body["version"] == img["version"] + 1 and body["status"] == "labelled" and body["labelled_by"] == "labeler"
    assert body["annotation"] == STORED
    assert body["leased_by"] is None  # saving hands the image back

    stale = await c.put(url, json={"endpoints": []}, headers={**op, "If-Match": r.headers["etag"]})
    assert stale.status_code == 412 and stale.json()["current"]["annotation"] == body["annotation"]
    assert (await c.get(f"/api/images/{img['id']}", headers=op)).json()["version"] == body["version"]

    assert (await c.post(f"/api/images/{img['id']}/review", headers=lab)).status_code == 403
    rev = await c.post(f"/api/images/{img['id']}/review", headers=op)
    assert rev.status_code == 200 and rev.json()["status"] == "reviewed" and rev.json()["reviewed_by"] == "operator"
    unlabelled = (await c.get(f"/api/label-sets/{ls['id']}/images?status=unlabelled", headers=lab)).json()
    assert unlabelled["total"] == 2
    after = (await c.get(f"/api/label-sets/{ls['id']}", headers=api.auth("viewer"))).json()
    assert (after["images_total"], after["images_labelled"], after["images_reviewed"]) == (3, 1, 1)
    assert (await c.put(url, json=DOC, headers={**api.auth("viewer"), "If-Match": '"1"'})).status_code == 403


BAD = [
    ({"knots": [{**KNOT, "box": [100, 100, 2000, 180]}]}, "knots.0.box", "outside"),
    ({"knots": [{**KNOT, "box": [200, 100, 100, 180]}]}, "knots.0.box", "x1 must exceed x0"),
    ({"knots": [{**KNOT, "pull_points": [[10, 10], [190, 170]]}]}, "knots.0.pull_points", "outside its box"),
    ({"knots": [{**KNOT, "pull_points": [[120, 110]]}]}, "knots.0.pull_points", ""),
    ({"knots": [{**KNOT, "class": "granny"}]}, "knots.0.class", "overhand"),
    ({"endpoints": [{"x": float("nan"), "y": 3}]}, "endpoints.0.x", "finite"),
    ({"endpoints": [{"x": 1e9, "y": 3}]}, "endpoints.0", "outside"),
    ({"endpoints": [{"x": 1, "y": 3, "z": 0}]}, "endpoints.0.z", "not permitted"),
    ({"knots": "none"}, "knots", "list"),
    ({"unusable": "maybe"}, "unusable", "boolean"),
]


@pytest.mark.parametrize(("doc", "field", "words"), BAD, ids=[b[1] + ":" + (b[2] or "shape") for b in BAD])
async def test_an_invalid_document_is_refused_naming_its_field(
    api: Api, frame_png: bytes, doc: dict, field: str, words: str
) -> None:
    c, lab = api.client, api.auth("labeler")
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 1))
    img = (await c.get(f"/api/label-sets/{ls['id']}/next", headers=lab)).json()
    raw = json.dumps(doc, allow_nan=True)  # NaN as JavaScript would send it
    r = await c.put(
        f"/api/images/{img['id']}/annotation",
        content=raw,
        headers={**lab, "If-Match": f'"{img["version"]}"', "Content-Type": "application/json"},
    )
    assert r.status_code == 422, r.text
    assert field in r.json()["detail"] and words in r.json()["detail"], r.json()["detail"]
    now = (await c.get(f"/api/images/{img['id']}", headers=lab)).json()
    assert now["annotation"] is None and now["version"] == img["version"]  # nothing stored


async def test_a_leased_image_goes_to_nobody_else(api: Api, frame_png: bytes) -> None:
    c, lab, op = api.client, api.auth("labeler"), api.auth("operator")
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 2))
    mine = (await c.get(f"/api/label-sets/{ls['id']}/next", headers=lab)).json()
    again = (await c.get(f"/api/label-sets/{ls['id']}/next", headers=lab)).json()
    assert again["id"] == mine["id"]  # a reload resumes the image already held
    theirs = (await c.get(f"/api/label-sets/{ls['id']}/next", headers=op)).json()
    assert theirs["id"] != mine["id"]
    assert (await c.get(f"/api/label-sets/{ls['id']}/next", headers=api.auth("admin"))).status_code == 404
    put = await c.put(f"/api/images/{mine['id']}/annotation", json=DOC, headers={**op, "If-Match": '"1"'})
    assert put.status_code == 409 and "leased to labeler" in put.json()["detail"]
    async with api.app.state.services.sm() as s:  # the lease runs out
        await s.execute(update(Image).where(Image.id == mine["id"]).values(lease_until=utcnow()))
        await s.commit()
    put = await c.put(f"/api/images/{mine['id']}/annotation", json=DOC, headers={**op, "If-Match": '"1"'})
    assert put.status_code == 200, put.text


async def test_sources_are_checked(api: Api, frame_png: bytes) -> None:
    c, lab = api.client, api.auth("labeler")
    cases = [
        ({"name": "a", "source": {"kind": "trials", "trial_ids": [999]}}, "source.trial_ids: no trial 999"),
        ({"name": "a", "source": {"kind": "sim", "n": 0}}, "source.sim.n"),
        ({"name": "a", "source": {"kind": "sim", "n": 2, "tiers": [3]}}, "source.sim.tiers.0"),
        ({"name": "a", "source": {"kind": "disk"}}, "source"),
        ({"name": "", "source": {"kind": "empty"}}, "name"),
    ]
    for body, words in cases:
        r = await c.post("/api/label-sets", json=body, headers=lab)
        assert r.status_code == 422 and words in r.json()["detail"], (body, r.text)
    tid = (await c.post("/api/trials", json={"tier": 0, "seed": 1}, headers=api.auth("operator"))).json()["id"]
    r = await c.post(
        "/api/label-sets", json={"name": "a", "source": {"kind": "trials", "trial_ids": [tid]}}, headers=lab
    )
    assert r.status_code == 422 and "no stored frames" in r.json()["detail"]
    empty = await c.post("/api/label-sets", json={"name": "a", "source": {"kind": "empty"}}, headers=lab)
    assert empty.status_code == 201 and empty.json()["images_total"] == 0
    assert (
        await c.post("/api/label-sets", json={"name": "a", "source": {"kind": "empty"}}, headers=lab)
    ).status_code == 409
    assert (await c.get("/api/label-sets", headers=api.auth("viewer"))).json()[0]["name"] == "a"
    assert (
        await c.post("/api/label-sets", json={"name": "b", "source": {"kind": "empty"}}, headers=api.auth("viewer"))
    ).status_code == 403
    # the trial page's "Add to label set"
    ftid = await _trial_with_frames(api, frame_png, 1)
    added = await c.post(f"/api/label-sets/{empty.json()['id']}/images", json={"trial_id": ftid, "n": 0}, headers=lab)
    assert added.status_code == 201 and added.json()["trial_id"] == ftid
    dup = await c.post(f"/api/label-sets/{empty.json()['id']}/images", json={"trial_id": ftid, "n": 0}, headers=lab)
    assert dup.status_code == 409
    missing = await c.post(f"/api/label-sets/{empty.json()['id']}/images", json={"trial_id": ftid, "n": 7}, headers=lab)
    assert missing.status_code == 404


@pytest.mark.parametrize("fmt", ["coco", "labelstudio"])
async def test_export_then_import_gives_back_the_same_documents(api: Api, frame_png: bytes, fmt: str) -> None:
    c, lab = api.client, api.auth("labeler")
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 3))
    sm = api.app.state.services.sm
    async with sm() as s:
        ids = list((await s.scalars(select(Image.id).where(Image.label_set_id == ls["id"]).order_by(Image.id))).all())
    first = (await c.get(f"/api/label-sets/{ls['id']}/next", headers=lab)).json()
    assert first["id"] == ids[0]
    saved = await c.put(f"/api/images/{ids[0]}/annotation", json=DOC, headers={**lab, "If-Match": '"1"'})
    assert saved.status_code == 200
    suggestion = {
        "endpoints": [{"x": 33.33, "y": 44.44, "visible": True}],
        "knots": [KNOT],
        "no_cable_visible": False,
        "unusable": False,
    }
    async with sm() as s:  # a simulated frame's ground truth, as the generation job stores it
        await s.execute(
            update(Image)
            .where(Image.id == ids[1])
            .values(suggestion=suggestion, suggestion_source=SuggestionSource.SIM)
        )
        await s.commit()
    before = [(await c.get(f"/api/images/{i}", headers=lab)).json() for i in ids]

    plain = (await c.get(f"/api/label-sets/{ls['id']}/export?format={fmt}", headers=api.auth("viewer"))).json()
    full = await c.get(f"/api/label-sets/{ls['id']}/export?format={fmt}&suggestions=true", headers=api.auth("viewer"))
    assert full.status_code == 200 and "attachment" in full.headers["content-disposition"]
    data = full.json()
    if fmt == "coco":
        assert {a["image_id"] for a in plain["annotations"]} == {ids[0]}
        sources = {im["id"]: im["sgtm"]["label_source"] for im in data["images"]}
        assert sources == {ids[0]: "annotation", ids[1]: "suggestion", ids[2]: None}
        names = {c["id"]: c["name"] for c in data["categories"]}
        knots = [a for a in data["annotations"] if names[a["category_id"]] == "figure8"]
        assert knots[0]["bbox"] == [100.0, 100.0, 100.0, 80.0] and knots[0]["keypoints"] == [
            120.0,
            110.0,
            2,
            190.0,
            170.0,
            2,
        ]
        ends = [
            a["keypoints"][2]
            for a in data["annotations"]
            if a["image_id"] == ids[0] and names[a["category_id"]] == "endpoint"
        ]
        assert ends == [2, 1]  # visible, labelled but hidden
    else:
        assert [len(t["annotations"]) for t in data] == [1, 0, 0] and [len(t["predictions"]) for t in data] == [0, 1, 0]

    async with sm() as s:  # lose every label, then import them back
        await s.execute(update(Image).where(Image.label_set_id == ls["id"]).values(annotation=None, suggestion=None))
        await s.commit()
    r = await c.post(f"/api/label-sets/{ls['id']}/import?format={fmt}", json=data, headers=lab)
    assert r.status_code == 200, r.text
    assert r.json() == {"images": 2, "annotations": 1, "suggestions": 1}
    after = [(await c.get(f"/api/images/{i}", headers=lab)).json() for i in ids]
    for b, a in zip(before, after, strict=True):
        assert (a["annotation"], a["suggestion"], a["status"]) == (b["annotation"], b["suggestion"], b["status"])


async def test_a_bad_import_stores_nothing(api: Api, frame_png: bytes) -> None:
    c, lab = api.client, api.auth("labeler")
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 2))
    coco = (await c.get(f"/api/label-sets/{ls['id']}/export", headers=lab)).json()
    ids = [im["id"] for im in coco["images"]]
    good = {
        "image_id": ids[0],
        "category_id": 2,
        "bbox": [10, 10, 50, 50],
        "keypoints": [0, 0, 0, 0, 0, 0],
        "num_keypoints": 0,
        "id": 1,
    }
    bad = {**good, "image_id": ids[1], "bbox": [10, 10, 5000, 50], "id": 2}
    r = await c.post(f"/api/label-sets/{ls['id']}/import", json={**coco, "annotations": [good, bad]}, headers=lab)
    assert r.status_code == 422 and "knots.0.box" in r.json()["detail"] and f"image {ids[1]}" in r.json()["detail"]
    for i in ids:
        assert (await c.get(f"/api/images/{i}", headers=lab)).json()["annotation"] is None
    for body, words in (
        ([1, 2], "object with an 'images' list"),
        ({**coco, "annotations": [{**good, "category_id": 99}]}, "unknown category"),
        ({"images": [{"id": 424242, "width": W, "height": H}], "annotations": []}, "not images of label set"),
    ):
        r = await c.post(f"/api/label-sets/{ls['id']}/import", json=body, headers=lab)
        assert r.status_code == 422 and words in r.json()["detail"], r.text
    r = await c.post(f"/api/label-sets/{ls['id']}/import?format=labelstudio", json={"x": 1}, headers=lab)
    assert r.status_code == 422 and "list of tasks" in r.json()["detail"]
    r = await c.get(f"/api/label-sets/{ls['id']}/export?format=yolo", headers=lab)
    assert r.status_code == 422 and "format" in r.json()["detail"]


async def test_two_saves_of_one_version_store_one(api: Api, frame_png: bytes) -> None:
    """However the two requests interleave, the version check and the write are one step: one wins, one gets 412."""
    c = api.client
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 1))
    img = (await c.get(f"/api/label-sets/{ls['id']}/images", headers=api.auth("viewer"))).json()["items"][0]
    url, match = f"/api/images/{img['id']}/annotation", {"If-Match": '"1"'}
    docs = [{"endpoints": [{"x": 1, "y": 1}]}, {"endpoints": [{"x": 2, "y": 2}]}]
    a, b = await asyncio.gather(
        c.put(url, json=docs[0], headers={**api.auth("labeler"), **match}),
        c.put(url, json=docs[1], headers={**api.auth("operator"), **match}),
    )
    assert sorted((a.status_code, b.status_code)) == [200, 412], (a.text, b.text)
    won = a if a.status_code == 200 else b
    now = (await c.get(f"/api/images/{img['id']}", headers=api.auth("viewer"))).json()
    assert now["version"] == 2 and now["annotation"] == won.json()["annotation"]


async def test_a_stale_write_under_the_orm_is_refused(api: Api, frame_png: bytes) -> None:
    """Two sessions that read the same version: the second commit fails instead of overwriting the first."""
    from sqlalchemy.orm.exc import StaleDataError

    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 1))
    sm = api.app.state.services.sm
    async with sm() as s1, sm() as s2:
        q = select(Image).where(Image.label_set_id == ls["id"])
        first, second = await s1.scalar(q), await s2.scalar(q)
        first.annotation, first.version = {"endpoints": []}, first.version + 1
        await s1.commit()
        second.annotation, second.version = {"knots": []}, second.version + 1
        with pytest.raises(StaleDataError):
            await s2.commit()


async def test_next_never_gives_two_labellers_one_image_and_can_pass_one_over(api: Api, frame_png: bytes) -> None:
    c = api.client
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 3))
    url = f"/api/label-sets/{ls['id']}/next"
    got = await asyncio.gather(*(c.get(url, headers=api.auth(r)) for r in ("labeler", "operator", "admin")))
    ids = [r.json()["id"] for r in got]
    assert all(r.status_code == 200 for r in got) and len(set(ids)) == 3, ids
    mine = ids[0]
    assert (await c.get(url, headers=api.auth("labeler"))).status_code == 200  # a reload resumes it
    passed = await c.get(f"{url}?skip={mine}", headers=api.auth("labeler"))
    assert passed.status_code == 404  # the other two are held; this one was handed back
    again = await c.get(url, headers=api.auth("labeler"))
    assert again.json()["id"] == mine


async def test_review_takes_the_version_seen_and_is_idempotent(api: Api, frame_png: bytes) -> None:
    c, op = api.client, api.auth("operator")
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 1))
    img = (await c.get(f"/api/label-sets/{ls['id']}/next", headers=api.auth("labeler"))).json()
    await c.put(f"/api/images/{img['id']}/annotation", json=DOC, headers={**api.auth("labeler"), "If-Match": '"1"'})
    stale = await c.post(f"/api/images/{img['id']}/review", headers={**op, "If-Match": '"1"'})
    assert stale.status_code == 412 and stale.json()["current"]["version"] == 2
    first = await c.post(f"/api/images/{img['id']}/review", headers={**op, "If-Match": '"2"'})
    second = await c.post(f"/api/images/{img['id']}/review", headers=op)
    assert first.json()["status"] == second.json()["status"] == "reviewed"
    assert first.json()["version"] == second.json()["version"] == 3


async def test_imports_leave_alone_what_they_do_not_label(api: Api, frame_png: bytes) -> None:
    c, lab = api.client, api.auth("labeler")
    ls = await _set_from(api, await _trial_with_frames(api, frame_png, 2), name="数据 set")
    export = await c.get(f"/api/label-sets/{ls['id']}/export", headers=lab)
    assert export.status_code == 200 and "filename*=UTF-8''" in export.headers["content-disposition"]
    ids = [im["id"] for im in export.json()["images"]]
    await c.put(f"/api/images/{ids[0]}/annotation", json=DOC, headers={**lab, "If-Match": '"1"'})
    foreign = {  # another tool's file: no sgtm marks, one image listed without labels, a v = 0 endpoint
        "images": [{"id": i, "width": W, "height": H, "file_name": f"{i}.png"} for i in ids],
        "categories": [{"id": 1, "name": "endpoint"}],
        "annotations": [{"id": 1, "image_id": ids[1], "category_id": 1, "keypoints": [5, 6, 2, 0, 0, 0]}],
    }
    foreign["annotations"].append({"id": 2, "image_id": ids[1], "category_id": 1, "keypoints": [0, 0, 0]})
    r = await c.post(f"/api/label-sets/{ls['id']}/import", json=foreign, headers=lab)
    assert r.status_code == 200 and r.json()["annotations"] == 1, r.text
    assert (await c.get(f"/api/images/{ids[0]}", headers=lab)).json()["annotation"] == STORED  # untouched
    second = (await c.get(f"/api/images/{ids[1]}", headers=lab)).json()["annotation"]
    assert second["endpoints"] == [{"x": 5.0, "y": 6.0, "visible": True}]
    bad = {**foreign, "annotations": [{"id": 1, "image_id": ids[1], "category_id": 1, "keypoints": ["5", 6, 2]}]}
    r = await c.post(f"/api/label-sets/{ls['id']}/import", json=bad, headers=lab)
    assert r.status_code == 422 and "keypoints: must be a number" in r.json()["detail"]


async def test_a_set_being_generated_takes_no_frames_by_hand(api: Api, frame_png: bytes) -> None:
    c, lab = api.client, api.auth("labeler")
    sim = await c.post("/api/label-sets", json={"name": "sim", "source": {"kind": "sim", "n": 2}}, headers=lab)
    assert sim.status_code == 201 and sim.json()["status"] == "generating"  # this app runs no jobs: it stays queued
    tid = await _trial_with_frames(api, frame_png, 1)
    r = await c.post(f"/api/label-sets/{sim.json()['id']}/images", json={"trial_id": tid, "n": 0}, headers=lab)
    assert r.status_code == 409 and "still being generated" in r.json()["detail"]


def test_coordinates_are_checked_as_stored() -> None:
    from pydantic import ValidationError

    from server.vision.annotation import validate_annotation

    with pytest.raises(ValidationError, match="x1 must exceed x0"):  # a box that rounds to nothing
        validate_annotation({"knots": [{"box": [10.001, 1, 10.004, 5], "class": "other"}]}, W, H)
    doc = {"knots": [{"box": [10, 1, 20.004, 5], "class": "other", "pull_points": [[20.003, 2], [11, 2]]}]}
    stored = validate_annotation(doc, W, H).to_doc()
    assert validate_annotation(stored, W, H).to_doc() == stored
