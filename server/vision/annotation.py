"""The labelling document of one camera image: endpoints, knot boxes with their class and ordered pull points,
and image-level flags. Coordinates are image pixels (x right, y down). ``validate_annotation`` checks a
document against its image and names the offending field; ``from_sim_labels`` turns the simulator's
``labels.json`` ground truth into a document (a labeller's suggestion)."""

from __future__ import annotations

import enum
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

PIXEL_DECIMALS = 2  # stored coordinates are rounded to 1/100 px, so format round trips are exact


class KnotClass(enum.StrEnum):
    OVERHAND = "overhand"
    FIGURE8 = "figure8"
    OTHER = "other"


Px = Annotated[float, Field(allow_inf_nan=False)]


def _size(info: ValidationInfo) -> tuple[float, float] | None:
    ctx = info.context or {}
    return (ctx["width"], ctx["height"]) if "width" in ctx and "height" in ctx else None


def _rounded(v: float) -> float:
    return round(float(v), PIXEL_DECIMALS)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class EndpointLabel(_Strict):
    """A cable end; ``visible`` false: under a gripper or another strand, and ``x, y`` is the best guess."""

    x: Px
    y: Px
    visible: bool = True

    @model_validator(mode="after")
    def _inside(self, info: ValidationInfo) -> EndpointLabel:
        self.x, self.y = _rounded(self.x), _rounded(self.y)  # checked as stored
        size = _size(info)
        if size is not None and not (0 <= self.x <= size[0] and 0 <= self.y <= size[1]):
            raise ValueError(f"({self.x:g}, {self.y:g}) lies outside the {size[0]:g} x {size[1]:g} image")
        return self


class KnotLabel(_Strict):
    """A knot: box ``[x0, y0, x1, y1]``, its class, and optionally the ordered pull points of dual-cage
    separation (the first is what the paper's first cascade network predicts); both lie inside the box."""

    box: tuple[Px, Px, Px, Px]
    cls: KnotClass = Field(alias="class")
    pull_points: tuple[tuple[Px, Px], tuple[Px, Px]] | None = None

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, populate_by_name=True)

    @field_validator("box")
    @classmethod
    def _box(cls, box: tuple[float, float, float, float], info: ValidationInfo) -> tuple[float, ...]:
        x0, y0, x1, y1 = rounded = tuple(_rounded(v) for v in box)  # checked as stored
        if x1 <= x0 or y1 <= y0:
            raise ValueError("x1 must exceed x0 and y1 must exceed y0")
        size = _size(info)
        if size is not None and (x0 < 0 or y0 < 0 or x1 > size[0] or y1 > size[1]):
            raise ValueError(f"{list(rounded)} extends outside the {size[0]:g} x {size[1]:g} image")
        return rounded

    @field_validator("pull_points")
    @classmethod
    def _pulls_inside(
        cls, pulls: tuple[tuple[float, float], tuple[float, float]] | None, info: ValidationInfo
    ) -> tuple[tuple[float, float], tuple[float, float]] | None:
        box = info.data.get("box")
        if pulls is None or box is None:  # no box: its own error is reported
            return pulls
        x0, y0, x1, y1 = box
        a, b = pulls
        rounded = (_rounded(a[0]), _rounded(a[1])), (_rounded(b[0]), _rounded(b[1]))
        for i, (x, y) in enumerate(rounded, start=1):
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                raise ValueError(f"pull point {i} ({x:g}, {y:g}) lies outside its box {list(box)}")
        return rounded


class ImageAnnotation(_Strict):
    """Everything labelled on one image."""

    endpoints: list[EndpointLabel] = Field(default_factory=list, max_length=16)
    knots: list[KnotLabel] = Field(default_factory=list, max_length=32)
    no_cable_visible: bool = False
    unusable: bool = False  # blur, or the cable off the table

    def to_doc(self) -> dict[str, Any]:
        """The JSON document as stored and served (knot class under ``class``)."""
        return self.model_dump(mode="json", by_alias=True)


def validate_annotation(doc: Any, width: int, height: int) -> ImageAnnotation:
    """The document checked against a ``width`` x ``height`` image; raises pydantic's ValidationError, whose
    locations name the field (``knots.0.pull_points``)."""
    return ImageAnnotation.model_validate(doc, context={"width": width, "height": height})


def _clip(v: float, hi: float) -> float:
    return min(max(float(v), 0.0), float(hi))


def from_sim_labels(labels: dict[str, Any], width: int, height: int) -> ImageAnnotation:
    """The simulator's ground truth of a frame (``labels.json``) as a document: ends outside the frame are left
    out, boxes are clipped to the image, and pull points outside their box are dropped."""
    eps = [
        EndpointLabel(x=e["px"][0], y=e["px"][1], visible=bool(e.get("visible", True)))
        for e in labels.get("endpoints", [])
        if e.get("in_frame", True) and 0 <= _rounded(e["px"][0]) <= width and 0 <= _rounded(e["px"][1]) <= height
    ]
    knots = []
    for k in labels.get("knots", []):
        x0, y0, x1, y1 = (_rounded(_clip(k["box"][i], width if i % 2 == 0 else height)) for i in range(4))
        if x1 <= x0 or y1 <= y0:
            continue  # the knot lies outside the frame (or is a sliver of it)
        pulls = k.get("pull_points")
        inside = (
            pulls is not None
            and len(pulls) == 2
            and all(x0 <= _rounded(p[0]) <= x1 and y0 <= _rounded(p[1]) <= y1 for p in pulls)
        )
        cls = k.get("class", "other")
        knots.append(
            KnotLabel(
                box=(x0, y0, x1, y1),
                cls=KnotClass(cls) if cls in KnotClass.__members__.values() else KnotClass.OTHER,
                pull_points=((pulls[0][0], pulls[0][1]), (pulls[1][0], pulls[1][1])) if inside else None,
            )
        )
    doc = {
        "endpoints": [e.model_dump() for e in eps],
        "knots": [k.model_dump(by_alias=True) for k in knots],
        "no_cable_visible": int(labels.get("cable_pixels", 1)) == 0,
    }
    return validate_annotation(doc, width, height)
