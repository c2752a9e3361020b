"""The model registry on both databases: files stored by sha256, one active model per role, a corrupt file never
activated (the previous model stays), the shipped models imported once on first start, and export."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from server.db.engine import make_engine, make_sessionmaker
from server.db.migrate import upgrade_async
from server.db.models import ModelSource
from server.jobs import model_registry as reg
from server.jobs.model_registry import RegistryError
from server.vision.learned.config import Role
from server.vision.learned.model_file import ModelFile
from tests.helpers.models import untrained_model


@pytest.fixture
async def sm(db_url: str) -> AsyncIterator:
    await upgrade_async(db_url)
    engine = make_engine(db_url)
    yield make_sessionmaker(engine)
    await engine.dispose()


async def test_register_activate_and_one_active_model_per_role(sm, tmp_path: Path) -> None:
    data = tmp_path / "data"
    a_sha = untrained_model(tmp_path / "a.pt", Role.KNOTS, seed=1)
    untrained_model(tmp_path / "b.pt", Role.KNOTS, seed=2)
    untrained_model(tmp_path / "e.pt", Role.ENDPOINTS)
    a = await reg.register(sm, data, tmp_path / "a.pt", ModelSource.TRAINED, name="first knots")
    b = await reg.register(sm, data, tmp_path / "b.pt", ModelSource.IMPORTED)
    e = await reg.register(sm, data, tmp_path / "e.pt", ModelSource.IMPORTED)
    assert a.sha256 == a_sha and (data / a.path).is_file() and a.size_bytes == (tmp_path / "a.pt").stat().st_size
    assert a.role == "knots" and a.arch == "compact_centernet" and a.meta["seed"] == 1
    with pytest.raises(RegistryError, match=f"already registered as model {a.id}"):
        await reg.register(sm, data, tmp_path / "a.pt", ModelSource.IMPORTED)

    await reg.activate(sm, data, a.id)
    await reg.activate(sm, data, e.id)
    await reg.activate(sm, data, b.id)
    active = {m.id for m in await reg.list_models(sm) if m.active}
    assert active == {b.id, e.id}
    refs = await reg.active_refs(sm, data)
    assert refs[Role.KNOTS].sha256 == b.sha256 and refs[Role.KNOTS].path == data / b.path
    await reg.activate(sm, data, b.id)  # again: still the one active knots model
    assert {m.id for m in await reg.list_models(sm, "knots") if m.active} == {b.id}
    with pytest.raises(RegistryError, match="model 999 does not exist") as err:
        await reg.activate(sm, data, 999)
    assert err.value.status == 404


async def test_a_corrupt_file_is_never_activated_and_the_previous_model_stays(sm, tmp_path: Path) -> None:
    data = tmp_path / "data"
    untrained_model(tmp_path / "a.pt", Role.ENDPOINTS, seed=1)
    untrained_model(tmp_path / "b.pt", Role.ENDPOINTS, seed=2)
    a = await reg.register(sm, data, tmp_path / "a.pt", ModelSource.TRAINED)
    b = await reg.register(sm, data, tmp_path / "b.pt", ModelSource.TRAINED)
    await reg.activate(sm, data, a.id)
    stored = data / b.path
    raw = bytearray(stored.read_bytes())
    raw[100] ^= 0xFF
    stored.write_bytes(bytes(raw))
    with pytest.raises(
        RegistryError, match=f"model {b.id} cannot be activated: .*does not match the expected {b.sha256}"
    ):
        await reg.activate(sm, data, b.id)
    assert [m.id for m in await reg.list_models(sm) if m.active] == [a.id]


async def test_shipped_models_are_imported_once_and_activated_where_a_role_has_none(sm, tmp_path: Path) -> None:
    data, shipped = tmp_path / "data", tmp_path / "shipped"
    shipped.mkdir()
    entries = []
    for role in (Role.ENDPOINTS, Role.KNOTS):
        sha = untrained_model(shipped / f"{role.value}.pt", role)
        entries.append({"role": role.value, "file": f"{role.value}.pt", "sha256": sha, "name": f"shipped {role.value}"})
    (shipped / "manifest.json").write_text(json.dumps({"models": entries}))
    untrained_model(tmp_path / "mine.pt", Role.KNOTS, seed=9)
    mine = await reg.activate(sm, data, (await reg.register(sm, data, tmp_path / "mine.pt", ModelSource.TRAINED)).id)

    added = await reg.import_shipped(sm, data, shipped)
    assert sorted(m.role for m in added) == ["endpoints", "knots"]
    by_role = {m.role: m for m in added}
    assert by_role["endpoints"].active and by_role["endpoints"].source is ModelSource.SHIPPED
    assert not by_role["knots"].active  # the lab's own active knots model stays
    assert (await reg.active_refs(sm, data))[Role.KNOTS].label == f"model:{mine.id}"
    assert await reg.import_shipped(sm, data, shipped) == []  # a second start adds nothing

    out = await reg.export(sm, data, by_role["endpoints"].id, tmp_path / "out")
    assert ModelFile.load(out, by_role["endpoints"].sha256).net.role is Role.ENDPOINTS
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["sha256"] == by_role["endpoints"].sha256 and card["source"] == "shipped"


def test_the_service_imports_without_torch() -> None:
    """The registry reads model files with torch only when one is registered, activated or exported, so every
    `sgtm serve` and `sgtm worker` start does not pay torch's import (about 3 s on this host)."""
    heavy = "('torch', 'torchvision')"
    code = f"import sys, server.app, server.jobs.runner\nprint([m for m in {heavy} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
