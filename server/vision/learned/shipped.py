"""The models that ship with the package (``server/models/``, the repository's ``models/``): one per role, each
named with its sha256 in ``manifest.json`` and described by its model card."""

from __future__ import annotations

import json
import os
import shutil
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


def _card(file: str, size: int, sha256: str, mf: Any, data: str, command: str, notes: list[str]) -> str:
    """A model card in Markdown: what the file is, what it was trained on and how, and how well it did."""
    meta, net = mf.meta, mf.net
    train = meta.get("train") or {}
    metrics = meta.get("metrics") or {}
    lines = [
        f"# Shipped {net.role.value} model: `{net.arch.value}`",
        "",
        f"- **File:** `{file}`, {size / 1e6:.1f} MB, sha256 `{sha256}`",
        f"- **Network:** {', '.join(f'{k} {v}' for k, v in net.to_dict().items() if k != 'role')}",
        f"- **Data:** {data}; dataset hash `{meta.get('dataset_hash')}`, {meta.get('n_train')} training and "
        f"{meta.get('n_val')} validation images (split by image, fixed by the seed)",
        f"- **Command:** `{command}`",
        f"- **Seed:** {meta.get('seed')}",
        f"- **Training:** {', '.join(f'{k} {v}' for k, v in train.items() if k != 'augment')}; "
        f"best epoch {meta.get('best_epoch')} of {meta.get('epochs')} ({meta.get('steps')} steps)",
        f"- **Augmentation:** {', '.join(f'{k} {v}' for k, v in (train.get('augment') or {}).items())}",
        f"- **Code:** `{meta.get('code')}`",
        "",
        "## Validation metrics (best epoch, held-out images of the same data)",
        "",
        "| metric | value |",
        "|---|---|",
        *(f"| {k} | {v} |" for k, v in metrics.items() if not isinstance(v, dict | list)),
    ]
    if notes:
        lines += ["", "## Notes", "", *(f"- {n}" for n in notes)]
    return "\n".join(lines) + "\n"


def ship(
    model: Path, data: str, command: str, notes: list[str] | None = None, folder: Path | None = None
) -> dict[str, Any]:
    """Copy a trained model file into the shipped folder as ``ROLE-ARCH.pt`` with its model card beside it, and
    name it in the manifest (replacing the role's previous entry); returns the manifest entry."""
    from server.vision.learned.model_file import ModelFile, sha256_of

    folder = folder or SHIPPED_DIR
    mf = ModelFile.load(Path(model))
    name = f"{mf.net.role.value}-{mf.net.arch.value}"
    target = folder / f"{name}.pt"
    folder.mkdir(parents=True, exist_ok=True)
    if Path(model).resolve() != target.resolve():
        shutil.copyfile(model, target)
    sha = sha256_of(target)
    card = folder / f"{name}.md"
    card.write_text(_card(target.name, target.stat().st_size, sha, mf, data, command, notes or []))
    entry = {"role": mf.net.role.value, "file": target.name, "sha256": sha, "name": name, "card": card.name}
    entries = [e for e in manifest(folder) if e.get("role") != entry["role"]] + [entry]
    entries.sort(key=lambda e: [r.value for r in Role].index(e["role"]))
    tmp = folder / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps({"models": entries}, indent=2) + "\n")
    os.replace(tmp, folder / MANIFEST)
    return entry
