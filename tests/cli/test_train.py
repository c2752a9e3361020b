"""``sgtm train`` as a user runs it: a COCO export in, a model file and its metrics out, a rerun resumes, and bad
data is one line on stderr."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from server.vision.label_formats import LabelledImage, to_coco
from tests.cli.test_commands import run
from tests.vision.learned.synthetic import samples


def _export(folder: Path, n: int, labelled: bool = True) -> Path:
    folder.mkdir()
    images = []
    for s in samples(n):
        cv2.imwrite(str(folder / f"{s.image_id}.png"), s.gray)
        w, h = s.size
        images.append(LabelledImage(s.image_id, w, h, annotation=s.annotation.to_doc() if labelled else None))
    path = folder / "coco.json"
    path.write_text(json.dumps(to_coco("synthetic", images)))
    return path


def test_train_from_a_coco_export_then_resume(tmp_path: Path) -> None:
    coco = _export(tmp_path / "set", 10)
    args = ["train", "knots", "--data", str(coco), "--epochs", "2", "--batch-size", "4", "--threads", "1"]
    res = run(*args, "--out", str(tmp_path / "run"), "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["status"] == "finished" and out["step"] == out["total_steps"] == 4 and out["n_val"] == 2
    assert Path(out["model_path"]).is_file() and len(out["sha256"]) == 64
    assert set(out["metrics"]) >= {"ap50", "precision", "recall", "class_accuracy"}
    assert "train knots" in res.stderr  # the progress bar
    again = run(*args[:5], "3", *args[6:], "--out", str(tmp_path / "run"), "--json")
    assert again.returncode == 0, again.stderr
    more = json.loads(again.stdout)
    assert more["resumed_from_step"] == 4 and more["step"] == 6 and more["epochs_done"] == 3


def test_train_errors_name_the_problem(tmp_path: Path) -> None:
    unlabelled = _export(tmp_path / "empty", 3, labelled=False)
    res = run("train", "endpoints", "--data", str(unlabelled), "--out", str(tmp_path / "r1"))
    assert res.returncode == 2 and "no labelled images to train endpoints on" in res.stderr
    assert "Traceback" not in res.stderr
    coco = _export(tmp_path / "set", 3)
    (tmp_path / "set" / "1.png").unlink()
    res = run("train", "endpoints", "--data", str(coco), "--out", str(tmp_path / "r2"))
    assert res.returncode == 2 and "image '1.png' is in none of" in res.stderr
    res = run("train", "knots", "--data", str(coco), "--arch", "fcn_resnet50")
    assert res.returncode == 2 and "cannot detect knots" in res.stderr
    res = run("train", "knots", "--label-set", "3", "--data-dir", str(tmp_path / "fresh"))
    assert res.returncode == 2 and "run `sgtm db upgrade`" in res.stderr


@pytest.mark.slow
def test_a_trial_runs_with_learned_perception(tmp_path: Path) -> None:
    from server.vision.learned.config import Role
    from tests.helpers.models import untrained_model

    flags = []
    for role in Role:
        untrained_model(tmp_path / f"{role.value}.pt", role)
        flags += ["--model", f"{role.value}={tmp_path / f'{role.value}.pt'}"]
    res = run("trial", "--tier", "0", "--seed", "1", "--perception", "learned", *flags, "--time-cap", "30", "--json")
    assert res.returncode == 0, res.stderr
    r = json.loads(res.stdout)
    assert r["actions"] >= 1 and r["untangled"]  # tier 0 starts untangled; untrained nets decide the rest
    bad = run("trial", "--tier", "0", "--seed", "1", "--perception", "learned", "--model", "ropes=x.pt")
    assert bad.returncode == 2 and "expected ROLE=FILE" in bad.stderr


@pytest.mark.slow
def test_bench_nets_times_every_architecture_and_a_perceive_step() -> None:
    res = run("bench", "nets", "--repeats", "1", "--json")
    assert res.returncode == 0, res.stderr
    fig = json.loads(res.stdout)
    assert set(fig["forward_ms"]) == {
        "endpoints/compact_heatmap",
        "endpoints/fcn_resnet50",
        "knots/compact_centernet",
        "knots/maskrcnn_resnet50_fpn",
        "pullpoints/compact_cascade",
        "pullpoints/resnet34_cascade",
    }
    assert all(f["ms"] > 0 for f in fig["forward_ms"].values())
    assert fig["perceive_step_ms"] > 0 and fig["perceive_step_knots"] == 2
