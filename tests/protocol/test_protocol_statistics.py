"""The protocol's statistics against hand computations: SR / DR with their ratio-estimator
half-widths, paired differences on the same scenes, and view ranges read from the records."""

from __future__ import annotations

import pytest

from rgbgrasp_env.protocol.statistics import (
    outcomes,
    paired_comparisons,
    paired_ratio_difference,
    ratio_ci95,
    summarize,
    view_ranges,
)

T975_ONE_DOF = 12.7062
"""97.5 % quantile of Student's t with one degree of freedom (two rounds), from the tables."""


def round_line(method, index, objects, removed, attempts, successes, trajectory="approach"):
    return {
        "method": method,
        "scene": "pile",
        "materials": "mixed",
        "trajectory": trajectory,
        "round": index,
        "seed": index,
        "objects": objects,
        "removed": removed,
        "attempts": attempts,
        "successes": successes,
    }


def decision(method, index, outcome, rmse, detect_s, attempt=0, reason=""):
    return {
        **round_line(method, index, 0, 0, 0, 0),
        "attempt": attempt,
        "outcome": outcome,
        "failure_reason": reason,
        "depth_rmse_m": rmse,
        "timing": {"reconstruct_s": 1.0, "cloud_s": 0.5, "detect_s": detect_s},
    }


def test_rates_and_half_widths_match_a_hand_computation():
    rounds = [round_line("m", 0, 5, 4, 5, 4), round_line("m", 1, 5, 2, 3, 2)]
    attempts = [
        decision("m", 0, "success", 0.010, 0.2),
        decision("m", 0, "failure", 0.030, 0.4, attempt=1, reason="nothing_grasped"),
        decision("m", 1, "no_grasp", 0.020, 0.3),
    ]
    (row,) = summarize(rounds, attempts)
    # SR = (4 + 2) / (5 + 3); DR = (4 + 2) / (5 + 5).
    assert row["rounds"] == 2 and row["attempts"] == 8
    assert row["success_rate"] == 0.75 and row["declutter_rate"] == 0.6
    # Ratio-estimator CI over rounds: residuals 4 - 0.75 * 5 and 2 - 0.75 * 3 = +-0.25,
    # se = sqrt(0.125 / (2 * 1)) / 4 = 0.0625, CI95 = t(0.975, 1 degree of freedom) * se.
    assert row["success_rate_ci95"] == pytest.approx(T975_ONE_DOF * 0.0625, abs=1e-4)
    assert row["depth_rmse_m"] == pytest.approx(0.02)
    assert row["reconstruct_s"] == pytest.approx(1.5) and row["detect_s"] == pytest.approx(0.3)
    assert ratio_ci95([1.0], [2.0]) is None
    assert ratio_ci95([1.0, 1.0], [2.0, 2.0]) == pytest.approx(0.0)

    first, later = outcomes(attempts)
    assert (first["decisions"], first["count"]) == ("first", 2)
    assert first["success"] == 0.5 and first["no_grasp"] == 0.5
    assert (later["decisions"], later["count"]) == ("later", 1)
    assert later["nothing_grasped"] == 1.0 and later["success"] == 0.0


def test_paired_differences_match_a_hand_computation():
    # rgbgrasp played seeds 0-2, the baseline 0-1: only the shared scenes count.
    rounds = [
        round_line("rgbgrasp", 0, 5, 4, 5, 4),
        round_line("rgbgrasp", 1, 5, 3, 3, 2),
        round_line("rgbgrasp", 2, 5, 5, 5, 5),
        round_line("rgbd-fused", 0, 5, 3, 5, 3),
        round_line("rgbd-fused", 1, 5, 3, 4, 3),
    ]
    (row,) = paired_comparisons(rounds)
    assert (row["a_method"], row["b_method"], row["paired_rounds"]) == ("rgbgrasp", "rgbd-fused", 2)
    # SR 6/8 - 6/9; contributions (4 - 0.75 * 5) / 4 - (3 - 6/9 * 5) / 4.5 = 0.13657 and its
    # negative, so se = sqrt(2 * 0.13657^2 / 2) = 0.13657.
    assert row["success_rate_diff"] == pytest.approx(0.75 - 6 / 9, abs=1e-4)
    assert row["success_rate_diff_ci95"] == pytest.approx(T975_ONE_DOF * 0.136574, abs=1e-4)
    # DR 7/10 - 6/10; contributions (4 - 3.5) / 5 - (3 - 3) / 5 = 0.1 and -0.1.
    assert row["declutter_rate_diff"] == pytest.approx(0.1, abs=1e-4)
    assert row["declutter_rate_diff_ci95"] == pytest.approx(T975_ONE_DOF * 0.1, abs=1e-4)
    assert paired_ratio_difference([(1, 2), (3, 4)], [(1, 2), (3, 4)]) == (0.0, 0.0)
    assert paired_ratio_difference([(1, 2)], [(0, 2)]) == (0.5, None)
    assert paired_ratio_difference([], []) == (None, None)
    with pytest.raises(ValueError, match="differ in number"):
        paired_ratio_difference([(1, 2)], [])


def circular_rounds(degrees, recorded=True, method="instant-ngp"):
    out = []
    for d in degrees:
        for i in range(2):
            line = round_line(method, i, 5, 5 - i, 5, 5 - i, trajectory=f"circular-{d:g}")
            if recorded:
                line["view_range_deg"] = float(d)
            out.append(line)
    return out


def test_view_ranges_come_from_the_records_and_any_circular_range_is_paired():
    rounds = circular_rounds((22.5, 90, 360)) + circular_rounds((180,), recorded=False)
    user = round_line("instant-ngp", 0, 5, 5, 5, 5, trajectory="user-0123456789")
    user["view_range_deg"] = 57.3
    approach = round_line("instant-ngp", 0, 5, 5, 5, 5)  # logged before the field: from the name
    degrees = view_ranges([*rounds, user, approach])
    assert degrees == {
        "circular-22.5": 22.5,
        "circular-90": 90.0,
        "circular-360": 360.0,
        "circular-180": 180.0,
        "user-0123456789": 57.3,
        "approach": 90.0,
    }
    assert view_ranges([{**user, "view_range_deg": None}]) == {"user-0123456789": None}
    rows = paired_comparisons([*rounds, user, approach], reference="rgbgrasp")
    # Every circular range against the widest, narrowest first; the user's poses and the
    # approach are not circular view ranges.
    assert [(r["a_trajectory"], r["b_trajectory"]) for r in rows] == [
        ("circular-22.5", "circular-360"),
        ("circular-90", "circular-360"),
        ("circular-180", "circular-360"),
    ]
    assert all(r["success_rate_diff"] == 0.0 and r["paired_rounds"] == 2 for r in rows)
