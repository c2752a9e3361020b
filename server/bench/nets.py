"""Speed of the perception networks on this machine: each architecture's forward pass on one PhoXi frame (or
knot crop) at its configured input, and one whole learned perceive step (segmentation, endpoints, knots and
the pull-point cascade on two knots) with the compact defaults. Untrained weights: the time does not depend on
them."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from server.bench.perception import to_frame

Progress = Callable[[str], None]


def _median_ms(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up: allocation and first-call costs
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return round(statistics.median(ts), 1)


def run(repeats: int = 5, threads: int | None = None, progress: Progress | None = None) -> dict[str, Any]:
    import torch

    from server.sim import start_cache
    from server.sim.render import Renderer
    from server.vision.backends import LearnedConfig, LearnedPerception
    from server.vision.learned import nets
    from server.vision.learned.config import ROLE_ARCHS, DecodeConfig, NetConfig, Role
    from server.vision.learned.data import input_size
    from server.vision.learned.model_file import ModelFile
    from server.vision.learned.shipped import ModelRef

    say = progress or (lambda _m: None)
    if threads:
        torch.set_num_threads(threads)
    w, h = 1032, 772
    out: dict[str, Any] = {"threads": torch.get_num_threads(), "device": "cpu", "forward_ms": {}}
    for role in Role:
        for arch in ROLE_ARCHS[role]:
            say(f"{role.value} {arch.value}")
            cfg = NetConfig.default(role, arch)
            model = nets.build(cfg).eval()
            if role is Role.PULLPOINTS:
                x = torch.zeros(1, 1, cfg.crop_px, cfg.crop_px)
            else:
                iw, ih = input_size(w, h, cfg.input_scale)
                x = torch.zeros(1, 1, ih, iw)
            arg: Any = [x[0].repeat(3, 1, 1)] if arch.value == "maskrcnn_resnet50_fpn" else x
            if arch.value == "maskrcnn_resnet50_fpn":
                from server.vision.learned.predict import fit_maskrcnn_transform

                fit_maskrcnn_transform(model, x.shape[-1], x.shape[-2])
            with torch.no_grad():
                ms = _median_ms(partial(model, arg), repeats)
            stages = nets.stages(cfg)
            out["forward_ms"][f"{role.value}/{arch.value}"] = {
                "ms": ms * stages,
                "stages": stages,
                "input": list(x.shape[-2:][::-1]),
                "params_m": round(sum(p.numel() for p in model.parameters()) * stages / 1e6, 2),
            }
    say("perceive step")
    frame_state = start_cache.generate(1, 0, cache=start_cache.StartStateCache.from_env())
    capture = Renderer().render_world(frame_state.world)
    frame = to_frame(capture)
    with tempfile.TemporaryDirectory() as tmp:
        refs = {}
        for role in Role:
            cfg = NetConfig.default(role)
            states = [nets.build(cfg, s).state_dict() for s in range(1, nets.stages(cfg) + 1)]
            path = Path(tmp) / f"{role.value}.pt"
            refs[role] = ModelRef(role, path, ModelFile(cfg, states).save(path))
        dec = DecodeConfig(endpoint_threshold=0.0, knot_threshold=0.0, max_detections=2)  # always two knots
        backend = LearnedPerception(learned=LearnedConfig(decode=dec), models=refs)
        out["perceive_step_ms"] = _median_ms(lambda: backend.perceive(frame), repeats)
        last = backend.perceive(frame)
        out["perceive_step_parts_ms"] = {k: round(v, 1) for k, v in last.timing_ms.items()}
        out["perceive_step_knots"] = len(last.knots)
    return out


def describe(fig: dict[str, Any]) -> list[str]:
    lines = [f"perception networks on the CPU ({fig['threads']} threads), median forward pass:"]
    for name, f in fig["forward_ms"].items():
        stages = f" x {f['stages']} stages" if f["stages"] > 1 else ""
        size = f"input {f['input'][0]} x {f['input'][1]}{stages}"
        lines.append(f"  {name:<44} {f['ms']:>8.1f} ms  {size}, {f['params_m']} M params")
    lines.append(
        f"learned perceive step (compact defaults, {fig['perceive_step_knots']} knots): {fig['perceive_step_ms']} ms "
        f"median; parts {fig['perceive_step_parts_ms']}"
    )
    return lines
