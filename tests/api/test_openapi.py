"""The OpenAPI document says what the API does (issue 19, finding 12): errors are ``{"detail": str}`` (plus
``errors`` on a 422), and each operation declares the statuses it can answer with."""

from __future__ import annotations

from tests.helpers.api import Api
from tests.helpers.db import ONLY_SQLITE

PUBLIC = {("post", "/api/auth/login"), ("get", "/api/health")}


@ONLY_SQLITE
async def test_every_operation_declares_its_errors_with_the_real_model(api: Api) -> None:
    doc = (await api.client.get("/api/openapi.json", headers=api.auth("viewer"))).json()
    schemas = doc["components"]["schemas"]
    assert "HTTPValidationError" not in schemas and schemas["ErrorOut"]["properties"]["detail"]["type"] == "string"
    assert "errors" in schemas["ValidationErrorOut"]["properties"]
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            codes = set(op["responses"])
            where = f"{method.upper()} {path}"
            if (method, path) not in PUBLIC:
                assert {"401", "403"} <= codes, where
            if "{" in path:
                assert "404" in codes, where
            if "requestBody" in op:
                assert {"413", "422"} <= codes, where
            if "422" in codes:
                ref = op["responses"]["422"]["content"]["application/json"]["schema"]["$ref"]
                assert ref.endswith("/ValidationErrorOut"), where
    assert "429" in doc["paths"]["/api/auth/login"]["post"]["responses"]
    assert "429" in doc["paths"]["/api/trials"]["post"]["responses"]


@ONLY_SQLITE
async def test_a_422_body_matches_the_declared_model(api: Api) -> None:
    r = await api.client.post("/api/trials", json={"tier": "x"}, headers=api.auth("operator"))
    body = r.json()
    assert r.status_code == 422 and isinstance(body["detail"], str)
    assert all(set(e) == {"loc", "msg", "type"} for e in body["errors"])
