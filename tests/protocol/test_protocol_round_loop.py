"""The one round loop with any policy: what it hands the policy, its observers' hooks, the depth
RMSE of a policy's depth maps, and a logged round replayed through it ending as logged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rgbgrasp_env.protocol import (
    ProtocolConfig,
    make_env,
    play_round,
    replay_round,
    replay_to,
    user_policy_spec,
)
from rgbgrasp_env.protocol.records import attempt_lines, round_line
from rgbgrasp_task.grasp import no_grasp_action
from rgbgrasp_task.policy import Decision

CONFIG = ProtocolConfig(
    policies=(user_policy_spec("mypolicies:make"),),
    scenes=("pile",),
    materials=("mixed",),
    rounds=1,
    num_objects=3,
    num_views=3,
    image_size=(48, 64),
    robot="flying",
)
SEED = 3
KEY = ("make", "pile", "mixed", "approach", 0)


@pytest.fixture(scope="module")
def env():
    env = make_env(CONFIG, "pile", "mixed", "approach")
    yield env
    env.close()


class Recorder:
    """Observer keeping what each hook saw."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.rgb: list[np.ndarray] = []

    def before_step(self, obs, info, decision):
        self.calls.append("before")
        self.rgb.append(obs["rgb"].copy())

    def after_step(self, obs, reward, terminated, truncated, info):
        self.calls.append("after")

    def on_step(self, index, step):
        self.calls.append(f"step {index}")


@pytest.fixture(scope="module")
def live(env, user_modules_dir):
    """A round of the user's ground-truth policy, its lines and what its observer saw."""
    recorder = Recorder()
    policy = CONFIG.policy("make").build(env.unwrapped.workspace)
    result = play_round(env, policy, SEED, observer=recorder)
    return result, attempt_lines(KEY, result), recorder, policy


def test_a_round_of_a_users_policy_is_played_and_observed(live):
    result, lines, recorder, policy = live
    assert policy.resets == 1
    assert result.attempts >= 1 and result.end in ("cleared", "failures")
    assert len(result.steps) == len(lines) == result.attempts  # it never says "no grasp"
    assert result.view_range_deg == pytest.approx(90.0)
    expected = [c for k in range(len(lines)) for c in ("before", "after", f"step {k}")]
    assert recorder.calls == expected
    for line in lines:
        assert line["score"] is None and line["num_points"] is None  # act() only: no extras
        assert line["depth_rmse_m"] is None and len(line["grasp_pose"]) == 7
        assert {"grasp_s", "settle_s"} <= set(line["timing"])
    assert {line["outcome"] for line in lines} <= {"success", "failure"}
    rline = round_line(KEY, result, CONFIG.policy("make").round_labels())
    assert rline["policy"] == "mypolicies:make" and rline["view_range_deg"] == 90.0
    assert (rline["removed"], rline["attempts"]) == (result.removed, result.attempts)


class DepthOracle:
    """Says "no grasp" with the true depth of every view as its estimate (RMSE 0), and checks
    that it gets `info` only because it asks for ground truth."""

    def __init__(self, uses_ground_truth: bool) -> None:
        self.uses_ground_truth = uses_ground_truth
        self.infos: list = []

    def reset(self) -> None:
        pass

    def decide(self, obs, info):
        self.infos.append(info)
        maps = None
        if info is not None:
            depth = info["gt_depth"]
            maps = lambda stride: {i: d[::stride, ::stride] for i, d in enumerate(depth)}  # noqa: E731
        return Decision(no_grasp_action(), no_grasp_reason="testing", depth_maps=maps)


def test_info_reaches_only_ground_truth_policies_and_their_depth_is_scored(env):
    oracle, blind = DepthOracle(True), DepthOracle(False)
    result = play_round(env, oracle, SEED, rmse_stride=2)
    assert result.end == "no_grasp" and result.attempts == 0
    (step,) = result.steps
    assert step.depth_rmse_m == 0.0 and result.depth_rmse_m == 0.0
    assert step.decision.depth_maps is None  # not kept: it may hold a whole model
    assert "gt_depth" in oracle.infos[0]
    play_round(env, blind, SEED)
    assert blind.infos == [None]
    (line,) = attempt_lines(KEY, result)
    assert (line["outcome"], line["failure_reason"], line["grasp_pose"]) == (
        "no_grasp",
        "testing",
        None,
    )


def test_an_observer_can_stop_a_round_before_a_step(env, user_modules_dir):
    class StopAtFirst:
        def before_step(self, obs, info, decision):
            return True

    policy = CONFIG.policy("make").build(env.unwrapped.workspace)
    result = play_round(env, policy, SEED, observer=StopAtFirst())
    assert (result.end, result.steps, result.attempts) == ("stopped", [], 0)


def test_a_logged_round_replays_through_the_loop_as_logged(env, live):
    result, lines, recorder, _ = live
    logged = round_line(KEY, result, {})
    replay = replay_round(env, lines, round_line=logged)
    assert replay.matches and [s["matches"] for s in replay.steps] == [True] * len(lines)
    assert replay.replayed_round == replay.logged_round
    assert replay.result.end == result.end
    # The state before a logged decision is the one the policy saw: exactly before the first
    # step; later, up to the settling after grasps executed at poses rounded to 1e-6.
    obs, info = replay_to(env, lines, 0)
    np.testing.assert_array_equal(obs["rgb"], recorder.rgb[0])
    k = len(lines) - 1
    obs, info = replay_to(env, lines, k)
    assert np.mean(np.abs(obs["rgb"].astype(int) - recorder.rgb[k])) < 1.0
    assert int(info["attempts"]) == k


def test_a_replay_that_leaves_the_log_is_flagged_and_stops(env, live):
    _, lines, _, _ = live
    moved = [dict(line) for line in lines]
    pose = list(moved[0]["grasp_pose"])
    pose[2] += 0.25  # closes in the air above the clutter
    moved[0]["grasp_pose"] = pose
    replay = replay_round(env, moved)
    if lines[0]["outcome"] == "success":
        assert not replay.steps[0]["matches"] and len(replay.steps) == 1
        assert replay.steps[0]["replayed"]["failure_reason"] == "nothing_grasped"
        assert replay_to(env, moved, 1) is None
    assert not replay.matches or lines[0]["failure_reason"] == "nothing_grasped"


def test_a_replay_needs_lines(env):
    with pytest.raises(ValueError, match="attempt lines"):
        replay_round(env, [])


def test_the_user_policy_module_is_not_part_of_the_package(user_modules_dir: Path):
    import mypolicies

    assert Path(mypolicies.__file__).parent == user_modules_dir
