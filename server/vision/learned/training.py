"""Training one role's networks from labelled images: a seeded split by image, augmented batches, validation
each epoch, a resumable checkpoint (``last.pt``) and the best epoch's weights as the model file (``model.pt``).

Everything random is drawn from the seed, the epoch and the position in it, so a run resumed from its
checkpoint continues with the batches it would have seen."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from server.core.provenance import code_version
from server.vision.learned import data, evaluation, nets, predict
from server.vision.learned.config import Arch, DecodeConfig, NetConfig, Role, TrainConfig
from server.vision.learned.data import DatasetError, Item, Sample
from server.vision.learned.heatmaps import focal_loss, masked_l1
from server.vision.learned.model_file import ModelFile, load_checkpoint, save_checkpoint

OFFSET_WEIGHT = 1.0  # ours (CenterNet's): the offset loss beside the heatmap's
SIZE_WEIGHT = 0.1  # ours (CenterNet's): the box-size loss
CHECKPOINT_EVERY_S = 120.0  # ours: a crash loses at most this much training, besides each epoch's end
CHECKPOINT = "last.pt"
MODEL = "model.pt"

Status = Literal["finished", "cancelled", "time_limit"]


@dataclass(frozen=True)
class Progress:
    """Where a run stands; ``val`` is set at the end of an epoch."""

    epoch: int  # the epoch under way (1-based), or the one just finished
    epochs: int
    step: int  # optimiser steps so far
    total_steps: int
    loss: float | None
    val: dict[str, Any] | None = None
    resumed_from_step: int | None = None  # where this run picked up a checkpoint, if it did
    seconds: float | None = None  # training time so far, across resumes
    epoch_end: bool = False  # this report closes an epoch (``val`` is None when there is no validation set)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class TrainResult:
    status: Status
    net: NetConfig
    epochs_done: int
    step: int
    total_steps: int
    metrics: dict[str, Any] | None  # the best epoch's validation metrics
    best_epoch: int | None
    model_path: Path | None
    sha256: str | None
    dataset_hash: str
    n_train: int
    n_val: int
    seconds: float
    history: list[dict[str, Any]] = field(default_factory=list)
    resumed_from_step: int | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["net"] = self.net.to_dict()
        d["model_path"] = str(self.model_path) if self.model_path else None
        return d


def _train_cfg_dict(cfg: TrainConfig) -> dict[str, Any]:
    return asdict(cfg)


def _resumable_cfg(d: dict[str, Any]) -> dict[str, Any]:
    """The settings a resumed run must share with its checkpoint (it may train longer, or with more time)."""
    return {k: v for k, v in d.items() if k not in ("epochs", "max_minutes", "threads")}


class Trainer:
    """One training run of ``net`` on ``samples``, writing into ``out_dir``; ``run`` resumes a checkpoint left
    there by the same run (same network, seed and dataset)."""

    def __init__(
        self,
        net: NetConfig,
        train: TrainConfig,
        samples: list[Sample],
        out_dir: Path,
        decode: DecodeConfig | None = None,
        meta: dict[str, Any] | None = None,
        device: str | None = None,
    ) -> None:
        self.net, self.cfg, self.out_dir = net, train, Path(out_dir)
        self.decode = decode or DecodeConfig()
        self.meta = dict(meta or {})
        self.device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
        samples = data.trainable(samples, net.role)
        self.dataset_hash = data.dataset_hash(samples)
        self.train_set, self.val_set = data.split(samples, train.val_fraction, train.seed)
        self.units = self._units(self.train_set)
        if not self.units:
            raise DatasetError(
                "the training split holds no labelled pull points; label more or lower the validation fraction"
            )
        self.steps_per_epoch = math.ceil(len(self.units) / train.batch_size)
        torch.manual_seed(train.seed)
        self.models = nn.ModuleList(nets.build(net, s) for s in range(1, nets.stages(net) + 1)).to(self.device)
        self.optimizer = torch.optim.AdamW(self.models.parameters(), lr=train.lr, weight_decay=train.weight_decay)

    # ----------------------------------------------------------------------------------------------- data
    def _units(self, samples: list[Sample]) -> list[tuple[int, int]]:
        if self.net.role is Role.PULLPOINTS:
            return [(i, k) for i, s in enumerate(samples) for k in data.pull_units(s)]
        return [(i, -1) for i in range(len(samples))]

    def _stride(self, stage: int) -> int:
        return int(getattr(self.models[stage - 1], "stride", 1))

    def _batch(self, units: list[tuple[int, int]], epoch: int, position: int, stage: int) -> list[Item]:
        items = []
        for j, (i, k) in enumerate(units):
            rng = np.random.default_rng([self.cfg.seed, epoch, position + j, stage])
            s = self.train_set[i]
            if self.net.role is Role.PULLPOINTS:
                items.append(data.pull_item(s, k, self.net, stage, self._stride(stage), rng, self.cfg.augment))
            else:
                items.append(data.frame_item(s, self.net, self._stride(1), rng, self.cfg.augment))
        return items

    # ----------------------------------------------------------------------------------------------- loss
    def _heatmap_loss(self, model: nn.Module, items: list[Item]) -> torch.Tensor:
        b = {k: v.to(self.device) for k, v in data.collate(items).items()}
        out = model(b["image"])
        loss = focal_loss(out["heatmap"], b["heatmap"]) + OFFSET_WEIGHT * masked_l1(
            out["offset"], b["offset"], b["mask"]
        )
        if "size" in out:
            loss = loss + SIZE_WEIGHT * masked_l1(out["size"], b["size"], b["mask"])
        return loss

    def _maskrcnn_loss(self, model: nn.Module, items: list[Item]) -> torch.Tensor:
        h, w = items[0].image.shape[-2:]
        predict.fit_maskrcnn_transform(model, w, h)
        images, targets = [], []
        for it in items:
            images.append(torch.from_numpy(it.image).repeat(3, 1, 1).to(self.device))
            boxes, labels = [], []
            for kn in it.sample.annotation.knots:
                x0, y0, x1, y1 = it.view.box(kn.box)
                x0, y0, x1, y1 = max(x0, 0.0), max(y0, 0.0), min(x1, w - 1.0), min(y1, h - 1.0)
                if x1 - x0 >= 1 and y1 - y0 >= 1:
                    boxes.append((x0, y0, x1, y1))
                    labels.append(data.knot_class_index(kn.cls.value) + 1)
            masks = torch.zeros((len(boxes), h, w), dtype=torch.uint8)
            for m, (x0, y0, x1, y1) in zip(masks, boxes, strict=True):
                m[int(y0) : math.ceil(y1) + 1, int(x0) : math.ceil(x1) + 1] = 1  # boxes are all we label
            targets.append(
                {
                    "boxes": torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4).to(self.device),
                    "labels": torch.tensor(labels, dtype=torch.int64).to(self.device),
                    "masks": masks.to(self.device),
                }
            )
        losses = model(images, targets)
        return sum(losses.values(), torch.zeros((), device=self.device))

    def _step(self, units: list[tuple[int, int]], epoch: int, position: int) -> float:
        # torch's own draws (Mask R-CNN's samplers) follow the position too, so a resumed run repeats them
        torch.manual_seed(int(np.random.default_rng([self.cfg.seed, epoch, position, 99]).integers(2**62)))
        self.models.train()
        self.optimizer.zero_grad(set_to_none=True)
        loss = torch.zeros((), device=self.device)
        for stage, model in enumerate(self.models, start=1):
            items = self._batch(units, epoch, position, stage)
            if self.net.arch is Arch.MASKRCNN_RESNET50_FPN:
                loss = loss + self._maskrcnn_loss(model, items)
            else:
                loss = loss + self._heatmap_loss(model, items)
        loss.backward()
        self.optimizer.step()
        return float(loss.detach())

    # ------------------------------------------------------------------------------------------ checkpoint
    def _state(
        self, epoch: int, position: int, step: int, history: list, best: dict | None, elapsed: float, losses: list
    ) -> dict:
        return {
            "losses": losses,
            "net": self.net.to_dict(),
            "train": _train_cfg_dict(self.cfg),
            "dataset_hash": self.dataset_hash,
            "epoch": epoch,
            "position": position,
            "step": step,
            "states": [m.state_dict() for m in self.models],
            "optimizer": self.optimizer.state_dict(),
            "history": history,
            "best": best,
            "elapsed_s": elapsed,
        }

    def _resume(self) -> dict | None:
        path = self.out_dir / CHECKPOINT
        if not path.exists():
            return None
        ck = load_checkpoint(path)
        if ck.get("net") != self.net.to_dict():
            raise DatasetError(f"{path} trains another network ({ck.get('net')}); use a new output folder")
        if ck.get("dataset_hash") != self.dataset_hash:
            raise DatasetError(f"{path} was trained on another version of the data; use a new output folder")
        was, now = _resumable_cfg(ck.get("train") or {}), _resumable_cfg(_train_cfg_dict(self.cfg))
        if was != now:
            diff = ", ".join(
                f"{k} {was.get(k)!r} (now {now.get(k)!r})" for k in sorted(now) if was.get(k) != now.get(k)
            )
            raise DatasetError(f"{path} was trained with other settings: {diff}; use a new output folder")
        for m, st in zip(self.models, ck["states"], strict=True):
            m.load_state_dict(st)
        self.optimizer.load_state_dict(ck["optimizer"])
        return ck

    # ---------------------------------------------------------------------------------------------- run
    def run(
        self,
        on_progress: Callable[[Progress], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> TrainResult:
        """Train to the configured epochs (or until stopped or out of time), validating after each epoch;
        writes the checkpoint as it goes and the best epoch's model file at the end."""
        if self.cfg.threads:
            torch.set_num_threads(self.cfg.threads)
        t0 = time.monotonic()
        ck = self._resume()
        epoch, position, step = (ck["epoch"], ck["position"], ck["step"]) if ck else (0, 0, 0)
        history: list[dict[str, Any]] = list(ck["history"]) if ck else []
        best: dict[str, Any] | None = ck["best"] if ck else None
        elapsed0 = float(ck["elapsed_s"]) if ck else 0.0
        resumed_from = step if ck else None
        total = self.cfg.epochs * self.steps_per_epoch
        status: Status = "finished"
        last_ck = time.monotonic()
        bs = self.cfg.batch_size

        def elapsed() -> float:
            return elapsed0 + time.monotonic() - t0

        def checkpoint() -> None:
            save_checkpoint(
                self.out_dir / CHECKPOINT, self._state(epoch, position, step, history, best, elapsed(), losses)
            )

        losses: list[float] = list(ck.get("losses") or []) if ck else []
        while epoch < self.cfg.epochs:
            order = np.random.default_rng([self.cfg.seed, epoch]).permutation(len(self.units))
            units = [self.units[i] for i in order]
            while position < len(units):
                if should_stop is not None and should_stop():
                    status = "cancelled"
                    break
                if self.cfg.max_minutes is not None and elapsed() >= self.cfg.max_minutes * 60:
                    status = "time_limit"
                    break
                for group in self.optimizer.param_groups:
                    group["lr"] = self.cfg.lr_at(step, total)
                loss = self._step(units[position : position + bs], epoch, position)
                losses.append(loss)
                position = min(position + bs, len(units))
                step += 1
                if on_progress:
                    on_progress(Progress(epoch + 1, self.cfg.epochs, step, total, loss, None, resumed_from, elapsed()))
                if time.monotonic() - last_ck >= CHECKPOINT_EVERY_S:
                    checkpoint()
                    last_ck = time.monotonic()
            if status != "finished":
                break
            epoch, position = epoch + 1, 0
            val = evaluation.evaluate(list(self.models), self.net, self.val_set, self.decode) if self.val_set else None
            mean_loss = float(np.mean(losses)) if losses else None
            losses = []
            history.append(
                {"epoch": epoch, "step": step, "loss": mean_loss, "val": val, "seconds": round(elapsed(), 2)}
            )
            score = evaluation.headline(self.net.role, val) if val else 0.0
            if best is None or score >= best["score"] or not self.val_set:  # a tie goes to the later epoch
                best = {
                    "score": score,
                    "epoch": epoch,
                    "metrics": val,
                    "states": [{k: v.detach().clone() for k, v in m.state_dict().items()} for m in self.models],
                }
            checkpoint()
            last_ck = time.monotonic()
            if on_progress:
                on_progress(
                    Progress(epoch, self.cfg.epochs, step, total, mean_loss, val, resumed_from, elapsed(), True)
                )
        if status != "finished":
            checkpoint()
        model_path = sha = None
        if best is not None:
            threshold = None
            # the operating threshold, chosen on the validation images with the best weights (not on a cancel,
            # which should stop at once: that model decodes at the default threshold)
            if self.val_set and status != "cancelled":
                for m, st in zip(self.models, best["states"], strict=True):
                    m.load_state_dict(st)
                point = evaluation.operating_point(list(self.models), self.net, self.val_set, self.decode)
                if point is not None:
                    threshold, best = point[0], {**best, "metrics": point[1]}
            model_path = self.out_dir / MODEL
            meta = {
                **self.meta,
                "dataset_hash": self.dataset_hash,
                "seed": self.cfg.seed,
                "train": _train_cfg_dict(self.cfg),
                "code": code_version(),
                "metrics": best["metrics"],
                "threshold": threshold,
                "best_epoch": best["epoch"],
                "epochs": epoch,
                "steps": step,
                "n_train": len(self.train_set),
                "n_val": len(self.val_set),
            }
            sha = ModelFile(self.net, best["states"], meta).save(model_path)
        return TrainResult(
            status=status,
            net=self.net,
            epochs_done=epoch,
            step=step,
            total_steps=total,
            metrics=best["metrics"] if best else None,
            best_epoch=best["epoch"] if best else None,
            model_path=model_path,
            sha256=sha,
            dataset_hash=self.dataset_hash,
            n_train=len(self.train_set),
            n_val=len(self.val_set),
            seconds=round(elapsed(), 2),
            history=history,
            resumed_from_step=resumed_from,
        )
