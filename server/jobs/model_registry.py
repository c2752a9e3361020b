"""The model registry: trained networks stored under the data directory by sha256, one active per role. A file is
checked (format, and its bytes against the sha256 on record) before it is registered and again before it is
activated, so a corrupt file never becomes active and the previous model stays."""

from __future__ import annotations

import asyncio
import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession, async_sessionmaker

from server.db.base import utcnow
from server.db.models import ModelEntry, ModelSource
from server.vision.learned.config import Role
from server.vision.learned.shipped import SHIPPED_DIR, ModelRef, manifest

if TYPE_CHECKING:
    from server.vision.learned.model_file import ModelFile

MODELS_DIR = "models"


class RegistryError(ValueError):
    """A registry request that cannot be done: the message says why (the API answers 404 or 409 with it)."""

    def __init__(self, message: str, status: int = 409) -> None:
        super().__init__(message)
        self.status = status


def _load(path: Path, sha256: str | None) -> ModelFile:
    """Read a model file, checked by its sha256 (torch reads it: imported here, so the service starts without
    importing torch until a model is used)."""
    from server.vision.learned.model_file import ModelFile

    return ModelFile.load(path, sha256)


def _unusable(path: Path, sha256: str | None) -> str | None:
    """Why the model file cannot be used, or None (in a worker thread: the first read imports torch)."""
    from server.vision.learned.model_file import ModelFileError

    try:
        _load(path, sha256)
    except ModelFileError as e:
        return str(e)
    return None


def _copy_in(src: Path, dest: Path, sha: str) -> None:
    from server.vision.learned.model_file import sha256_of

    if dest.exists() and sha256_of(dest) == sha:
        return
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.copyfile(src, tmp)
    tmp.replace(dest)


def model_path(data_dir: Path, entry: ModelEntry) -> Path:
    return Path(data_dir) / entry.path


def ref_of(data_dir: Path, entry: ModelEntry) -> ModelRef:
    return ModelRef(Role(entry.role), model_path(data_dir, entry), entry.sha256, f"model:{entry.id}")


def describe(entry: ModelEntry) -> dict[str, Any]:
    """The registry row as the API and ``sgtm models list`` show it."""
    return {
        "id": entry.id,
        "role": entry.role,
        "arch": entry.arch,
        "name": entry.name,
        "sha256": entry.sha256,
        "size_bytes": entry.size_bytes,
        "source": entry.source.value,
        "training_run_id": entry.training_run_id,
        "dataset_hash": entry.dataset_hash,
        "code": entry.code,
        "metrics": entry.metrics,
        "meta": entry.meta,
        "active": entry.active,
        "activated_at": entry.activated_at.isoformat() if entry.activated_at else None,
        "created_at": entry.created_at.isoformat() if entry.created_at else None,
    }


async def register(
    sm: async_sessionmaker,
    data_dir: Path,
    src: Path,
    source: ModelSource,
    *,
    name: str | None = None,
    training_run_id: int | None = None,
    created_by: int | None = None,
    sha256: str | None = None,
) -> ModelEntry:
    """Copy a model file into the registry and record it; a file already registered (same sha256) is a 409."""
    src = Path(src)
    # refuses a foreign, truncated or mismatching file by name; off the event loop (torch reads it)
    model = await asyncio.to_thread(_load, src, sha256)
    from server.vision.learned.model_file import sha256_of  # loaded by now, in the thread

    sha = sha256 if sha256 is not None else await asyncio.to_thread(sha256_of, src)
    rel = Path(MODELS_DIR) / f"{model.net.role.value}-{model.net.arch.value}-{sha[:12]}.pt"
    dest = Path(data_dir) / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    await asyncio.to_thread(_copy_in, src, dest, sha)
    meta = dict(model.meta)
    entry = ModelEntry(
        role=model.net.role.value,
        arch=model.net.arch.value,
        name=(name or f"{model.net.role.value} {model.net.arch.value} {sha[:8]}")[:100],
        path=str(rel),
        sha256=sha,
        size_bytes=dest.stat().st_size,
        source=source,
        training_run_id=training_run_id,
        dataset_hash=meta.get("dataset_hash"),
        code=(meta.get("code") or None) and str(meta["code"])[:48],
        metrics=meta.get("metrics") or {},
        meta={k: v for k, v in meta.items() if k not in ("metrics",)},
        active=False,
        created_by=created_by,
    )
    async with sm() as s:
        s.add(entry)
        try:
            await s.commit()
        except IntegrityError:
            await s.rollback()
            other = await s.scalar(select(ModelEntry.id).where(ModelEntry.sha256 == sha))
            raise RegistryError(f"this file is already registered as model {other}") from None
    return entry


