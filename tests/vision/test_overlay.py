"""The frame overlay draws what the events logged: the visual trace's path and the stop condition's crop."""

import numpy as np

from server.vision import overlay


def _coloured(img: np.ndarray, bgr: tuple[int, int, int]) -> np.ndarray:
    return np.all(np.abs(img.astype(int) - np.array(bgr)) < 40, axis=-1)


def test_the_trace_path_and_the_stop_crop_are_drawn() -> None:
    gray = np.zeros((200, 300), np.uint8)
    perceived = {
        "endpoints": [],
        "knots": [],
        "traces": [
            {
                "path": [[20, 160], [120, 160], [120, 60]],
                "stop_px": [120, 60],
                "grasp_px": [120, 80],
                "direction": [0, -1],
            }
        ],
    }
    corners = [[200 + 40 * (i >> 2 & 1), 50 + 60 * (i >> 1 & 1) + 2 * (i & 1)] for i in range(8)]
    stop = {
        "result": {"decision": "straight", "n_points": 12},
        "remaining_m": 1.2,
        "crop": {"corners_px": corners, "corners_m": []},
    }
    img = overlay.draw(gray, perceived, stop)
    trace = _coloured(img, overlay.TRACE)
    assert trace[158:163, 60].any() and trace[120, 118:123].any()  # along both legs of the path
    crop = _coloured(img, overlay.CROP)
    assert crop[80, 200] and crop[80, 240] and not crop[80, 220]  # the outline, not filled
    knotted = overlay.draw(gray, None, {**stop, "result": {"decision": "knot"}})
    assert _coloured(knotted, overlay.KNOT)[80, 200]


def test_a_crop_without_pixels_is_skipped() -> None:
    img = overlay.draw(np.zeros((50, 50), np.uint8), None, {"result": {"decision": "straight"}, "crop": {}})
    assert img.shape == (50, 50, 3)
