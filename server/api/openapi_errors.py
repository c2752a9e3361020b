"""The error responses of the OpenAPI document, as the API really sends them: ``{"detail": "…"}`` for every error,
plus ``errors`` (the fields, located) on a 422, and every status a route can answer with, so clients generated
from the document handle them."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from pydantic import BaseModel, Field

PUBLIC = {("post", "/api/auth/login"), ("get", "/api/health")}
THROTTLED = {("post", "/api/auth/login")}  # the login throttle; POSTs that queue jobs have the per-user cap too


class ErrorOut(BaseModel):
    detail: str = Field(description="what went wrong, in one sentence naming the field or the limit")


class FieldError(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class ValidationErrorOut(ErrorOut):
    errors: list[FieldError] = Field(
        default_factory=list, description="each invalid field, located (absent where a route names the field itself)"
    )


def _ref(name: str) -> dict[str, Any]:
    return {"content": {"application/json": {"schema": {"$ref": f"#/components/schemas/{name}"}}}}


def _statuses(method: str, path: str, op: dict[str, Any]) -> dict[str, str]:
    has_params = bool(op.get("parameters")) or "requestBody" in op
    out = {"503": "the database is unavailable"}
    if (method, path) == ("post", "/api/auth/login"):
        out["401"] = "wrong username or password, or the account is disabled"
    if (method, path) not in PUBLIC:
        out |= {"401": "not signed in, or the credential is expired or revoked", "403": "the role is too low"}
        if method != "get":
            out["403"] += ", or the CSRF header is missing"
    if "{" in path:
        out["404"] = "no such object"
    if has_params:
        out["422"] = "a parameter or field is invalid"
    if "requestBody" in op:
        out["413"] = "the body is too large"
    if method in ("post", "patch", "put", "delete"):
        out["409"] = "the request conflicts with the current state"
    if (method, path) in THROTTLED or method == "post":
        out["429"] = "too many attempts, or too many queued jobs"
    return out


def document_errors(app: FastAPI) -> None:
    """Make ``app.openapi()`` declare the real error model and statuses of every operation."""
    plain = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        doc = plain()
        schemas = doc.setdefault("components", {}).setdefault("schemas", {})
        for model in (ErrorOut, FieldError, ValidationErrorOut):
            schemas[model.__name__] = model.model_json_schema(ref_template="#/components/schemas/{model}")
        schemas.pop("HTTPValidationError", None)
        schemas.pop("ValidationError", None)
        for path, ops in doc.get("paths", {}).items():
            for method, op in ops.items():
                responses = op.setdefault("responses", {})
                for code, why in _statuses(method, path, op).items():
                    name = "ValidationErrorOut" if code == "422" else "ErrorOut"
                    responses[code] = {"description": why, **_ref(name)}
        app.openapi_schema = doc
        return doc

    app.openapi = openapi  # type: ignore[method-assign]
