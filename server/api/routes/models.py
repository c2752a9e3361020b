"""The model registry: the trained perception networks, their metrics, and which one is active per role."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request

from server.api.deps import IdPath, Operator, Viewer, services
from server.jobs import model_registry
from server.jobs.model_registry import RegistryError
from server.vision.learned.config import Role

router = APIRouter(tags=["models"])
ROLES = tuple(r.value for r in Role)


def _refused(e: RegistryError) -> HTTPException:
    return HTTPException(e.status, str(e))


@router.get("/models")
async def list_models(
    request: Request, p: Viewer, role: Annotated[str | None, Query(description=f"one of {', '.join(ROLES)}")] = None
) -> list[dict[str, Any]]:
    """Every registered model, newest first, with its metrics and whether it is its role's active one."""
    if role is not None and role not in ROLES:
        raise HTTPException(422, f"role must be one of {', '.join(ROLES)}")
    return [model_registry.describe(m) for m in await model_registry.list_models(services(request).sm, role)]


@router.get("/models/{model_id}")
async def get_model(model_id: IdPath, request: Request, p: Viewer) -> dict[str, Any]:
    try:
        return model_registry.describe(await model_registry.get(services(request).sm, model_id))
    except RegistryError as e:
        raise _refused(e) from None


@router.post("/models/{model_id}/activate")
async def activate_model(model_id: IdPath, request: Request, p: Operator) -> dict[str, Any]:
    """Make the model its role's active one (the learned backend of trials launched from now on uses it). Its
    file is checked against its sha256 first: a mismatch is a 409 and the previous model stays active."""
    svc = services(request)
    try:
        entry = await model_registry.activate(svc.sm, svc.settings.data_dir, model_id)
    except RegistryError as e:
        raise _refused(e) from None
    return model_registry.describe(entry)
