"""The models that ship with the package (``server/models/``, the repository's ``models/``): one per role, each
named with its sha256 in ``manifest.json`` and described by its model card."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from server.vision.learned.config import Role

SHIPPED_DIR = Path(__file__).resolve().parents[2] / "models"
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class ModelRef:
    """Where a role's model file is and what its bytes must hash to (None: unchecked)."""

    role: Role
    path: Path
    sha256: str | None = None
    label: str = ""  # what it is, for logs and trial records: a registry id or a shipped file name

    def to_dict(self) -> dict[str, Any]:
        return {"role": self.role.value, "path": str(self.path), "sha256": self.sha256, "label": self.label}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelRef:
        return cls(Role(d["role"]), Path(d["path"]), d.get("sha256"), str(d.get("label", "")))


def manifest(folder: Path | None = None) -> list[dict[str, Any]]:
    """The shipped models' entries (role, file, sha256, card); none when the folder has no manifest."""
    path = (folder or SHIPPED_DIR) / MANIFEST
    if not path.is_file():
        return []
    entries = json.loads(path.read_text()).get("models", [])
    return [e for e in entries if isinstance(e, dict)]


def shipped(folder: Path | None = None) -> dict[Role, ModelRef]:
    """The shipped model of each role that has one."""
    folder = folder or SHIPPED_DIR
    return {
        Role(e["role"]): ModelRef(Role(e["role"]), folder / e["file"], e.get("sha256"), f"shipped:{e['file']}")
        for e in manifest(folder)
    }
