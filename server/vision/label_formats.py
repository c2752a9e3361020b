"""Label sets in and out as COCO and Label Studio JSON.

COCO: knots are boxes of category ``overhand``, ``figure8`` or ``other``, each with the keypoints
``pull_1, pull_2`` (v = 2 when given, all zero when not); an endpoint is an annotation of category ``endpoint``
with one keypoint ``end`` (v = 2 visible, 1 labelled but hidden) and a zero-size box at the point. Image-level
flags and where each image's labels came from ride in an ``sgtm`` object on the image.

Label Studio: one task per image; knots are ``rectanglelabels`` (``knot``), endpoints ``keypointlabels``
(``endpoint`` or ``endpoint_hidden``), pull points ``keypointlabels`` (``pull_1``, ``pull_2``) whose
``parentID`` is their box, the flags ``choices``; coordinates are percent of the image, as Label Studio keeps
them. Annotations are ``annotations``; suggestions are ``predictions``.

Coordinates are stored at 1/100 px, so export then import gives back the same documents.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from server.vision.annotation import PIXEL_DECIMALS, ImageAnnotation, KnotClass, validate_annotation

Format = Literal["coco", "labelstudio"]
FORMATS: tuple[str, ...] = ("coco", "labelstudio")
LabelSource = Literal["annotation", "suggestion"]
ENDPOINT_CATEGORY = 1
KNOT_CATEGORIES = {c.value: i for i, c in enumerate(KnotClass, start=2)}
POINT_SIZE_PCT = 0.5  # Label Studio's keypoint marker size (display only)


@dataclass(frozen=True)
class LabelledImage:
    """One image as the formats see it, with what was labelled on it (either may be None)."""

    id: int
    width: int
    height: int
    annotation: dict[str, Any] | None = None
    suggestion: dict[str, Any] | None = None
    meta: dict[str, Any] | None = None  # trial, frame and status, carried for the reader's information


@dataclass(frozen=True)
class ImportedLabels:
    """What an import file says of one image."""

    image_id: int
    annotation: ImageAnnotation | None
    suggestion: ImageAnnotation | None
    suggestion_source: str | None = None  # sim | model, when the file says


def _r(v: float) -> float:
    return round(float(v), PIXEL_DECIMALS)


def _exported(img: LabelledImage, suggestions: bool) -> tuple[dict[str, Any] | None, LabelSource | None]:
    if img.annotation is not None:
        return img.annotation, "annotation"
    if suggestions and img.suggestion is not None:
        return img.suggestion, "suggestion"
    return None, None


# ------------------------------------------------------------------------------------------------------- COCO
def to_coco(name: str, images: list[LabelledImage], suggestions: bool = False) -> dict[str, Any]:
    """A COCO keypoint/detection document of the set; with ``suggestions`` an image with no annotation carries
    its suggestion, marked ``sgtm.label_source: suggestion``."""
    cats: list[dict[str, Any]] = [
        {"id": ENDPOINT_CATEGORY, "name": "endpoint", "supercategory": "cable", "keypoints": ["end"], "skeleton": []}
    ]
    cats += [
        {"id": i, "name": c, "supercategory": "knot", "keypoints": ["pull_1", "pull_2"], "skeleton": [[1, 2]]}
        for c, i in KNOT_CATEGORIES.items()
    ]
    out_images, anns = [], []
    for img in images:
        doc, source = _exported(img, suggestions)
        flags = {k: bool((doc or {}).get(k, False)) for k in ("no_cable_visible", "unusable")}
        out_images.append(
            {
                "id": img.id,
                "file_name": f"{img.id}.png",
                "width": img.width,
                "height": img.height,
                "sgtm": {"label_source": source, **flags, **(img.meta or {})},
            }
        )
        if doc is None:
            continue
        for e in doc.get("endpoints", []):
            anns.append(
                {
                    "image_id": img.id,
                    "category_id": ENDPOINT_CATEGORY,
                    "keypoints": [e["x"], e["y"], 2 if e.get("visible", True) else 1],
                    "num_keypoints": 1,
                    "bbox": [e["x"], e["y"], 0.0, 0.0],
                    "area": 0.0,
                    "iscrowd": 0,
                }
            )
        for k in doc.get("knots", []):
            x0, y0, x1, y1 = k["box"]
            pulls = k.get("pull_points")
            kp = [v for p in pulls for v in (p[0], p[1], 2)] if pulls else [0.0, 0.0, 0, 0.0, 0.0, 0]
            anns.append(
                {
                    "image_id": img.id,
                    "category_id": KNOT_CATEGORIES[k["class"]],
                    "bbox": [x0, y0, _r(x1 - x0), _r(y1 - y0)],
                    "area": _r((x1 - x0) * (y1 - y0)),
                    "keypoints": kp,
                    "num_keypoints": 2 if pulls else 0,
                    "iscrowd": 0,
                }
            )
    for i, a in enumerate(anns, start=1):
        a["id"] = i
    return {
        "info": {"description": f"SGTM label set {name}", "version": "1"},
        "images": out_images,
        "categories": cats,
        "annotations": anns,
    }


def from_coco(data: Any) -> list[ImportedLabels]:
    """Documents from a COCO file; raises ValueError naming what is wrong (validation against the image size
    is the caller's, which knows the images). An image the file neither labels nor marks is left alone."""
    if not isinstance(data, dict) or not isinstance(data.get("images"), list):
        raise ValueError("a COCO file is an object with an 'images' list")
    try:
        return _from_coco(data)
    except (TypeError, AttributeError, KeyError, IndexError) as e:
        raise ValueError(f"not a COCO file this service reads ({type(e).__name__}: {e})") from e


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{where}: must be a number")
    return float(v)


def _from_coco(data: dict[str, Any]) -> list[ImportedLabels]:
    cats = {c.get("id"): c.get("name") for c in data.get("categories", []) if isinstance(c, dict)}
    per: dict[int, dict[str, Any]] = {}
    sources: dict[int, str | None] = {}
    kinds: dict[int, str | None] = {}
    for im in data["images"]:
        iid = _int(im, "id", "images[].id")
        extra = im.get("sgtm") or {}
        if not isinstance(extra, dict):
            raise ValueError(f"images[id={iid}].sgtm: must be an object")
        flags = {k: bool(extra.get(k, False)) for k in ("no_cable_visible", "unusable")}
        per[iid] = {"endpoints": [], "knots": [], **flags}
        sources[iid] = extra.get("label_source")
        kinds[iid] = extra.get("suggestion_source")
    for n, a in enumerate(data.get("annotations", [])):
        where = f"annotations[{n}]"
        iid = _int(a, "image_id", f"{where}.image_id")
        if iid not in per:
            raise ValueError(f"{where}.image_id: image {iid} is not in the file's images")
        if sources[iid] is None:
            sources[iid] = "annotation"  # labels on an image the file did not mark
        name = cats.get(a.get("category_id"))
        kp = list(a.get("keypoints") or [])
        if name == "endpoint":
            if len(kp) < 3:
                raise ValueError(f"{where}.keypoints: an endpoint needs [x, y, v]")
            x, y, v = (_num(c, f"{where}.keypoints") for c in kp[:3])
            if v:  # v = 0: not labelled
                per[iid]["endpoints"].append({"x": x, "y": y, "visible": v != 1})
        elif name in KNOT_CATEGORIES:
            raw = a.get("bbox")
            if not isinstance(raw, list) or len(raw) != 4:
                raise ValueError(f"{where}.bbox: a knot needs [x, y, w, h]")
            bx = [_num(c, f"{where}.bbox") for c in raw]
            knot: dict[str, Any] = {"box": [bx[0], bx[1], _r(bx[0] + bx[2]), _r(bx[1] + bx[3])], "class": name}
            if len(kp) >= 6 and kp[2] and kp[5]:
                k = [_num(c, f"{where}.keypoints") for c in kp[:6]]
                knot["pull_points"] = [[k[0], k[1]], [k[3], k[4]]]
            per[iid]["knots"].append(knot)
        else:
            raise ValueError(f"{where}.category_id: unknown category {a.get('category_id')!r}")
    return [_imported(iid, doc, sources[iid], kinds[iid]) for iid, doc in per.items()]


# ------------------------------------------------------------------------------------------------ Label Studio
def _pct(v: float, size: int) -> float:
    return float(v) / size * 100.0


def _px(pct: Any, size: int) -> float:
    return _r(float(pct) * size / 100.0)


def _ls_results(doc: dict[str, Any], w: int, h: int) -> list[dict[str, Any]]:
    base = {"to_name": "image", "original_width": w, "original_height": h, "image_rotation": 0}
    res: list[dict[str, Any]] = []
    for i, e in enumerate(doc.get("endpoints", [])):
        label = "endpoint" if e.get("visible", True) else "endpoint_hidden"
        value = {"x": _pct(e["x"], w), "y": _pct(e["y"], h), "width": POINT_SIZE_PCT, "keypointlabels": [label]}
        res.append({**base, "id": f"e{i}", "type": "keypointlabels", "from_name": "endpoint", "value": value})
    for i, k in enumerate(doc.get("knots", [])):
        x0, y0, x1, y1 = k["box"]
        value = {
            "x": _pct(x0, w),
            "y": _pct(y0, h),
            "width": _pct(x1 - x0, w),
            "height": _pct(y1 - y0, h),
            "rotation": 0,
            "rectanglelabels": [k["class"]],
        }
        res.append({**base, "id": f"k{i}", "type": "rectanglelabels", "from_name": "knot", "value": value})
        for j, p in enumerate(k.get("pull_points") or [], start=1):
            pv = {"x": _pct(p[0], w), "y": _pct(p[1], h), "width": POINT_SIZE_PCT, "keypointlabels": [f"pull_{j}"]}
            res.append(
                {
                    **base,
                    "id": f"k{i}p{j}",
                    "parentID": f"k{i}",
                    "type": "keypointlabels",
                    "from_name": "pull_point",
                    "value": pv,
                }
            )
    flags = [f for f in ("no_cable_visible", "unusable") if doc.get(f)]
    if flags:
        res.append({**base, "id": "flags", "type": "choices", "from_name": "flags", "value": {"choices": flags}})
    return res


def to_labelstudio(
    images: list[LabelledImage], suggestions: bool = False, url: str = "/api/images/{id}/image.png"
) -> list[dict[str, Any]]:
    """Label Studio tasks; with ``suggestions`` every image that has a suggestion carries it as a prediction."""
    tasks = []
    for img in images:
        task: dict[str, Any] = {
            "id": img.id,
            "data": {"image": url.format(id=img.id)},
            "meta": {"sgtm": {"width": img.width, "height": img.height, **(img.meta or {})}},
            "annotations": [],
            "predictions": [],
        }
        if img.annotation is not None:
            task["annotations"].append(
                {"result": _ls_results(img.annotation, img.width, img.height), "was_cancelled": False}
            )
        if suggestions and img.suggestion is not None:
            task["predictions"].append(
                {"model_version": "suggestion", "result": _ls_results(img.suggestion, img.width, img.height)}
            )
        tasks.append(task)
    return tasks


def _ls_doc(results: list[dict[str, Any]], w: int, h: int, where: str) -> dict[str, Any]:
    doc: dict[str, Any] = {"endpoints": [], "knots": [], "no_cable_visible": False, "unusable": False}
    boxes: dict[str, dict[str, Any]] = {}
    pulls: dict[str, dict[int, list[float]]] = {}
    for n, r in enumerate(results):
        at = f"{where}.result[{n}]"
        v = r.get("value") or {}
        kind = r.get("type")
        if kind == "rectanglelabels":
            x0, y0 = _px(v["x"], w), _px(v["y"], h)
            cls = (v.get("rectanglelabels") or ["other"])[0]
            box = {
                "box": [x0, y0, _r(x0 + float(v["width"]) * w / 100.0), _r(y0 + float(v["height"]) * h / 100.0)],
                "class": cls,
            }
            boxes[str(r.get("id"))] = box
            doc["knots"].append(box)
        elif kind == "keypointlabels":
            label = (v.get("keypointlabels") or [""])[0]
            pt = [_px(v["x"], w), _px(v["y"], h)]
            if label in ("endpoint", "endpoint_hidden"):
                doc["endpoints"].append({"x": pt[0], "y": pt[1], "visible": label == "endpoint"})
            elif label in ("pull_1", "pull_2"):
                pulls.setdefault(str(r.get("parentID")), {})[int(label[-1])] = pt
            else:
                raise ValueError(f"{at}: unknown keypoint label {label!r}")
        elif kind == "choices":
            for f in v.get("choices", []):
                if f not in ("no_cable_visible", "unusable"):
                    raise ValueError(f"{at}: unknown flag {f!r}")
                doc[f] = True
        else:
            raise ValueError(f"{at}: unknown result type {kind!r}")
    for parent, pts in pulls.items():
        if parent not in boxes or set(pts) != {1, 2}:
            raise ValueError(f"{where}: pull points need both pull_1 and pull_2 under a knot box (parentID)")
        boxes[parent]["pull_points"] = [pts[1], pts[2]]
    return doc


def from_labelstudio(data: Any, sizes: dict[int, tuple[int, int]]) -> list[ImportedLabels]:
    """Documents from Label Studio tasks; ``sizes`` gives each known image's (width, height), since Label Studio
    keeps percent coordinates. Tasks of unknown images raise ValueError."""
    if not isinstance(data, list):
        raise ValueError("a Label Studio file is a list of tasks")
    out = []
    for n, task in enumerate(data):
        where = f"tasks[{n}]"
        iid = _int(task, "id", f"{where}.id")
        if iid not in sizes:
            raise ValueError(f"{where}.id: image {iid} is not in this label set")
        w, h = sizes[iid]
        try:
            anns = [a for a in task.get("annotations") or [] if not a.get("was_cancelled")]
            preds = task.get("predictions") or []
            ann = _ls_doc(anns[-1]["result"], w, h, f"{where}.annotations") if anns else None
            sug = _ls_doc(preds[-1]["result"], w, h, f"{where}.predictions") if preds else None
            kind = (task.get("meta") or {}).get("sgtm", {}).get("suggestion_source") if sug is not None else None
        except (KeyError, TypeError, IndexError, AttributeError) as e:
            raise ValueError(f"{where}: not a Label Studio result ({type(e).__name__}: {e})") from e
        out.append(ImportedLabels(iid, _checked(ann, w, h), _checked(sug, w, h), kind))
    return out


# ---------------------------------------------------------------------------------------------------- shared
def _int(obj: Any, key: str, where: str) -> int:
    v = obj.get(key) if isinstance(obj, dict) else None
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"{where}: must be an integer")
    return v


def _checked(doc: dict[str, Any] | None, w: int, h: int) -> ImageAnnotation | None:
    return None if doc is None else validate_annotation(doc, w, h)


def _imported(iid: int, doc: dict[str, Any], source: str | None, kind: str | None) -> ImportedLabels:
    """Unchecked documents (COCO files carry sizes the caller checks against the stored image)."""
    parsed = ImageAnnotation.model_validate(doc)
    if source == "suggestion":
        return ImportedLabels(iid, None, parsed, kind)
    if source == "annotation":
        return ImportedLabels(iid, parsed, None)
    return ImportedLabels(iid, None, None)
