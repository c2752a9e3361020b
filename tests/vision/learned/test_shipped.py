"""Shipping a trained model as the package's default: the file, its card and the manifest."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from server.vision.learned.config import Role
from server.vision.learned.model_file import ModelFile
from server.vision.learned.shipped import manifest, ship, shipped
from tests.helpers.models import untrained_model


def test_a_shipped_model_is_named_in_the_manifest_with_its_card_and_replaces_its_roles_previous_one(
    tmp_path: Path,
) -> None:
    folder = tmp_path / "models"
    first = untrained_model(tmp_path / "a.pt", Role.KNOTS, seed=1, dataset_hash="d1", n_train=8, n_val=2)
    untrained_model(tmp_path / "e.pt", Role.ENDPOINTS)
    ship(tmp_path / "a.pt", "eight frames", "sgtm train knots --data x.json", ["a note"], folder)
    ship(tmp_path / "e.pt", "frames", "sgtm train endpoints --data x.json", folder=folder)
    entries = manifest(folder)
    assert [e["role"] for e in entries] == ["endpoints", "knots"]
    knots = entries[1]
    assert knots["sha256"] == first and knots["file"] == "knots-compact_centernet.pt"
    card = (folder / knots["card"]).read_text()
    assert first in card and "sgtm train knots --data x.json" in card and "eight frames" in card
    assert "| note | untrained |" in card and "a note" in card and "d1" in card

    second = untrained_model(tmp_path / "b.pt", Role.KNOTS, seed=2)
    ship(tmp_path / "b.pt", "other frames", "cmd", folder=folder)
    refs = shipped(folder)
    assert refs[Role.KNOTS].sha256 == second and len(manifest(folder)) == 2
    assert ModelFile.load(refs[Role.KNOTS].path, refs[Role.KNOTS].sha256).meta["seed"] == 2


def test_shipping_a_missing_or_foreign_file_is_refused_by_name(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model")
    for f, msg in ((tmp_path / "none.pt", "no such model file"), (junk, "not a readable torch file")):
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "server.cli",
                "models",
                "ship",
                str(f),
                "--data",
                "d",
                "--command",
                "c",
                "--folder",
                str(tmp_path / "m"),
            ],
            capture_output=True,
            text=True,
        )
        assert res.returncode == 2 and msg in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert not (tmp_path / "m" / "manifest.json").exists()
    assert json.loads(json.dumps(manifest(tmp_path / "m"))) == []
