"""The grasp-disturbance study: its tables against hand-computed figures, and one real replay of
a logged decision that ends as logged and is not run again on a rerun."""

from __future__ import annotations

import json

import pytest

from benchmarks.decision.replays import RECORDS_FILE, read_records
from benchmarks.studies.grasp_disturbance import REPLAYS_FILE, disturbance, hardness, main
from rgbgrasp_env.protocol.statistics import proportion_ci95, round_interval


def _moved(distance: float, lost: bool = False) -> dict:
    return {"name": "x", "distance_m": distance, "rotation_deg": 0.0, "lost": lost}


def _line(outcome: str, moved: list[dict], matches: bool = True, scene: str = "pile") -> dict:
    return {
        "variant": "rgbgrasp",
        "state": "s",
        "scene": scene,
        "materials": "mixed",
        "grasp_pose": [0.4, 0, 0.05, 1, 0, 0, 0],
        "attempt": 1,
        "source_method": "rgbgrasp",
        "logged": {"outcome": outcome},
        "replayed": {"outcome": outcome if matches else "success"},
        "matches": matches,
        "moved": moved,
        "wall_s": 2.0,
        "machine": "m",
    }


def test_disturbance_rows_by_outcome_leave_mismatches_out():
    lines = [
        _line("failure", [_moved(0.05, lost=True), _moved(0.02), _moved(0.004)]),
        _line("failure", []),
        _line("failure", [_moved(0.3)], matches=False),
        _line("success", [_moved(0.008)]),
        _line("failure", [_moved(0.012)], scene="packed"),
    ]
    rows = {(r["scene"], r["outcome"]): r for r in disturbance(lines)}
    assert set(rows) == {
        ("pile", "failure"),
        ("pile", "success"),
        ("packed", "failure"),
        ("all", "failure"),
        ("all", "success"),
    }
    failed = rows[("pile", "failure")]
    assert failed["table"] == "disturbance" and failed["variant"] == "rgbgrasp"
    assert (failed["attempts"], failed["mismatches"]) == (2, 1)
    assert failed["moved_share"] == 0.5
    assert failed["moved_share_ci95"] == round_interval(proportion_ci95(1, 2))
    assert failed["moved_mean"] == 1.0  # two objects beyond 1 cm in one attempt, none in the other
    assert failed["max_displacement_mean_m"] == 0.025 and failed["max_displacement_max_m"] == 0.05
    assert failed["lost_share"] == 0.5
    assert rows[("pile", "success")]["moved_share"] == 0.0  # 8 mm is not beyond 1 cm
    assert rows[("pile", "success")]["max_displacement_max_m"] == 0.008
    pooled = rows[("all", "failure")]
    assert (pooled["attempts"], pooled["mismatches"]) == (3, 1)
    assert pooled["moved_share"] == pytest.approx(2 / 3, abs=1e-4)


def _record(source: str, attempt: int, outcome: str, variant: str = "gt-depth") -> dict:
    return {"variant": variant, "source_method": source, "attempt": attempt, "outcome": outcome}


def test_hardness_is_the_reference_success_by_source_and_decision():
    records = [
        _record("rgbgrasp", 0, "success"),
        _record("rgbgrasp", 2, "failure"),
        _record("rgbgrasp", 1, "success"),
        _record("rgbd-fused", 3, "no_grasp"),
        _record("rgbgrasp", 1, "failure", variant="rgbgrasp"),  # not the reference
    ]
    rows = {(r["source_method"], r["decision"]): r for r in hardness(records)}
    assert rows[("rgbgrasp", "first")]["success_rate"] == 1.0
    assert rows[("rgbgrasp", "later")]["states"] == 2
    assert rows[("rgbgrasp", "later")]["success_rate"] == 0.5
    assert rows[("rgbd-fused", "later")]["success_rate"] == 0.0  # "no grasp" is no success
    assert ("rgbd-fused", "first") not in rows
    assert rows[("all", "all")]["states"] == 4 and rows[("all", "all")]["success_rate"] == 0.5
    assert rows[("all", "all")]["success_rate_ci95"] == round_interval(proportion_ci95(2, 4))


@pytest.mark.skipif(not RECORDS_FILE.is_file(), reason="no decision benchmark records")
@pytest.mark.slow
def test_one_real_replay_ends_as_logged_and_resumes(tmp_path, capsys):
    record = next(x for x in read_records(RECORDS_FILE, ["gt-depth"]) if x["outcome"] != "no_grasp")
    main(["--variants", "gt-depth", "--limit", "1", "--out", str(tmp_path)])
    log = tmp_path / REPLAYS_FILE
    (line,) = [json.loads(t) for t in log.read_text().splitlines()]
    assert (line["variant"], line["state"]) == (record["variant"], record["state"])
    assert line["matches"] and line["replayed"]["outcome"] == record["outcome"]
    assert all(m["distance_m"] >= 0 for m in line["moved"])
    result = json.loads((tmp_path / "grasp_disturbance.json").read_text())
    assert set(result) == {"command", "machine", "date", "rows"}
    tables = {r["table"] for r in result["rows"]}
    assert tables == {"disturbance", "hardness"}
    with open(log, "a") as f:
        f.write('{"torn": ')  # a crash mid-write
    capsys.readouterr()
    main(["--variants", "gt-depth", "--limit", "1", "--out", str(tmp_path)])
    assert "1 replays held, 0 to run" in capsys.readouterr().out
    assert [json.loads(t) for t in log.read_text().splitlines()] == [line]
