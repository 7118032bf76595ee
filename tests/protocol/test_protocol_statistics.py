"""The protocol's statistics against hand computations: SR / DR with their ratio-estimator
intervals inside [0, 1], paired differences on the same scenes, and view ranges read from the
records."""

from __future__ import annotations

import pytest

from rgbgrasp_env.protocol.statistics import (
    Z975,
    excludes_zero,
    made_reconstruction_seconds,
    mover_difference,
    outcomes,
    paired_comparisons,
    paired_mean_difference,
    paired_proportion_difference,
    paired_ratio_difference,
    proportion_ci95,
    ratio_ci95,
    reconstruct_seconds,
    summarize,
    view_ranges,
    wilson_interval,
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


def test_wilson_interval_matches_published_values_and_stays_in_the_unit_interval():
    # Wilson's score interval for 9 of 10 and 0 of 10 (Newcombe 1998, Table I's method 3).
    assert wilson_interval(0.9, 10) == pytest.approx((0.5958, 0.9821), abs=1e-4)
    assert wilson_interval(0.0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert proportion_ci95(9, 10) == pytest.approx(wilson_interval(0.9, 10))
    assert proportion_ci95(0, 0) is None
    for rate in (0.0, 0.3, 1.0):
        for n in (0.01, 1, 2, 1000):
            lower, upper = wilson_interval(rate, n)
            assert 0.0 <= lower <= rate <= upper <= 1.0


def test_rates_and_intervals_match_a_hand_computation():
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
    # Ratio estimator over rounds: residuals 4 - 0.75 * 5 and 2 - 0.75 * 3 = +-0.25, so
    # var(R) = (0.25 / 4)^2 = 0.0039 and 0.75 * 0.25 / var = 48 effective trials, capped at the
    # 8 executed; Wilson's interval on 8 (1.96 / t(0.975, 1 dof))^2 of them.
    expected = wilson_interval(0.75, 8 * (Z975 / T975_ONE_DOF) ** 2)
    assert row["success_rate_ci95"] == pytest.approx(expected, abs=1e-4)
    assert 0.0 <= row["success_rate_ci95"][0] < 0.75 < row["success_rate_ci95"][1] <= 1.0
    assert row["depth_rmse_m"] == pytest.approx(0.02)
    assert row["reconstruct_s"] == pytest.approx(1.5) and row["detect_s"] == pytest.approx(0.3)
    assert ratio_ci95([1.0], [2.0]) is None
    # No spread over rounds: Wilson's interval on the trials themselves, t-shrunk.
    assert ratio_ci95([1.0, 1.0], [2.0, 2.0]) == pytest.approx(
        wilson_interval(0.5, 4 * (Z975 / T975_ONE_DOF) ** 2)
    )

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
    # SR 6/8 - 6/9: the MOVER of the two rates' own intervals with their rounds' correlation.
    sr_a, sr_b = ratio_ci95([4, 2], [5, 3]), ratio_ci95([3, 3], [5, 4])
    # Contributions (4 - 0.75 * 5) / 4 = 0.0625 and -0.0625; (3 - 6/9 * 5) / 4.5 = -0.0741 and
    # 0.0741: perfectly anti-correlated.
    expected = mover_difference(0.75, sr_a, 6 / 9, sr_b, -1.0)
    assert row["success_rate_diff"] == pytest.approx(0.75 - 6 / 9, abs=1e-4)
    assert row["success_rate_diff_ci95"] == pytest.approx(expected, abs=1e-4)
    # With correlation -1 the MOVER is the difference of the far ends: [l_a - u_b, u_a - l_b].
    assert expected == pytest.approx((sr_a[0] - sr_b[1], sr_a[1] - sr_b[0]))
    # DR 7/10 - 6/10.
    assert row["declutter_rate_diff"] == pytest.approx(0.1, abs=1e-4)
    lower, upper = row["declutter_rate_diff_ci95"]
    assert -1.0 <= lower < 0.1 < upper <= 1.0
    assert not excludes_zero(row["declutter_rate_diff_ci95"])
    diff, interval = paired_ratio_difference([(1, 2), (3, 4)], [(1, 2), (3, 4)])
    assert diff == 0.0 and interval[0] <= 0.0 <= interval[1]
    assert paired_ratio_difference([(1, 2)], [(0, 2)]) == (0.5, None)
    assert paired_ratio_difference([], []) == (None, None)
    with pytest.raises(ValueError, match="differ in number"):
        paired_ratio_difference([(1, 2)], [])


def test_paired_proportion_difference_uses_the_pairs_correlation():
    a = [1, 1, 0, 1, 1, 0, 1, 1, 1, 1]
    b = [1, 0, 0, 1, 0, 0, 1, 1, 0, 1]
    diff, (lower, upper) = paired_proportion_difference(a, b)
    assert diff == pytest.approx(0.3)
    # Positively correlated pairs (b succeeds only where a does) give a narrower interval than
    # the same rates would unpaired.
    _, (lower0, upper0) = paired_proportion_difference(a, list(reversed(b)))
    assert lower > lower0 and upper - lower < upper0 - lower0
    assert excludes_zero((lower, upper))
    assert paired_proportion_difference([], []) == (None, None)
    with pytest.raises(ValueError, match="differ in number"):
        paired_proportion_difference([1], [])


def test_paired_mean_difference_is_a_t_interval_on_the_differences():
    a, b = [7.0, 8.0, 9.5], [6.0, 8.5, 8.5]  # differences 1, -0.5, 1: mean 0.5, sd 0.866
    diff, (lower, upper) = paired_mean_difference(a, b)
    assert diff == pytest.approx(0.5)
    half = 4.302653 * (0.75**0.5) / 3**0.5  # t(0.975, 2 dof) * sd / sqrt(n)
    assert (lower, upper) == pytest.approx((0.5 - half, 0.5 + half), rel=1e-5)
    # Pairs that move together give a narrow interval whatever the spread across units.
    _, (lo, hi) = paired_mean_difference([1.0, 5.0, 9.0], [0.9, 4.9, 8.9])
    assert hi - lo < 1e-6 and lo == pytest.approx(0.1)
    assert paired_mean_difference([], []) == (None, None)
    assert paired_mean_difference([2.0], [1.5]) == (0.5, None)
    with pytest.raises(ValueError, match="differ in number"):
        paired_mean_difference([1.0], [])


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


def test_reused_reconstructions_have_no_reconstruction_time():
    made = {"reconstruct_s": 20.0, "cloud_s": 0.5}
    loaded = {"reconstruct_s": 0.1, "cloud_s": 0.5, "reconstruction_reused": 1.0}
    assert reconstruct_seconds(made) == pytest.approx(20.5)
    assert reconstruct_seconds(loaded) is None
    assert made_reconstruction_seconds([made, loaded]) == [pytest.approx(20.5)]
    assert made_reconstruction_seconds([loaded]) == []