async def _get(s: AsyncSession, model_id: int) -> ModelEntry:
    entry = await s.get(ModelEntry, model_id)
    if entry is None:
        raise RegistryError(f"model {model_id} does not exist", status=404)
    return entry


async def activate(sm: async_sessionmaker, data_dir: Path, model_id: int) -> ModelEntry:
    """Make ``model_id`` its role's active model, after checking its file against its sha256; on a mismatch
    nothing changes and the error names it."""
    async with sm() as s:
        entry = await _get(s, model_id)
        problem = await asyncio.to_thread(_unusable, model_path(data_dir, entry), entry.sha256)
        if problem is not None:
            raise RegistryError(f"model {model_id} cannot be activated: {problem}")
        await s.execute(
            update(ModelEntry)
            .where(ModelEntry.role == entry.role, ModelEntry.active, ModelEntry.id != entry.id)
            .values(active=False)
        )
        entry.active, entry.activated_at = True, utcnow()
        try:
            await s.commit()
        except IntegrityError:  # another activation of this role committed first (one active per role)
            await s.rollback()
            raise RegistryError(f"another {entry.role} model was activated at the same moment; try again") from None
        return entry


async def get(sm: async_sessionmaker, model_id: int) -> ModelEntry:
    async with sm() as s:
        return await _get(s, model_id)


async def list_models(sm: async_sessionmaker, role: str | None = None) -> list[ModelEntry]:
    async with sm() as s:
        q = select(ModelEntry).order_by(ModelEntry.id.desc())
        if role is not None:
            q = q.where(ModelEntry.role == role)
        return list(await s.scalars(q))


async def active_refs(sm: async_sessionmaker, data_dir: Path) -> dict[Role, ModelRef]:
    """The active model of each role that has one, as the learned backend loads them."""
    async with sm() as s:
        rows = await s.scalars(select(ModelEntry).where(ModelEntry.active))
        return {Role(e.role): ref_of(data_dir, e) for e in rows}


async def import_shipped(sm: async_sessionmaker, data_dir: Path, folder: Path | None = None) -> list[ModelEntry]:
    """Register the shipped models not yet in the registry, and activate each where its role has no active
    model (a service's first start); returns what it added."""
    folder = folder or SHIPPED_DIR
    added = []
    for e in manifest(folder):
        async with sm() as s:
            known = await s.scalar(select(func.count()).select_from(ModelEntry).where(ModelEntry.sha256 == e["sha256"]))
        if known:
            continue
        try:
            entry = await register(
                sm, data_dir, folder / e["file"], ModelSource.SHIPPED, name=e.get("name"), sha256=e["sha256"]
            )
        except RegistryError:  # another process registered it at the same moment
            continue
        async with sm() as s:
            has_active = await s.scalar(
                select(func.count()).select_from(ModelEntry).where(ModelEntry.role == entry.role, ModelEntry.active)
            )
        if not has_active:
            entry = await activate(sm, data_dir, entry.id)
        added.append(entry)
    return added


async def export(sm: async_sessionmaker, data_dir: Path, model_id: int, dest: Path) -> Path:
    """Copy a model's file and its registry card (``.json`` beside it) to ``dest``: a folder (made if missing), or
    a file name with its suffix."""
    async with sm() as s:
        entry = await _get(s, model_id)
    src = model_path(data_dir, entry)
    await asyncio.to_thread(_load, src, entry.sha256)
    dest = Path(dest)
    target = dest / Path(entry.path).name if dest.is_dir() or not dest.suffix else dest
    target.parent.mkdir(parents=True, exist_ok=True)
    await asyncio.to_thread(shutil.copyfile, src, target)
    target.with_suffix(".json").write_text(json.dumps(describe(entry), indent=2) + "\n")
    return target
