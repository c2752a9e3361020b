"""Trials, failure modes, batches and metrics through the API (runner off: trials stay queued; the end of a
trial is written by the same ingest the runner uses)."""

from __future__ import annotations

from tests.helpers.api import Api
from tests.helpers.trials import finish_trial, trial_result


async def test_launch_list_filter_and_cancel_queued(api: Api) -> None:
    c, op = api.client, api.auth("operator")
    a = (await c.post("/api/trials", json={"tier": 1, "seed": 4, "knot": "figure8"}, headers=op)).json()
    b = (await c.post("/api/trials", json={"tier": 2}, headers=op)).json()
    assert a["status"] == "queued" and a["knot"] == "figure8" and a["tightness"] in ("loose", "dense")
    assert a["position"] in ("side", "mid", "center")  # resolved from the seed and stored
    assert 0 <= b["seed"] < 2**31 and b["separation"] in ("near", "far")
    page = (await c.get("/api/trials?tier=1", headers=op)).json()
    assert page["total"] == 1 and page["items"][0]["id"] == a["id"]
    page = (await c.get("/api/trials?limit=1&offset=1", headers=op)).json()
    assert page["total"] == 2 and [t["id"] for t in page["items"]] == [a["id"]]  # newest first
    r = await c.post(f"/api/trials/{a['id']}/cancel", headers=op)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert (await c.post(f"/api/trials/{a['id']}/cancel", headers=op)).status_code == 409
    assert (await c.get("/api/trials?status=cancelled", headers=op)).json()["total"] == 1


async def test_failure_modes_auto_confirm_override_and_delete(api: Api) -> None:
    c, op, admin = api.client, api.auth("operator"), api.auth("admin")
    t = (await c.post("/api/trials", json={"tier": 1, "seed": 2}, headers=op)).json()
    await finish_trial(api, t["id"], trial_result(1, False, ["E"]))
    recs = (await c.get(f"/api/trials/{t['id']}/failures", headers=op)).json()
    assert [(r["mode"], r["source"]) for r in recs] == [("E", "auto")]
    auto = recs[0]["id"]
    assert (await c.get(f"/api/trials/{t['id']}", headers=op)).json()["failure_modes"] == ["E"]
    r = await c.post(
        f"/api/trials/{t['id']}/failures", json={"mode": "B", "refers_to": auto, "verdict": "confirm"}, headers=op
    )
    assert r.status_code == 422 and "override" in r.json()["detail"]
    r = await c.post(
        f"/api/trials/{t['id']}/failures",
        json={"mode": "C", "note": "twisted loop, not a bad grasp", "refers_to": auto, "verdict": "override"},
        headers=op,
    )
    assert r.status_code == 201 and r.json()["author"] == "operator"
    fid = r.json()["id"]
    assert (await c.get(f"/api/trials/{t['id']}", headers=op)).json()["failure_modes"] == ["C"]
    assert (await c.delete(f"/api/trials/{t['id']}/failures/{auto}", headers=op)).status_code == 409
    # another operator may not delete it; an admin may
    await c.post("/api/users", json={"username": "op2", "password": "op2-password", "role": "operator"}, headers=admin)
    c2, csrf = await api.session("op2", "op2-password")
    r = await c2.delete(f"/api/trials/{t['id']}/failures/{fid}", headers={"X-CSRF-Token": csrf})
    assert r.status_code == 403
    await c2.aclose()
    assert (await c.delete(f"/api/trials/{t['id']}/failures/{fid}", headers=admin)).status_code == 204
    assert (await c.get(f"/api/trials/{t['id']}", headers=op)).json()["failure_modes"] == ["E"]


async def test_batch_queues_the_protocol_and_reports_progress_and_tables(api: Api) -> None:
    c, op = api.client, api.auth("operator")
    r = await c.post(
        "/api/batches", json={"tiers": [0, 1], "per_tier": 6, "seed": 100, "perception": "oracle"}, headers=op
    )
    assert r.status_code == 201
    b = r.json()
    assert b["progress"]["total"] == 12 and b["progress"]["queued"] == 12 and b["progress"]["finished"] == 0
    trials = (await c.get(f"/api/trials?batch={b['id']}&limit=100", headers=op)).json()["items"]
    t1 = [t for t in trials if t["tier"] == 1]
    assert {(t["tightness"], t["position"]) for t in t1} == {
        (x, y) for x in ("loose", "dense") for y in ("side", "mid", "center")
    }
    assert {t["seed"] for t in trials} == set(range(100, 106))
    assert all(t["perception"] == "oracle" for t in trials)
    for t in trials[:3]:
        await finish_trial(api, t["id"], trial_result(t["tier"], True, []))
    b = (await c.get(f"/api/batches/{b['id']}", headers=op)).json()
    assert b["progress"]["succeeded"] == 3 and b["progress"]["finished"] == 3
    assert "paper" in b["tables"]


async def test_metrics_aggregate_finished_trials_with_wilson_intervals(api: Api) -> None:
    c, op = api.client, api.auth("operator")
    ids = [
        (await c.post("/api/trials", json={"tier": 1, "seed": s, "tightness": "loose"}, headers=op)).json()["id"]
        for s in range(4)
    ]
    for i, tid in enumerate(ids):
        await finish_trial(api, tid, trial_result(1, i < 3, [] if i < 3 else ["A"]))
    m = (await c.get("/api/metrics?tier=1&perception=classical", headers=op)).json()
    assert m["trials"] == 4
    col = m["tables"]["tier1_loose"]
    assert col["untangled"]["k"] == 3 and col["untangled"]["n"] == 4
    lo, hi = col["untangled"]["wilson95"]
    assert 0.29 < lo < 0.31 and 0.95 < hi < 0.96  # Wilson 3/4
    assert col["failures"]["A"] == 1 and col["mean_actions"] == 4.0
    assert (await c.get("/api/metrics?perception=oracle", headers=op)).json()["trials"] == 0
