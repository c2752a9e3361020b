"""The role matrix over every API route: viewer < labeler < operator < admin; only login and health are public."""

from __future__ import annotations

import re

import pytest

from tests.helpers.api import ROLES, Api
from tests.helpers.db import ONLY_SQLITE

PUBLIC = {("POST", "/api/auth/login"), ("GET", "/api/health")}
# the least role each route admits
NEEDS = {
    ("POST", "/api/auth/logout"): "viewer",
    ("GET", "/api/me"): "viewer",
    ("POST", "/api/tokens"): "viewer",
    ("GET", "/api/tokens"): "viewer",
    ("DELETE", "/api/tokens/{token_id}"): "viewer",
    ("POST", "/api/users"): "admin",
    ("GET", "/api/users"): "admin",
    ("PATCH", "/api/users/{user_id}"): "admin",
    ("POST", "/api/trials"): "operator",
    ("GET", "/api/trials"): "viewer",
    ("GET", "/api/trials/{trial_id}"): "viewer",
    ("POST", "/api/trials/{trial_id}/cancel"): "operator",
    ("GET", "/api/trials/{trial_id}/events"): "viewer",
    ("GET", "/api/trials/{trial_id}/frames"): "viewer",
    ("GET", "/api/trials/{trial_id}/frames/{n}/{kind}"): "viewer",
    ("GET", "/api/trials/{trial_id}/failures"): "viewer",
    ("POST", "/api/trials/{trial_id}/failures"): "operator",
    ("DELETE", "/api/trials/{trial_id}/failures/{failure_id}"): "operator",
    ("GET", "/api/metrics"): "viewer",
    ("POST", "/api/batches"): "operator",
    ("GET", "/api/batches/{batch_id}"): "viewer",
    ("GET", "/api/trials/{trial_id}/viewer"): "viewer",
    ("GET", "/api/trials/{trial_id}/scene.viser"): "viewer",
    ("POST", "/api/label-sets"): "labeler",
    ("GET", "/api/label-sets"): "viewer",
    ("GET", "/api/label-sets/{set_id}"): "viewer",
    ("GET", "/api/label-sets/{set_id}/images"): "viewer",
    ("POST", "/api/label-sets/{set_id}/images"): "labeler",
    ("GET", "/api/label-sets/{set_id}/next"): "labeler",
    ("GET", "/api/label-sets/{set_id}/export"): "viewer",
    ("POST", "/api/label-sets/{set_id}/import"): "labeler",
    ("GET", "/api/images/{image_id}"): "viewer",
    ("GET", "/api/images/{image_id}/image.png"): "viewer",
    ("PUT", "/api/images/{image_id}/annotation"): "labeler",
    ("POST", "/api/images/{image_id}/review"): "operator",
    ("GET", "/api/models"): "viewer",
    ("GET", "/api/models/{model_id}"): "viewer",
    ("POST", "/api/models/{model_id}/activate"): "operator",
    ("POST", "/api/label-sets/{set_id}/suggest"): "labeler",
    ("POST", "/api/training-runs"): "operator",
    ("GET", "/api/training-runs"): "viewer",
    ("GET", "/api/training-runs/{run_id}"): "viewer",
    ("POST", "/api/training-runs/{run_id}/cancel"): "operator",
    ("POST", "/api/training-runs/{run_id}/resume"): "operator",
}
PARAMS = {
    "trial_id": "1",
    "n": "0",
    "kind": "gray.png",
    "failure_id": "999",
    "token_id": "999",
    "user_id": "999",
    "batch_id": "1",
    "set_id": "1",
    "image_id": "999",
    "model_id": "999",
    "run_id": "999",
}
BODIES = {
    ("POST", "/api/trials"): {"tier": 0, "seed": 1},
    ("POST", "/api/trials/{trial_id}/failures"): {"mode": "A"},
    ("POST", "/api/batches"): {"tiers": [0], "per_tier": 1},
    ("POST", "/api/tokens"): {"name": "x"},
    ("PATCH", "/api/users/{user_id}"): {},
    ("POST", "/api/label-sets/{set_id}/images"): {"trial_id": 1, "n": 0},
    ("POST", "/api/label-sets/{set_id}/import"): {"images": [], "annotations": []},
    ("PUT", "/api/images/{image_id}/annotation"): {"endpoints": []},
    ("POST", "/api/training-runs"): {"role": "knots", "label_set_id": 1},
}


def _routes(app) -> set[tuple[str, str]]:
    """Every API operation, from the OpenAPI document (the app includes its routers lazily)."""
    return {(m.upper(), path) for path, ops in app.openapi()["paths"].items() for m in ops}


@ONLY_SQLITE
def test_every_route_is_in_the_matrix(api: Api) -> None:
    assert _routes(api.app) == set(NEEDS) | PUBLIC


@pytest.mark.parametrize("role", [None, *ROLES])
async def test_role_matrix(api: Api, role: str | None) -> None:
    c, admin = api.client, api.auth("admin")
    assert (await c.post("/api/trials", json={"tier": 0, "seed": 0}, headers=admin)).status_code == 201
    assert (await c.post("/api/batches", json={"tiers": [0], "per_tier": 1}, headers=admin)).status_code == 201
    empty = {"name": "set", "source": {"kind": "empty"}}
    assert (await c.post("/api/label-sets", json=empty, headers=admin)).status_code == 201
    headers = api.auth(role) if role else {}
    for (method, path), needed in sorted(NEEDS.items()):
        url = re.sub(r"\{(\w+)\}", lambda m: PARAMS[m.group(1)], path)
        body = BODIES.get((method, path))
        if (method, path) == ("POST", "/api/users"):
            body = {"username": f"new-{role}", "password": "password123"}
        if (method, path) == ("POST", "/api/label-sets"):
            body = {"name": f"set-{role}", "source": {"kind": "empty"}}
        r = await c.request(method, url, json=body, headers=headers)
        where = f"{method} {path} as {role}"
        if role is None:
            assert r.status_code == 401, where
        elif ROLES.index(role) < ROLES.index(needed):
            assert r.status_code == 403, f"{where}: {r.status_code} {r.text}"
            assert needed in r.json()["detail"]
        else:
            assert r.status_code not in (401, 403), f"{where}: {r.status_code} {r.text}"
            assert r.status_code < 500, f"{where}: {r.status_code} {r.text}"
    for method, path in PUBLIC:
        r = await c.request(method, path, json={"username": "x", "password": "y"} if method == "POST" else None)
        assert r.status_code in (200, 401), f"{method} {path} is public"
