"""The cloud-density experiment: in a logged round's states, one NeRF and a cloud per stride,
every grasp executed; its paired summary against a hand computation, and a rerun that neither
repeats nor loses an observation."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from benchmarks.clutter_removal import benchmark_config, run_benchmark
from benchmarks.studies.nerf_cloud_stride import main, parse_cell, summarize
from rgbgrasp_env.protocol.statistics import paired_ratio_difference


def _variant(outcome: str, kind: str | None, points: int) -> dict:
    return {
        "num_points": points,
        "cloud_s": 1.0,
        "detect_s": 2.0,
        "grasp_pose": None if kind is None else [0.4, 0, 0.05, 1, 0, 0, 0],
        "width": None if kind is None else 0.05,
        "kind": kind,
        "target_material": None,
        "outcome": outcome,
        "failure_reason": "",
        "grasped_object": None,
    }


def _line(round_index: int, attempt: int, sparse: dict, dense: dict) -> dict:
    return {
        "method": "rgbgrasp",
        "scene": "pile",
        "materials": "diffuse",
        "trajectory": "approach",
        "round": round_index,
        "seed": round_index,
        "attempt": attempt,
        "strides": [4, 2],
        "logged_outcome": "success",
        "fit_s": 30.0,
        "variants": {"stride 4": sparse, "stride 2": dense},
    }


def test_summary_pairs_the_strides_with_the_rounds_as_units():
    hit = _variant("failure", "hand_hits_object", 100)
    ok = _variant("success", "object_between_fingers", 300)
    none = _variant("no_grasp", None, 0)
    lines = [_line(0, 0, hit, ok), _line(0, 1, ok, ok), _line(1, 0, none, ok), _line(1, 1, ok, hit)]
    sparse, dense = summarize(lines)
    assert (sparse["cloud"], dense["cloud"]) == ("stride 4", "stride 2")
    assert (sparse["rounds"], sparse["observations"]) == (2, 4)
    assert sparse["success_rate"] == 0.5 and dense["success_rate"] == 0.75
    assert sparse["logged_success_rate"] == 1.0
    assert sparse["failed_hand_hits_object"] == 0.25 and sparse["no_grasp"] == 0.25
    assert dense["failed_hand_hits_object"] == 0.25 and dense["no_grasp"] == 0.0
    assert sparse["num_points"] == round((100 + 300 + 0 + 300) / 4)
    # Paired differences 1, 0 (round 0) and 1, -1 (round 1): 1 / 4 overall, with the rounds
    # as the units of the paired interval.
    assert dense["success_vs_stride_4"] == 0.25
    _, expected = paired_ratio_difference([(2, 2), (1, 2)], [(1, 2), (1, 2)])
    assert dense["success_diff_ci95"] == pytest.approx(expected, abs=1e-4)
    assert "success_vs_stride_4" not in sparse


def test_a_method_without_a_nerf_is_refused_by_name(tmp_path: Path, capsys):
    with pytest.raises(SystemExit):
        main([str(tmp_path), "--method", "rgbd-fused"])
    assert "--method must be a NeRF method" in capsys.readouterr().err


def test_a_malformed_cell_is_named():
    assert parse_cell("packed:mixed") == ("packed", "mixed")
    with pytest.raises(argparse.ArgumentTypeError, match="pile-mixed"):
        parse_cell("pile-mixed")
    with pytest.raises(argparse.ArgumentTypeError, match="tower:mixed"):
        parse_cell("tower:mixed")


TINY = benchmark_config(
    ("rgbgrasp-no-rank",),
    scenes=("pile",),
    materials=("mixed",),
    rounds=1,
    seed=1,
    num_objects=2,
    num_views=3,
    image_size=(48, 64),
    robot="flying",
    nerf_steps=10,
)


@pytest.mark.slow
def test_every_logged_state_is_run_once_and_a_torn_line_is_redone(tmp_path: Path):
    run_dir = tmp_path / "run"
    assert run_benchmark(TINY, run_dir) == 0
    logged = [json.loads(x) for x in (run_dir / "attempts.jsonl").read_text().splitlines()]
    argv = [
        str(run_dir), "--method", "rgbgrasp-no-rank", "--cells", "pile:mixed", "--rounds", "1",
        "--out", str(tmp_path / "out"), "--results", str(tmp_path),
    ]  # fmt: skip
    main(argv)
    log = tmp_path / "out" / "observations.jsonl"
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert [x["attempt"] for x in lines] == [a["attempt"] for a in logged]
    assert [x["logged_outcome"] for x in lines] == [a["outcome"] for a in logged]
    for line in lines:
        assert list(line["variants"]) == ["stride 4", "stride 2", "gt-depth"]
        sparse, dense = line["variants"]["stride 4"], line["variants"]["stride 2"]
        for variant in line["variants"].values():
            assert variant["outcome"] in ("success", "failure", "no_grasp")
            assert (variant["kind"] is None) == (variant["grasp_pose"] is None)
        # The stride-4 pixels are a subset of the stride-2 ones: never fewer points.
        assert dense["num_points"] >= sparse["num_points"]
    rows = json.loads((tmp_path / "nerf_cloud_stride.json").read_text())["rows"]
    assert [r["cloud"] for r in rows] == ["stride 4", "stride 2", "gt-depth"]
    assert rows[0]["observations"] == len(logged)

    main(argv)  # nothing left to run
    assert log.read_text().splitlines() == [json.dumps(x) for x in lines]

    log.write_text(log.read_text()[:-40])  # a crash tore the last line
    main(argv)
    again = [json.loads(x) for x in log.read_text().splitlines()]
    assert [x["attempt"] for x in again] == [x["attempt"] for x in lines]
