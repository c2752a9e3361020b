"""The paper's result tables (SGTM 1.0, RSS 2022, Tables I–III; design/paper-and-anchors.md §8), the anchors the
benchmark prints beside our figures."""

from __future__ import annotations

from typing import Any

PAPER_TABLES: dict[str, Any] = {
    "tier0": {
        "trials": 12,
        "verified": (8, 12),
        "mean_actions": 4.33,
        "mean_time_to_verify_s": 266,
        "failures": {"A": 1, "B": 1, "C": 2, "D": 0, "E": 0},
    },
    "tier1": {
        "loose": {
            "trials": 6,
            "untangled": (4, 6),
            "verified_of_untangled": (1, 4),
            "mean_actions": 7.17,
            "mean_time_to_untangle_s": 154,
            "mean_time_to_verify_s": 270,
            "failures": {"A": 1, "B": 0, "C": 2, "D": 0, "E": 0, "F": 2},
        },
        "dense": {
            "trials": 6,
            "untangled": (4, 6),
            "verified_of_untangled": (2, 4),
            "mean_actions": 7.5,
            "mean_time_to_untangle_s": 139,
            "mean_time_to_verify_s": 527,
            "failures": {"A": 1, "B": 0, "C": 1, "D": 1, "E": 0, "F": 1},
        },
    },
    "tier2": {
        "loose": {
            "trials": 6,
            "untangle_1": (5, 6),
            "untangle_2": (3, 6),
            "verified_of_untangled": (0, 3),
            "mean_actions": 9.83,
            "mean_time_to_untangle_1_s": 71,
            "mean_time_to_untangle_2_s": 475,
            "mean_time_to_verify_s": None,
            "failures": {"A": 0, "B": 1, "C": 1, "D": 0, "E": 1, "F": 3},
        },
        "dense": {
            "trials": 6,
            "untangle_1": (5, 6),
            "untangle_2": (3, 6),
            "verified_of_untangled": (1, 3),
            "mean_actions": 10.17,
            "mean_time_to_untangle_1_s": 112,
            "mean_time_to_untangle_2_s": 670,
            "mean_time_to_verify_s": 1079,
            "failures": {"A": 1, "B": 1, "C": 1, "D": 1, "E": 1, "F": 0},
        },
    },
    # Overall anchors: T1 untangled 8/12, verified 3/12; T2 both knots 6/12, verified 1/12; T0 verified 8/12.
}
