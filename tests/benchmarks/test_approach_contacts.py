"""The approach-contacts study: its table against hand-computed figures, and one real replay of
a logged approach collision that fails as logged, touches something, and is not run again."""

from __future__ import annotations

import json

import pytest

from benchmarks.decision.replays import RECORDS_FILE, read_records
from benchmarks.studies.approach_contacts import REPLAYS_FILE, main, on_pad, rows
from rgbgrasp_env.protocol.statistics import proportion_ci95, round_interval


def _touch(obj: str, y_mm: float, z_mm: float, pushed: float = 0.002) -> dict:
    return {
        "hand_geom": "finger",
        "object": obj,
        "distance_m": -1e-5,
        "point_tcp_mm": [8.8, y_mm, z_mm],
        "remaining_m": 0.01,
        "pushed_m": pushed,
    }


def _line(variant: str, touch: dict | None, matches: bool = True, width: float = 0.04) -> dict:
    return {
        "variant": variant,
        "state": "s",
        "width": width,
        "target": "bowl",
        "near": None if touch is None else {**touch, "remaining_m": 0.02},
        "touch": touch,
        "matches": matches,
    }


def test_rows_group_the_default_draws_and_leave_mismatches_out():
    lines = [
        _line("rgbgrasp", _touch("bowl", 20.5, 4.0, pushed=0.004)),  # pad, tips, the target
        _line("rgbgrasp-seed-1", _touch("bowl", -20.0, -10.0)),  # pad, not the tips
        _line("rgbgrasp-seed-2", _touch("cup", 35.0, 2.0)),  # the outer face of a finger
        _line("rgbgrasp-rerun", _touch("bowl", 20.0, 1.0), matches=False),
        _line("gt-depth", _touch("bowl", 18.0, -1.0)),  # 2 mm from the pad: not on it
    ]
    assert on_pad(lines[0]) and not on_pad(lines[2]) and not on_pad(lines[4])
    table = {r["variants"]: r for r in rows(lines)}
    assert set(table) == {"rgbgrasp (5 draws, no floor)", "gt-depth"}
    draws = table["rgbgrasp (5 draws, no floor)"]
    assert (draws["collisions"], draws["mismatches"]) == (3, 1)
    assert draws["target_share"] == pytest.approx(2 / 3, abs=1e-4)
    assert draws["target_share_ci95"] == round_interval(proportion_ci95(2, 3))
    assert draws["pad_share"] == pytest.approx(2 / 3, abs=1e-4)
    assert draws["tips_share"] == pytest.approx(2 / 3, abs=1e-4)
    assert draws["pushed_median_m"] == 0.002
    assert (draws["near_remaining_median_m"], draws["touch_remaining_median_m"]) == (0.02, 0.01)
    assert table["gt-depth"]["pad_share"] == 0.0 and table["gt-depth"]["target_share"] == 1.0


@pytest.mark.skipif(not RECORDS_FILE.is_file(), reason="no decision benchmark records")
@pytest.mark.slow
def test_one_real_replay_fails_as_logged_with_a_touch_and_resumes(tmp_path, capsys):
    record = next(
        x
        for x in read_records(RECORDS_FILE, ["gt-depth"])
        if x["failure_reason"] == "approach_collision"
    )
    args = ["--variants", "gt-depth", "--limit", "1", "--out", str(tmp_path)]
    main(args)
    log = tmp_path / REPLAYS_FILE
    (line,) = [json.loads(t) for t in log.read_text().splitlines()]
    assert (line["variant"], line["state"]) == (record["variant"], record["state"])
    assert line["matches"] and line["replayed"]["failure_reason"] == "approach_collision"
    touch = line["touch"]
    assert touch is not None and touch["distance_m"] <= 0.0
    assert line["near"]["remaining_m"] >= touch["remaining_m"] >= 0.0
    result = json.loads((tmp_path / "approach_contacts.json").read_text())
    assert set(result) == {"command", "machine", "date", "rows"}
    assert result["rows"][0]["collisions"] == 1
    capsys.readouterr()
    main(args)
    assert "1 replays held, 0 to run" in capsys.readouterr().out
