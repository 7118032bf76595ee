"""Frozen decision states: a state restored by poses is the replayed one (the same object poses
bit for bit, the same rendered views), a first state restores the logged observation itself,
bad reset options raise `ObjectStateError`, the pool file keeps every bit, and the pool's
selection is deterministic and balanced."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rgbgrasp_env.protocol import load_runs, make_env, round_key, run_benchmark
from rgbgrasp_env.protocol.decision_states import (
    DecisionState,
    capture_state,
    choose_states,
    play_state,
    read_states,
    restore,
    write_states,
)
from rgbgrasp_env.scene_state import ObjectStateError, object_state
from tests.tiny import tiny_config

TINY = tiny_config(("gt-depth",))


@pytest.fixture(scope="module")
def logged(tmp_path_factory) -> tuple[Path, list[dict]]:
    """A tiny logged run and the attempt lines of a round of it with a later decision."""
    run_dir = tmp_path_factory.mktemp("logged")
    assert run_benchmark(TINY, run_dir) == 0
    _, attempts = load_runs([run_dir])
    rounds: dict[tuple, list[dict]] = {}
    for a in sorted(attempts, key=lambda a: a["attempt"]):
        rounds.setdefault(round_key(a), []).append(a)
    longest = max(rounds.values(), key=len)
    assert len(longest) >= 2, "the tiny run must log a later decision"
    return run_dir, longest


def _env():
    return make_env(TINY, "pile", "mixed", "approach")


def _object_qpos(world) -> np.ndarray:
    m = world.model
    return np.concatenate([m.jnt_qposadr[m.body_jntadr[b]] + np.arange(7) for b in world.body_ids])


def test_a_restored_later_state_is_the_replayed_one(logged):
    run_dir, lines = logged
    replayed, restored = _env(), _env()
    try:
        state = capture_state(replayed, lines, 1, str(run_dir), TINY.object_set)
        assert state is not None and not state.first
        obs, info = restore(restored, state)
        a, b = replayed.unwrapped.world, restored.unwrapped.world
        assert np.array_equal(b.present, a.present)
        on = a.present  # a parked object drifts by 1e-18 m under its cancelled weight: no state
        assert np.array_equal(object_state(b)[0][on], object_state(a)[0][on])  # every bit
        want_poses = np.stack([a.object_pose(i) for i in range(3)])
        assert np.array_equal(info["gt_object_poses"][on], want_poses[on])
        assert info["objects_at_start"] == info["objects_remaining"] == int(a.present.sum())
        assert info["objects_removed"] == info["objects_lost"] == info["attempts"] == 0
        # The capture after a restore draws its own camera arc; the scene is the same, so views
        # rendered from the replayed state's cameras are the same to the bit once the robot,
        # which each env's own capture left somewhere else, stands where it stood there.
        robot = np.setdiff1d(np.arange(a.model.nq), _object_qpos(a))
        b.data.qpos[robot] = a.data.qpos[robot]
        import mujoco

        mujoco.mj_forward(b.model, b.data)
        cameras = replayed.unwrapped._obs["cam2world_cv"]
        want = replayed.unwrapped.render_views(cameras, sensor_depth=False)
        got = restored.unwrapped.render_views(cameras, sensor_depth=False)
        for key in ("rgb", "gt_depth", "gt_segmentation"):
            assert np.array_equal(got[key], want[key]), key
    finally:
        replayed.close()
        restored.close()


def test_a_restored_first_state_is_the_logged_observation(logged):
    run_dir, lines = logged
    env, fresh = _env(), _env()
    try:
        obs0, info0 = fresh.reset(seed=lines[0]["seed"])
        state = capture_state(env, lines, 0, str(run_dir), TINY.object_set)
        obs, info = restore(env, state)
        for key in obs0:
            assert np.array_equal(obs[key], obs0[key]), key
        assert np.array_equal(info["gt_depth"], info0["gt_depth"])
        assert info["objects_at_start"] == info0["objects_at_start"]
        assert info["objects_not_placed"] == info0["objects_not_placed"]
    finally:
        env.close()
        fresh.close()


def test_play_state_executes_the_decision_from_the_state(logged):
    run_dir, lines = logged
    from rgbgrasp_agent.policy import method_policy

    env = _env()
    try:
        state = capture_state(env, lines, 0, str(run_dir), TINY.object_set)
        policy = method_policy(env.unwrapped.workspace, method="gt-depth", hand=env.unwrapped.hand)
        decided = play_state(env, policy, state)
        # The observation of a restored first state is the logged one: the same decision.
        assert decided.line["grasp_pose"] == lines[0]["grasp_pose"]
        assert decided.line["outcome"] in ("success", "failure", "no_grasp")
        assert (decided.diagnosis is None) == (decided.line["grasp_pose"] is None)
        assert decided.step.depth_rmse_m == pytest.approx(0.0, abs=1e-6)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"object_poses": np.zeros((2, 7)), "object_present": [True] * 3}, r"\(3, 7\)"),
        ({"object_poses": np.zeros((3, 7)), "object_present": [True] * 2}, "mask of"),
        ({"object_poses": np.full((3, 7), np.nan), "object_present": [True] * 3}, "finite"),
        ({"object_poses": np.ones((3, 7)), "object_present": [True] * 3}, "unit"),
        ({"object_poses": np.zeros((3, 7)), "object_present": [False] * 3}, "no object"),
        ({"object_poses": np.zeros((3, 7))}, "exactly"),
        ({"poses": 1, "object_poses": 1, "object_present": 1}, "exactly"),
    ],
)
def test_bad_reset_options_raise_object_state_error(options, message):
    env = _env()
    try:
        with pytest.raises(ObjectStateError, match=message):
            env.reset(seed=0, options=options)
    finally:
        env.close()


def _state(i: int, attempt: int = 0, method: str = "m", seed: int = 0) -> DecisionState:
    rng = np.random.default_rng(i)
    poses = rng.normal(size=(3, 7))
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    return DecisionState(
        id=f"s{i}-{method}-{seed}-{attempt}",
        scene="pile",
        materials="mixed",
        trajectory="approach",
        seed=seed,
        attempt=attempt,
        source_method=method,
        source_run="runs/x",
        source_round=seed,
        num_objects=3,
        object_set="test",
        object_poses=poses,
        object_present=[True, False, True],
        object_names=("a", "b", "c"),
    )


def test_states_round_trip_through_the_pool_file_bit_for_bit(tmp_path):
    states = [_state(i) for i in range(3)]
    write_states(tmp_path / "states.jsonl", states)
    back = read_states(tmp_path / "states.jsonl")
    assert [s.to_json() for s in back] == [s.to_json() for s in states]
    assert all(
        np.array_equal(a.object_poses, b.object_poses) for a, b in zip(back, states, strict=True)
    )
    with pytest.raises(ValueError, match="unique"):
        write_states(tmp_path / "twice.jsonl", [states[0], states[0]])


def _rounds(methods: tuple[str, ...], seeds: int = 20) -> dict[str, list[list[dict]]]:
    """Synthetic logged rounds: each method plays seeds 0..seeds-1, 1 to 5 decisions each."""
    rng = np.random.default_rng(7)
    out = {}
    for method in methods:
        out[method] = [
            [
                {"method": method, "scene": "pile", "materials": "mixed",
                 "trajectory": "approach", "round": s, "seed": s, "attempt": k}
                for k in range(int(rng.integers(1, 6)))
            ]
            for s in range(seeds)
        ]  # fmt: skip
    return out


def _stub_capture(lines, attempt):
    """A replay that diverges before every attempt 3 and later."""
    line = lines[0]
    if attempt >= 3:
        return None
    return _state(0, attempt, line["method"], line["seed"])


def test_the_pool_selection_is_deterministic_and_balanced():
    rounds = _rounds(("gt-depth", "rgbd-fused", "rgbgrasp"))
    chosen = choose_states(rounds, 3, 5, 0, _stub_capture)
    again = choose_states(rounds, 3, 5, 0, _stub_capture)
    assert [s.id for s in chosen] == [s.id for s in again]
    other = choose_states(rounds, 3, 5, 1, _stub_capture)
    assert [s.id for s in other] != [s.id for s in chosen]
    for method in rounds:
        mine = [s for s in chosen if s.source_method == method]
        assert sum(s.first for s in mine) == 3 and sum(not s.first for s in mine) == 5
        later_rounds = [s.seed for s in mine if not s.first]
        assert len(set(later_rounds)) == 5  # one later state per round
        assert all(s.attempt in (1, 2) for s in mine if not s.first)  # diverged ones skipped
    first_seeds = [s.seed for s in chosen if s.first]
    assert len(set(first_seeds)) == len(first_seeds) == 9  # the same first state never twice
    with pytest.raises(ValueError, match="too few"):
        choose_states(rounds, 7, 0, 0, _stub_capture)
