"""COCO and Label Studio: a document goes out and comes back the same, hidden endpoints, pull-point order,
flags and which images carry suggestions included; and the simulator's labels become a valid document."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from server.vision import label_formats as lf
from server.vision.annotation import from_sim_labels, validate_annotation

W, H = 640, 480
DOC = validate_annotation(
    {
        "endpoints": [{"x": 1.23, "y": 4.56, "visible": True}, {"x": 639.99, "y": 0, "visible": False}],
        "knots": [
            {"box": [10.01, 20.02, 333.33, 444.44], "class": "overhand", "pull_points": [[300.1, 400.2], [11, 21]]},
            {"box": [0, 0, 640, 480], "class": "other"},
        ],
        "no_cable_visible": False,
        "unusable": True,
    },
    W,
    H,
).to_doc()
SUGGESTION = validate_annotation({"endpoints": [{"x": 100, "y": 100}]}, W, H).to_doc()
IMAGES = [
    lf.LabelledImage(1, W, H, annotation=DOC, suggestion=SUGGESTION),
    lf.LabelledImage(2, W, H, suggestion=SUGGESTION),
    lf.LabelledImage(3, W, H),
]


def _back(parsed: list[lf.ImportedLabels]) -> dict[int, tuple]:
    return {
        p.image_id: (p.annotation.to_doc() if p.annotation else None, p.suggestion.to_doc() if p.suggestion else None)
        for p in parsed
    }


def test_coco_round_trip() -> None:
    data = lf.to_coco("s", IMAGES, suggestions=True)
    back = _back(lf.from_coco(data))
    assert back == {1: (DOC, None), 2: (None, SUGGESTION), 3: (None, None)}
    hidden = [a["keypoints"][2] for a in data["annotations"] if a["category_id"] == lf.ENDPOINT_CATEGORY]
    assert hidden == [2, 1, 2]
    assert _back(lf.from_coco(lf.to_coco("s", IMAGES))) == {1: (DOC, None), 2: (None, None), 3: (None, None)}


def test_labelstudio_round_trip() -> None:
    data = lf.to_labelstudio(IMAGES, suggestions=True)
    pulls = [r for r in data[0]["annotations"][0]["result"] if r.get("parentID")]
    assert [(r["parentID"], r["value"]["keypointlabels"]) for r in pulls] == [("k0", ["pull_1"]), ("k0", ["pull_2"])]
    back = _back(lf.from_labelstudio(data, {i.id: (W, H) for i in IMAGES}))
    assert back == {1: (DOC, SUGGESTION), 2: (None, SUGGESTION), 3: (None, None)}


def test_foreign_files_are_refused_with_a_reason() -> None:
    with pytest.raises(ValueError, match="image 9 is not in this label set"):
        lf.from_labelstudio([{"id": 9, "annotations": []}], {1: (W, H)})
    with pytest.raises(ValueError, match=r"annotations\[0\].image_id"):
        lf.from_coco({"images": [], "annotations": [{"image_id": 4, "category_id": 1}]})
    task = lf.to_labelstudio(IMAGES[:1])
    task[0]["annotations"][0]["result"] = [r for r in task[0]["annotations"][0]["result"] if r["id"] != "k0p2"]
    with pytest.raises(ValueError, match="pull_1 and pull_2"):
        lf.from_labelstudio(task, {1: (W, H)})


def test_sim_labels_become_a_suggestion() -> None:
    labels = {
        "endpoints": [
            {"px": [10.0, 20.0], "in_frame": True, "visible": False},
            {"px": [-5.0, 20.0], "in_frame": False, "visible": False},
        ],
        "knots": [
            {"box": [-3.0, 5.0, 50.0, 60.0], "class": "figure8", "pull_points": [[10, 10], [40, 50]]},
            {"box": [100.0, 100.0, 150.0, 150.0], "class": "overhand", "pull_points": [[10, 10], [140, 140]]},
        ],
        "cable_pixels": 1200,
    }
    doc = from_sim_labels(labels, W, H).to_doc()
    assert doc["endpoints"] == [{"x": 10.0, "y": 20.0, "visible": False}]  # the end outside the frame is left out
    assert doc["knots"][0]["box"] == [0.0, 5.0, 50.0, 60.0] and doc["knots"][0]["pull_points"] == [
        [10.0, 10.0],
        [40.0, 50.0],
    ]
    assert doc["knots"][1]["pull_points"] is None  # a pull point outside its box is dropped, not moved
    with pytest.raises(ValidationError):
        validate_annotation({**doc, "knots": [{**doc["knots"][1], "pull_points": [[10, 10], [140, 140]]}]}, W, H)
