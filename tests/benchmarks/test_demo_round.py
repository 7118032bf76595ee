"""Replaying a benchmark round from its log: the same seeded scene and the logged grasps give
the logged outcomes, a changed grasp is flagged, and the images are written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.clutter_removal import BenchmarkConfig, run_benchmark
from benchmarks.demo_round import hand_outline, load_round, main, replay_round
from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND

TINY = BenchmarkConfig(
    methods=("gt-depth",),
    scenes=("pile",),
    materials=("mixed",),
    rounds=1,
    seed=1,
    num_objects=2,
    num_views=3,
    image_size=(48, 64),
    robot="flying",
)
CELL = ("gt-depth", "pile", "mixed", "approach")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("run")
    assert run_benchmark(TINY, run_dir) == 0
    return run_dir


def test_a_logged_round_replays_as_logged_and_is_drawn(run_dir: Path, tmp_path: Path):
    config, lines = load_round(run_dir, *CELL, 0)
    assert config == TINY
    assert any(line["grasp_pose"] is not None for line in lines)
    steps = replay_round(config, lines, tmp_path)
    assert [s["matches"] for s in steps] == [True] * len(lines)
    assert json.loads((tmp_path / "replay.json").read_text()) == steps
    for line in lines:
        k = line["attempt"]
        assert (tmp_path / f"attempt_{k}_views.png").is_file()
        assert (tmp_path / f"attempt_{k}_after.png").is_file()
        assert (tmp_path / f"attempt_{k}_grasp.png").is_file() == (line["grasp_pose"] is not None)


def test_a_grasp_moved_off_the_objects_is_flagged(run_dir: Path):
    config, lines = load_round(run_dir, *CELL, 0)
    k = next(
        i
        for i, line in enumerate(lines)
        if line["grasp_pose"] is not None and line["failure_reason"] != "nothing_grasped"
    )
    moved = [dict(line) for line in lines[: k + 1]]
    pose = list(moved[k]["grasp_pose"])
    pose[2] += 0.25  # closes in the air above the clutter
    moved[k]["grasp_pose"] = pose
    steps = replay_round(config, moved)
    assert all(s["matches"] for s in steps[:k])
    assert not steps[k]["matches"]
    assert steps[k]["replayed"]["failure_reason"] == "nothing_grasped"


def test_a_round_missing_from_the_run_is_a_clear_error(run_dir: Path):
    with pytest.raises(ValueError, match="no attempts of round 5"):
        load_round(run_dir, *CELL, 5)


def test_the_command_line_replays_into_the_out_folder(run_dir: Path, tmp_path: Path, capsys):
    main(
        [
            "--replay",
            str(run_dir),
            "--method",
            "gt-depth",
            "--materials",
            "mixed",
            "--out",
            str(tmp_path),
        ]
    )
    assert "steps replayed as logged" in capsys.readouterr().out
    assert (tmp_path / "replay.json").is_file()


def test_the_hand_outline_spans_the_opening_at_the_fingertips():
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 0.3]
    points = hand_outline(T, 0.05, SIMULATED_PANDA_HAND)
    np.testing.assert_allclose(points[0] - points[3], [0.0, 0.05, 0.0])
    np.testing.assert_allclose(points[0, 2], 0.3 + SIMULATED_PANDA_HAND.tip_z)
