"""A camera frame with perception drawn on it: endpoints, knot boxes with class and score, ordered pull points,
visual traces with their stops and grasps, and the stop condition's crop and decision. Inputs are the event dicts
the trial logs."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

ENDPOINT = (60, 220, 60)  # BGR
KNOT = (40, 80, 240)
PULL = (240, 160, 30)
TRACE = (220, 60, 220)
CROP = (30, 200, 230)
TEXT = (255, 255, 255)


def _pt(p) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))


def _label(img: np.ndarray, text: str, org: tuple[int, int], colour: tuple[int, int, int]) -> None:
    x, y = org
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    y = max(h + 2, y)
    cv2.rectangle(img, (x, y - h - 3), (x + w + 2, y + 2), colour, -1)
    cv2.putText(img, text, (x + 1, y - 1), cv2.FONT_HERSHEY_SIMPLEX, 0.5, TEXT, 1, cv2.LINE_AA)


def draw(gray: np.ndarray, perceived: dict[str, Any] | None = None, stop: dict[str, Any] | None = None) -> np.ndarray:
    """BGR image of ``gray`` with a ``perceived`` event's detections and a ``stop_checked`` event's decision."""
    img = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR) if gray.ndim == 2 else gray.copy()
    if perceived:
        for tr in perceived.get("traces", []):
            if len(tr.get("path", [])) >= 2:
                cv2.polylines(
                    img, [np.round(np.asarray(tr["path"], dtype=float)).astype(np.int32)], False, TRACE, 2, cv2.LINE_AA
                )
            if tr.get("stop_px") and tr.get("grasp_px"):
                cv2.circle(img, _pt(tr["stop_px"]), 6, TRACE, 2, cv2.LINE_AA)
                cv2.drawMarker(img, _pt(tr["grasp_px"]), TRACE, cv2.MARKER_CROSS, 12, 2)
                d = np.asarray(tr.get("direction", [0, 0]), dtype=float)
                if np.linalg.norm(d) > 0:
                    tip = np.asarray(tr["grasp_px"], dtype=float) + 40 * d / np.linalg.norm(d)
                    cv2.arrowedLine(img, _pt(tr["grasp_px"]), _pt(tip), TRACE, 2, cv2.LINE_AA, tipLength=0.3)
        for k in perceived.get("knots", []):
            u0, v0, u1, v1 = (round(x) for x in k["box"])
            cv2.rectangle(img, (u0, v0), (u1, v1), KNOT, 2)
            _label(img, f"{k.get('class', 'knot')} {float(k.get('score', 0)):.2f}", (u0, v0 - 2), KNOT)
            for i, p in enumerate(k.get("pull_points", [])[:2]):
                cv2.circle(img, _pt(p), 7, PULL, -1, cv2.LINE_AA)
                cv2.putText(
                    img,
                    str(i + 1),
                    (_pt(p)[0] - 4, _pt(p)[1] + 5),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.45,
                    (0, 0, 0),
                    1,
                    cv2.LINE_AA,
                )
            if len(k.get("pull_points", [])) >= 2:
                cv2.line(img, _pt(k["pull_points"][0]), _pt(k["pull_points"][1]), PULL, 1, cv2.LINE_AA)
        for e in perceived.get("endpoints", []):
            c = _pt(e["px"])
            cv2.circle(img, c, 9, ENDPOINT, 2, cv2.LINE_AA)
            _label(img, f"end {float(e.get('score', 0)):.2f}", (c[0] + 10, c[1] - 10), ENDPOINT)
    if stop:
        res = stop.get("result", {})
        corners = np.asarray(stop.get("crop", {}).get("corners_px", []), dtype=float)
        if corners.shape == (8, 2) and np.isfinite(corners).all():
            hull = cv2.convexHull(np.round(corners).astype(np.int32))
            colour = KNOT if res.get("decision") == "knot" else CROP
            cv2.polylines(img, [hull], True, colour, 2, cv2.LINE_AA)
        _label(
            img,
            f"stop condition: {res.get('decision', '?')} ({res.get('n_points', 0)} pts, "
            f"{float(stop.get('remaining_m', 0)):.2f} m left)",
            (8, 22),
            (90, 90, 90),
        )
    return img
