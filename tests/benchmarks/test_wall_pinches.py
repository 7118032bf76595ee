"""The wall-pinches study: its tables against hand-computed figures, and one real decision of a
logged pinch state under the rule, which the ground-truth oracle (whose surfaces are true) makes
as logged, and which a rerun does not make again."""

from __future__ import annotations

import json

import pytest

from benchmarks.decision.replays import RECORDS_FILE, read_records
from benchmarks.studies.wall_pinches import (
    CLEARANCE_M,
    DECISIONS_FILE,
    RULE_SUFFIX,
    by_chord,
    main,
    pinches_wall,
    rows,
)
from rgbgrasp_env.protocol.statistics import (
    paired_mean_difference,
    paired_proportion_difference,
    round4,
    round_interval,
)


def _line(variant: str, state: str, chord_mm: float | None, success: bool, **extra) -> dict:
    return {
        "variant": variant,
        "state": state,
        "width": None if chord_mm is None else chord_mm / 1000 + 2 * CLEARANCE_M,
        "outcome": "success" if success else "failure",
        "failure_reason": "" if success else "approach_collision",
        "grasp_pose": [chord_mm],
        "depth_rmse_m": 0.006,
        **extra,
    }


def test_by_chord_splits_walls_from_solid_parts_per_group():
    records = [
        _line("rgbgrasp", "a", 6.0, False),
        _line("rgbgrasp-seed-1", "a", 13.9, True),
        _line("rgbgrasp-seed-2", "b", 14.5, True),  # just over the bound: a solid part
        _line("rgbgrasp", "c", None, False),  # no grasp: in neither
        _line("gt-depth", "a", 7.0, True),
        _line("rgbgrasp-seed-2" + RULE_SUFFIX, "a", 30.0, True),
    ]
    assert pinches_wall(records[1]) and not pinches_wall(records[2])
    table = {(r["variants"], r["chord"][:1]): r for r in by_chord(records)}
    walls = table[("rgbgrasp (5 draws, no floor)", "<")]
    assert (walls["decisions"], walls["successes"], walls["failed_approach_collision"]) == (2, 1, 1)
    assert table[("rgbgrasp (5 draws, no floor)", ">")]["success_rate"] == 1.0
    assert table[("gt-depth", "<")]["decisions"] == 1
    assert table[("rgbgrasp-seed-2" + RULE_SUFFIX, ">")]["decisions"] == 1
    assert ("rgbd-fused", "<") not in table


def test_rows_compare_a_draw_on_its_pinch_states_and_over_its_pool():
    draw, rule = "rgbgrasp-seed-1", "rgbgrasp-seed-1" + RULE_SUFFIX
    records = [
        _line(draw, "a", 6.0, False),
        _line(draw, "b", 8.0, True),
        _line(draw, "c", 9.0, False),
        _line(draw, "d", 30.0, True),  # no pinch: not decided again
    ]
    decided = [
        _line(rule, "a", 25.0, True),
        _line(rule, "b", 8.0, True),  # the same grasp (a cell-wide chord passed the rule)
        _line(rule, "c", 31.0, True, depth_rmse_m=0.007),  # another fit
    ]
    (row,) = rows(records, decided, [draw])
    assert (row["draw"], row["rule_variant"], row["decided_again"]) == (
        draw,
        rule,
        "the pinch states",
    )
    assert (row["pinch_states"], row["same_fit"], row["same_grasp"]) == (3, 2, 1)
    assert (row["default_successes"], row["rule_successes"]) == (1, 3)
    diff, interval = paired_proportion_difference([True] * 3, [False, True, False])
    assert row["difference"] == round4(diff) and row["difference_ci95"] == round_interval(interval)
    assert row["pool_difference"] == round4(2 / 4) and row["pool_states"] == 4
    assert row["other_states"] is None
    # A second draw that gained nothing: pooled, each state's success averaged over both.
    other, other_rule = "rgbgrasp-seed-2", "rgbgrasp-seed-2" + RULE_SUFFIX
    records += [_line(other, s, 6.0 if s == "a" else 30.0, True) for s in "abcd"]
    decided.append(_line(other_rule, "a", 25.0, True))
    *per_draw, pooled = rows(records, decided, [draw, other])
    assert [r["draw"] for r in per_draw] == [draw, other]
    assert per_draw[1]["pool_difference"] == 0.0
    diff, interval = paired_mean_difference([1, 1, 1, 1], [0.5, 1, 0.5, 1])
    assert (pooled["draw"], pooled["pool_states"]) == ("pooled over 2 draws", 4)
    assert pooled["pool_difference"] == round4(diff) == 0.25
    assert pooled["pool_difference_ci95"] == round_interval(interval)


@pytest.mark.skipif(not RECORDS_FILE.is_file(), reason="no decision benchmark records")
@pytest.mark.slow
def test_one_real_pinch_state_decided_again_and_not_twice(tmp_path, capsys):
    logged = next(x for x in read_records(RECORDS_FILE, ["gt-depth"]) if pinches_wall(x))
    args = ["--draws", "gt-depth", "--limit", "1", "--workers", "1", "--out", str(tmp_path)]
    main(args)
    (line,) = [json.loads(t) for t in (tmp_path / DECISIONS_FILE).read_text().splitlines()]
    assert (line["variant"], line["state"]) == ("gt-depth" + RULE_SUFFIX, logged["state"])
    # The oracle's surfaces are true: the rule leaves its wall pinch as it was.
    for field in ("grasp_pose", "width", "outcome", "failure_reason", "depth_rmse_m"):
        assert line[field] == logged[field], field
    result = json.loads((tmp_path / "wall_pinches.json").read_text())
    assert set(result) == {"command", "machine", "date", "rows"}
    by_draw = {r["draw"]: r for r in result["rows"]}
    assert by_draw["gt-depth"]["pinch_states"] == 1 and by_draw["gt-depth"]["same_grasp"] == 1
    capsys.readouterr()
    main(args)
    assert "1 decisions held, 0 to make" in capsys.readouterr().out
