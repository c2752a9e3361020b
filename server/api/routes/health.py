"""Health: the database, the job runner and the backend. Anyone may ask (load balancers do) and learns ok or
degraded; signed-in users also get the detail (worker id, queue, attached hardware)."""

from __future__ import annotations

import time
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy import func, select, text

from server.api.deps import optional_principal, services
from server.db.models import Job, JobStatus
from server.robot.lab_config import LabConfig, LabConfigError

router = APIRouter(tags=["health"])


def _attached(path: Path | None) -> dict[str, str] | None:
    """The YuMi and PhoXi the lab config names (None without one)."""
    if path is None:
        return None
    try:
        return LabConfig.load(path).summary()
    except LabConfigError as e:
        return {"error": str(e)}


@router.get("/health")
async def health(request: Request) -> JSONResponse:
    svc = services(request)
    out: dict = {"status": "ok"}
    try:
        t0 = time.perf_counter()
        async with svc.sm() as s:
            await s.execute(text("SELECT 1"))
            counts = dict(
                (
                    await s.execute(
                        select(Job.status, func.count())
                        .where(Job.status.in_((JobStatus.QUEUED, JobStatus.RUNNING)))
                        .group_by(Job.status)
                    )
                ).all()
            )
        out["database"] = {
            "ok": True,
            "dialect": svc.engine.dialect.name,
            "latency_ms": round((time.perf_counter() - t0) * 1000, 2),
        }
        out["queue"] = {"queued": counts.get(JobStatus.QUEUED, 0), "running": counts.get(JobStatus.RUNNING, 0)}
    except Exception as e:  # health must answer even when the database does not
        out["status"] = "degraded"
        out["database"] = {"ok": False, "error": type(e).__name__}
    r = svc.runner
    out["runner"] = {
        "enabled": r is not None,
        "running": bool(r and r.started),
        "active_jobs": len(r.running) if r else 0,
        "sim_workers": svc.settings.workers,
        "worker_id": r.worker_id if r else None,
    }
    if r is not None and not r.started:
        out["status"] = "degraded"
    out["backend"] = {
        "default": svc.settings.backend,
        "robot_attached": svc.settings.backend == "robot",
        "simulator": True,
        "robot": _attached(svc.settings.robot_config),
    }
    code = 200 if out["status"] == "ok" else 503
    if await optional_principal(request) is None:
        return JSONResponse({"status": out["status"]}, status_code=code)
    return JSONResponse(out, status_code=code)
