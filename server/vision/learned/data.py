"""Training data: labelled gray images from an exported COCO file or a label set, a split by image fixed by the
seed, the dataset's version (a hash of its annotations and pixels), and each role's network inputs and targets."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from server.vision.annotation import ImageAnnotation, validate_annotation
from server.vision.label_formats import from_coco
from server.vision.learned import augment, heatmaps
from server.vision.learned.config import KNOT_CLASSES, AugmentConfig, NetConfig, Role
from server.vision.learned.heatmaps import View


class DatasetError(ValueError):
    """Training data that cannot be used; the message says what is wrong and where."""


@dataclass(frozen=True)
class Sample:
    """One labelled image."""

    image_id: int
    gray: np.ndarray  # H x W uint8
    annotation: ImageAnnotation

    @property
    def size(self) -> tuple[int, int]:
        h, w = self.gray.shape
        return w, h


def _read_gray(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise DatasetError(f"{path}: missing or not a readable image")
    return img


def load_coco(path: Path, images_dir: Path | None = None) -> list[Sample]:
    """The labelled images of an exported COCO file (an image's annotation, else its suggestion); images are
    looked up by ``file_name`` in ``images_dir``, else beside the file or in its ``images/`` folder. Unusable
    images are left out."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as e:
        raise DatasetError(f"{path}: no such file") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not JSON ({e})") from e
    try:
        imported = {i.image_id: i for i in from_coco(data)}
    except ValueError as e:
        raise DatasetError(f"{path}: {e}") from e
    roots = [images_dir] if images_dir else [path.parent, path.parent / "images"]
    out: list[Sample] = []
    for img in data["images"]:
        labels = imported.get(img["id"])
        doc = None
        if labels is not None:
            # a model's own suggestion is never trained on; the simulator's truth and unmarked ones are
            own = labels.suggestion_source == "model"
            doc = labels.annotation or (None if own else labels.suggestion)
        if doc is None or doc.unusable:
            continue
        name = str(img["file_name"])
        found = next((r / name for r in roots if r is not None and (r / name).is_file()), None)
        if found is None:
            raise DatasetError(f"{path}: image {name!r} is in none of {', '.join(str(r) for r in roots if r)}")
        gray = _read_gray(found)
        h, w = gray.shape
        try:
            ann = validate_annotation(doc.model_dump(by_alias=True), w, h)
        except ValueError as e:
            raise DatasetError(f"{path}: image {name!r}: {e}") from e
        out.append(Sample(int(img["id"]), gray, ann))
    return out


def usable(samples: Iterable[Sample], role: Role) -> list[Sample]:
    """The samples that teach ``role``: every image for endpoints and knots (an image without a knot teaches
    what is not one); for pull points only images with knots whose pull points are labelled."""
    samples = list(samples)
    if role is Role.PULLPOINTS:
        return [s for s in samples if any(k.pull_points for k in s.annotation.knots)]
    return samples


def trainable(samples: Iterable[Sample], role: Role) -> list[Sample]:
    """The usable samples in image-id order (epochs index them, and the dataset hash ignores order); a
    ``DatasetError`` naming the problem when they cannot train ``role``."""
    out = sorted(usable(samples, role), key=lambda s: s.image_id)
    if not out:
        what = "images with labelled pull points" if role is Role.PULLPOINTS else "labelled images"
        raise DatasetError(f"no {what} to train {role.value} on")
    sizes = {s.size for s in out}
    if len(sizes) > 1 and role is not Role.PULLPOINTS:
        raise DatasetError(f"the images differ in size ({', '.join(f'{w}x{h}' for w, h in sorted(sizes))})")
    return out


def dataset_hash(samples: Iterable[Sample]) -> str:
    """The dataset's version: sha256 over each image's id, pixels and annotation, in id order."""
    h = hashlib.sha256()
    for s in sorted(samples, key=lambda s: s.image_id):
        h.update(str(s.image_id).encode())
        h.update(hashlib.sha256(np.ascontiguousarray(s.gray).tobytes()).digest())
        h.update(json.dumps(s.annotation.to_doc(), sort_keys=True).encode())
    return h.hexdigest()


def split(samples: list[Sample], val_fraction: float, seed: int) -> tuple[list[Sample], list[Sample]]:
    """Train and validation by image, fixed by ``seed``; at least one validation image when asked for any and
    there are two or more."""
    ids = sorted(s.image_id for s in samples)
    order = np.random.default_rng(seed).permutation(len(ids))
    n_val = round(val_fraction * len(ids))
    if val_fraction > 0 and len(ids) >= 2:
        n_val = min(max(n_val, 1), len(ids) - 1)
    val_ids = {ids[i] for i in order[:n_val]}
    return [s for s in samples if s.image_id not in val_ids], [s for s in samples if s.image_id in val_ids]


# ------------------------------------------------------------------------------------------ network inputs
@dataclass
class Item:
    """One network input with its targets and the view that maps frame pixels onto it."""

    image: np.ndarray  # C x H x W float32
    targets: heatmaps.Targets
    view: View
    sample: Sample
    # Pull points: the crop's knot, and the point the second stage was conditioned on (frame pixels)
    knot: int | None = None
    condition_px: tuple[float, float] | None = None


def input_size(w: int, h: int, scale: float) -> tuple[int, int]:
    """The network input's width and height for a ``w`` x ``h`` frame seen at ``scale``."""
    return max(1, round(w * scale)), max(1, round(h * scale))


def warp(gray: np.ndarray, view: View, w: int, h: int) -> np.ndarray:
    """The frame seen through ``view`` as a ``w`` x ``h`` float image in [0, 1]."""
    m = view.matrix
    s = float(np.sqrt(abs(np.linalg.det(m[:, :2]))))
    if s < 0.75:
        # warpAffine interpolates linearly, which drops a thin cable when shrinking: shrink by area first
        size = (max(1, round(gray.shape[1] * s)), max(1, round(gray.shape[0] * s)))
        small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
        sx, sy = small.shape[1] / gray.shape[1], small.shape[0] / gray.shape[0]
        to_small = View(np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5]]))
        full = np.vstack([view.matrix, [0.0, 0.0, 1.0]])
        m = (full @ np.linalg.inv(np.vstack([to_small.matrix, [0.0, 0.0, 1.0]])))[:2]
        gray = small
    out = cv2.warpAffine(gray, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.astype(np.float32) / 255.0


def _grid(w: int, h: int, stride: int) -> tuple[int, int]:
    return -(-h // stride), -(-w // stride)


def _view_and_image(
    sample: Sample, view: View, w: int, h: int, rng: np.random.Generator | None, aug: AugmentConfig
) -> tuple[View, np.ndarray]:
    if rng is not None:
        view = view.then(augment.geometric(rng, w, h, aug))
    img = warp(sample.gray, view, w, h)
    if rng is not None:
        img = augment.photometric(rng, img, aug)
    return view, img


def frame_item(
    sample: Sample, cfg: NetConfig, stride: int, rng: np.random.Generator | None, aug: AugmentConfig
) -> Item:
    """A whole frame for the endpoint or knot network (augmented when ``rng`` is given)."""
    w, h = input_size(*sample.size, cfg.input_scale)
    fw, fh = sample.size
    view, img = _view_and_image(sample, View.window(0, 0, fw, fh, w, h), w, h, rng, aug)
    grid = _grid(w, h, stride)
    k = cfg.input_scale / stride  # cells per frame pixel
    ann = sample.annotation
    if cfg.role is Role.ENDPOINTS:
        pts = np.array([(e.x, e.y) for e in ann.endpoints if e.visible], dtype=np.float64).reshape(-1, 2)
        cells = heatmaps.to_cells(view.apply(pts), stride)
        t = heatmaps.encode(cells, np.zeros(len(cells), int), 1, grid, cfg.sigma_px * k)
    else:
        boxes = [view.box(kn.box) for kn in ann.knots]
        centres = np.array([((b[0] + b[2]) / 2, (b[1] + b[3]) / 2) for b in boxes]).reshape(-1, 2)
        sizes = np.array([((b[2] - b[0]) / stride, (b[3] - b[1]) / stride) for b in boxes]).reshape(-1, 2)
        classes = np.array([knot_class_index(kn.cls.value) for kn in ann.knots], dtype=int)
        sigma = np.maximum(cfg.sigma_px * k, 0.15 * sizes.min(axis=1)) if len(sizes) else np.zeros(0)
        t = heatmaps.encode(heatmaps.to_cells(centres, stride), classes, len(KNOT_CLASSES), grid, sigma, sizes)
    return Item(img[None], t, view, sample)


def knot_class_index(cls: str) -> int:
    """The channel of a knot class; a knot of another kind is learned as an overhand (the generic knot)."""
    return KNOT_CLASSES.index(cls) if cls in KNOT_CLASSES else 0


def crop_window(
    box: tuple[float, float, float, float], margin: float, rng: np.random.Generator | None = None
) -> tuple[float, float, float]:
    """The square crop ``(x0, y0, side)`` around a knot box grown by ``margin`` (jittered when ``rng``)."""
    x0, y0, x1, y1 = box
    side = max(x1 - x0, y1 - y0) * (1 + 2 * margin)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    if rng is not None:
        side *= float(rng.uniform(0.9, 1.15))
        cx += float(rng.uniform(-0.1, 0.1)) * side
        cy += float(rng.uniform(-0.1, 0.1)) * side
    side = max(side, 8.0)
    return cx - side / 2, cy - side / 2, side


def crop_view(window: tuple[float, float, float], size: int) -> View:
    x0, y0, side = window
    return View.window(x0, y0, side, side, size, size)


def crop_input(
    gray: np.ndarray, view: View, size: int, condition_in: tuple[float, float] | None = None, sigma_in: float = 1.0
) -> np.ndarray:
    """The cascade's input for one crop (C x size x size): gray, and for stage 2 the Gaussian at the first point
    (input pixels)."""
    img = warp(gray, view, size, size)
    if condition_in is None:
        return img[None]
    return np.stack([img, heatmaps.gaussian_channel((size, size), condition_in, sigma_in)])


def pull_units(sample: Sample) -> list[int]:
    """The knots of ``sample`` whose pull points are labelled (one cascade example each)."""
    return [i for i, k in enumerate(sample.annotation.knots) if k.pull_points is not None]


def pull_item(
    sample: Sample,
    knot: int,
    cfg: NetConfig,
    stage: int,
    stride: int,
    rng: np.random.Generator | None,
    aug: AugmentConfig,
) -> Item:
    """The crop of one knot for pull-point stage 1 (both points are targets) or stage 2 (conditioned on one
    point, the other is the target; which one is drawn in training, the first at validation)."""
    kn = sample.annotation.knots[knot]
    assert kn.pull_points is not None
    size = cfg.crop_px
    window = crop_window(kn.box, cfg.crop_margin, rng)
    view, img = _view_and_image(sample, crop_view(window, size), size, size, rng, aug)
    k = size / window[2] / stride
    pulls = np.array(kn.pull_points, dtype=np.float64)
    cond: tuple[float, float] | None = None
    if stage == 2:
        first = int(rng.integers(2)) if rng is not None else 0
        cond = (float(pulls[first, 0]), float(pulls[first, 1]))
        c_in = view.apply(np.array([cond]))[0]
        sigma_in = cfg.sigma_px * size / window[2]
        image = np.stack([img, heatmaps.gaussian_channel((size, size), (c_in[0], c_in[1]), sigma_in)])
        pulls = pulls[[1 - first]]
    else:
        image = img[None]
    cells = heatmaps.to_cells(view.apply(pulls), stride)
    t = heatmaps.encode(cells, np.zeros(len(cells), int), 1, _grid(size, size, stride), cfg.sigma_px * k)
    return Item(image, t, view, sample, knot=knot, condition_px=cond)


def collate(items: list[Item]) -> dict[str, Any]:
    """A batch of same-shaped items as tensors."""
    import torch

    return {
        "image": torch.from_numpy(np.stack([it.image for it in items])),
        "heatmap": torch.from_numpy(np.stack([it.targets.heatmap for it in items])),
        "offset": torch.from_numpy(np.stack([it.targets.offset for it in items])),
        "size": torch.from_numpy(np.stack([it.targets.size for it in items])),
        "mask": torch.from_numpy(np.stack([it.targets.mask for it in items])),
    }
