"""Simulated training frames written as a COCO dataset that ``sgtm train --data`` reads: the label-set plan's
scenes (start states of the tiers, tracing views), each settled once and rendered several times with a
domain-randomised sensor, the ground truth as each image's suggestion. Resumable: frames on disk are kept."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path
from typing import Any

from server.vision.annotation import from_sim_labels
from server.vision.label_formats import LabelledImage, to_coco

COCO_FILE = "coco.json"
MAX_RENDERS = 100  # image ids are index * 100 + render + 1


def _name(index: int, render: int) -> str:
    return f"{index:05d}_{render:02d}"


def _render_scene(item: dict[str, Any], renders: int, out: str, nice: int) -> int:
    """In a worker process: build the scene, render it ``renders`` times, write PNGs and labels."""
    if nice:
        os.nice(nice)
    import numpy as np

    from server.sim import png
    from server.sim.label_frames import DomainRandomisation, FramePlan, render_views
    from server.sim.render import Renderer

    plan = FramePlan(**item)
    rng = np.random.default_rng([plan.seed, 7])
    dr = DomainRandomisation()
    renderers = [Renderer()] + [Renderer(sensor=dr.sensor(rng)) for _ in range(renders - 1)]
    for r, (gray, truth) in enumerate(render_views(plan, renderers)):
        stem = Path(out) / "images" / _name(plan.index, r)
        tmp = stem.with_suffix(".png.tmp")
        tmp.write_bytes(png.encode_gray(gray))
        stem.with_suffix(".json").write_text(json.dumps({"plan": plan.describe(), "render": r, "labels": truth}))
        os.replace(tmp, stem.with_suffix(".png"))  # the PNG last: a frame is on disk once its PNG is
    return plan.index


def write(
    out: Path,
    n: int,
    tiers: list[int],
    seed: int,
    renders: int = 3,
    workers: int = 2,
    nice: int = 10,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Generate the ``n`` scenes' frames into ``out`` (those already there are kept) and write ``coco.json``;
    returns a summary."""
    from server.sim.label_frames import plan

    if n < 1:
        raise ValueError("--n must be at least 1")
    if not 1 <= renders <= MAX_RENDERS:
        raise ValueError(f"--renders must be in 1..{MAX_RENDERS}")
    (out / "images").mkdir(parents=True, exist_ok=True)
    items = plan(n, tiers, seed)
    todo = [p for p in items if not all((out / "images" / f"{_name(p.index, r)}.png").exists() for r in range(renders))]
    done = len(items) - len(todo)
    if progress:
        progress(done, len(items))
    failed: list[str] = []
    if todo:
        with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
            futures = [pool.submit(_render_scene, asdict(p), renders, str(out), nice) for p in todo]
            for f in as_completed(futures):
                try:
                    f.result()
                except RuntimeError as e:  # a start state that could not be built: skipped, named
                    failed.append(str(e))
                done += 1
                if progress:
                    progress(done, len(items))
    images = []
    for p in items:
        for r in range(renders):
            stem = out / "images" / _name(p.index, r)
            if not stem.with_suffix(".png").exists():
                continue
            meta = json.loads(stem.with_suffix(".json").read_text())
            truth = meta["labels"]
            h, w = (int(v) for v in truth["shape"])
            doc = from_sim_labels(truth, w, h).to_doc()
            images.append(
                LabelledImage(
                    p.index * MAX_RENDERS + r + 1,
                    w,
                    h,
                    suggestion=doc,
                    meta={"file": f"images/{stem.name}.png", **meta["plan"], "render": r},
                )
            )
    coco = to_coco(f"simulated frames, seed {seed}", images, suggestions=True)
    for img in coco["images"]:
        img["file_name"] = img["sgtm"]["file"]
    tmp = out / (COCO_FILE + ".tmp")
    tmp.write_text(json.dumps(coco))
    os.replace(tmp, out / COCO_FILE)
    return {"scenes": len(items), "images": len(images), "failed": failed, "coco": str(out / COCO_FILE)}
