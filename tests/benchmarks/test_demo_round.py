"""Showing a round: a logged round replayed through the protocol's loop gives the logged
outcomes and is drawn, a changed grasp is flagged, a round the run lacks is a clear error, and a
live round is drawn the same way."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.clutter_removal import benchmark_config
from benchmarks.demo_round import DrawSteps, hand_outline, main
from rgbgrasp_env.protocol import (
    MissingRoundError,
    load_config,
    load_round,
    make_env,
    replay_round,
    run_benchmark,
)
from rgbgrasp_task.hand import SIMULATED_PANDA_HAND

TINY = benchmark_config(
    ("gt-depth",),
    scenes=("pile",),
    materials=("mixed",),
    rounds=1,
    seed=4,  # with the real fingers its first grasp hits the clutter (not "nothing_grasped")
    num_objects=2,
    num_views=3,
    image_size=(48, 64),
    robot="flying",
)
KEY = ("gt-depth", "pile", "mixed", "approach", 0)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("run")
    assert run_benchmark(TINY, run_dir) == 0
    return run_dir


def test_a_logged_round_replays_as_logged_and_is_drawn(run_dir: Path, tmp_path: Path):
    config = load_config(run_dir)
    assert config == TINY
    round_line, lines = load_round(run_dir, KEY)
    assert any(line["grasp_pose"] is not None for line in lines)
    env = make_env(config, *KEY[1:4], render_mode="rgb_array")
    try:
        replay = replay_round(env, lines, round_line=round_line, observer=DrawSteps(env, tmp_path))
    finally:
        env.close()
    assert replay.matches and [s["matches"] for s in replay.steps] == [True] * len(lines)
    for line in lines:
        k = line["attempt"]
        assert (tmp_path / f"attempt_{k}_views.png").is_file()
        assert (tmp_path / f"attempt_{k}_after.png").is_file()
        assert (tmp_path / f"attempt_{k}_grasp.png").is_file() == (line["grasp_pose"] is not None)


def test_a_grasp_moved_off_the_objects_is_flagged(run_dir: Path):
    _, lines = load_round(run_dir, KEY)
    k = next(
        i
        for i, line in enumerate(lines)
        if line["grasp_pose"] is not None and line["failure_reason"] != "nothing_grasped"
    )
    moved = [dict(line) for line in lines[: k + 1]]
    pose = list(moved[k]["grasp_pose"])
    pose[2] += 0.25  # closes in the air above the clutter
    moved[k]["grasp_pose"] = pose
    env = make_env(TINY, *KEY[1:4])
    try:
        steps = replay_round(env, moved).steps
    finally:
        env.close()
    assert all(s["matches"] for s in steps[:k])
    assert not steps[k]["matches"]
    assert steps[k]["replayed"]["failure_reason"] == "nothing_grasped"


def test_a_round_missing_from_the_run_is_a_clear_error(run_dir: Path, capsys):
    with pytest.raises(
        MissingRoundError, match="no committed round 5 .* rounds of that cell are 0"
    ):
        load_round(run_dir, (*KEY[:4], 5))
    argv = ["--replay", str(run_dir), "--method", "rgbgrasp", "--round", "3"]
    with pytest.raises(SystemExit, match="its cells are gt-depth / pile / mixed / approach"):
        main(argv)
    with pytest.raises(SystemExit, match="no config.json"):
        main(["--replay", str(run_dir / "nowhere")])


def test_the_command_line_replays_into_the_out_folder(run_dir: Path, tmp_path: Path, capsys):
    main(["--replay", str(run_dir), "--method", "gt-depth", "--materials", "mixed"] + [
        "--out", str(tmp_path)
    ])  # fmt: skip
    out = capsys.readouterr().out
    assert "steps replayed as logged" in out and "REPLAY DIFFERS" not in out
    steps = json.loads((tmp_path / "replay.json").read_text())
    assert all(s["matches"] for s in steps)


def test_a_live_round_is_drawn_by_the_same_loop(tmp_path: Path, capsys, monkeypatch):
    import benchmarks.demo_round as demo

    small = {"num_objects": 2, "num_views": 3, "image_size": (48, 64), "robot": "flying"}
    monkeypatch.setattr(
        demo, "benchmark_config", lambda methods, **kw: benchmark_config(methods, **kw, **small)
    )
    main(["--method", "rgbd-fused", "--seed", "1", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "attempt 0:" in out
    assert (tmp_path / "attempt_0_views.png").is_file()
    assert (tmp_path / "attempt_0_after.png").is_file()


def test_the_hand_outline_spans_the_opening_at_the_fingertips():
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 0.3]
    points = hand_outline(T, 0.05, SIMULATED_PANDA_HAND)
    np.testing.assert_allclose(points[0] - points[3], [0.0, 0.05, 0.0])
    np.testing.assert_allclose(points[0, 2], 0.3 + SIMULATED_PANDA_HAND.tip_z)
