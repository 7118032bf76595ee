"""reconstruction_speed's summary: per code and thread count, against the reference on the same
scenes (ratios of the means, the depth RMSE as a paired difference)."""

from __future__ import annotations

import pytest

from benchmarks.speed.reconstruction_speed import summary_rows


def _scene(code, threads, seed, train_s, rmse):
    return {
        "code": code,
        "threads": threads,
        "scene": "pile",
        "materials": "mixed",
        "seed": seed,
        "train_s": train_s,
        "depth_rmse_m": rmse,
    }


def test_summary_sets_each_code_against_the_reference_on_the_same_scenes():
    scenes = [
        _scene("abc1234", 1, 0, 40.0, 0.008),
        _scene("abc1234", 1, 1, 44.0, 0.010),
        _scene("working tree", 1, 0, 30.0, 0.0085),
        _scene("working tree", 1, 1, 33.0, 0.0105),
        _scene("working tree", 2, 0, 20.0, 0.0085),  # no reference at two threads
    ]
    rows = summary_rows(scenes, "abc1234", 300)
    assert [(r["code"], r["threads"]) for r in rows] == [
        ("abc1234", 1),
        ("working tree", 1),
        ("working tree", 2),
    ]
    ref, mine, alone = rows
    assert "depth_rmse_diff_m" not in ref and "train_s_vs_reference" not in alone
    assert mine["train_s_vs_reference"] == pytest.approx(31.5 / 42.0, abs=1e-4)
    assert mine["depth_rmse_diff_m"] == pytest.approx(0.0005)
    lower, upper = mine["depth_rmse_diff_ci95"]
    assert lower == pytest.approx(0.0005, abs=1e-6) and upper == pytest.approx(0.0005, abs=1e-6)
    assert mine["scenes"] == 2 and mine["steps"] == 300
