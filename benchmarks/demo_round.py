"""Show one clutter-removal round: the views before each attempt, the grasp drawn on close views
of the scene, and the scene after it.

    python -m benchmarks.demo_round [--method gt-depth] [--scene pile] [--materials mixed]
        [--trajectory approach] [--seed 0]
    python -m benchmarks.demo_round --replay RUN_DIR --method rgbgrasp --scene pile \\
        --materials mixed [--trajectory approach] --round 3

Without `--replay` the method plays a round live (the benchmark's `RoundRunner`, so a NeRF method
takes minutes). With `--replay` the round comes from a benchmark run directory's
`attempts.jsonl`: its logged grasps are executed again in the same seeded scene, with no
reconstruction, in seconds. The environment is deterministic, so every step should end as it
was logged (the poses are logged rounded to 1e-6 m and 1e-6 of a quaternion component, which
can tip a grasp at the edge of failing); a step that does not is flagged, and the replay stops
there (the scene is no longer the logged one). This is how to look at a failure: the grasp is
drawn where the policy put it, on the scene it saw.

Writes to `--out` (default `runs/demo`), for each attempt k: `attempt_<k>_views.png` (the
wrist-camera views the policy saw), `attempt_<k>_grasp.png` (the scene before the grasp from
along its approach and from its side, the hand drawn green where the grasp succeeded, red where
it failed) and `attempt_<k>_after.png` (overview camera after the step); `replay.json` (per
step: logged and replayed outcome, reason, object). Prints one line per attempt.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmarks.clutter_removal import BenchmarkConfig, RoundRunner, load_config, make_env
from benchmarks.clutter_removal_report import read_jsonl, round_key
from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND, HandGeometry
from rgbgrasp_agent.grasping.grasp import pose_from_position_quaternion
from rgbgrasp_env.camera import look_at, project
from rgbgrasp_env.clutter_removal_env import NO_GRASP_ACTION

CLOSE_VIEW_DISTANCE_M = 0.3
"""Distance of the close views' cameras from the grasp's TCP."""
COMPARED_FIELDS = ("outcome", "failure_reason", "grasped_object")
"""What a replayed step must reproduce of its logged line."""


def image_grid(images: np.ndarray, columns: int = 4) -> np.ndarray:
    """Tile (N, H, W, 3) images into one image, row by row (missing tiles are black)."""
    n, h, w, _ = images.shape
    rows = -(-n // columns)
    grid = np.zeros((rows * h, columns * w, 3), dtype=images.dtype)
    for k, image in enumerate(images):
        r, c = divmod(k, columns)
        grid[r * h : (r + 1) * h, c * w : (c + 1) * w] = image
    return grid


def hand_outline(T_world_tcp: np.ndarray, width: float, hand: HandGeometry) -> np.ndarray:
    """(7, 3) world points of the open hand as a polyline: fingertip, finger, palm, finger,
    fingertip, then the wrist stem from the palm's centre (TCP frame: z approach, y closing)."""
    half, tip, palm = width / 2.0, hand.tip_z, hand.palm_z
    wrist = palm - hand.palm_length
    local = np.array(
        [
            [0.0, half, tip],
            [0.0, half, palm],
            [0.0, -half, palm],
            [0.0, -half, tip],
            [0.0, -half, palm],
            [0.0, 0.0, palm],
            [0.0, 0.0, wrist],
        ]
    )
    T = np.asarray(T_world_tcp, dtype=float)
    return local @ T[:3, :3].T + T[:3, 3]


def close_view_poses(T_world_tcp: np.ndarray) -> np.ndarray:
    """(2, 4, 4) OpenCV camera-to-world poses looking at the TCP: from behind the hand along its
    approach, and from its side (along the TCP's x axis, so the fingers' opening is in view)."""
    T = np.asarray(T_world_tcp, dtype=float)
    centre, x_axis, closing, approach = T[:3, 3], T[:3, 0], T[:3, 1], T[:3, 2]
    along = look_at(centre - CLOSE_VIEW_DISTANCE_M * approach, centre, up=closing)
    side = look_at(centre + CLOSE_VIEW_DISTANCE_M * x_axis, centre, up=-approach)
    return np.stack([along, side])


def draw_hand(
    image: np.ndarray,
    T_world_tcp: np.ndarray,
    width: float,
    T_world_cam: np.ndarray,
    K: np.ndarray,
    hand: HandGeometry,
    color: tuple[int, int, int],
) -> np.ndarray:
    """A copy of an RGB image with the open hand's outline drawn on it (points behind the camera
    are left out)."""
    uvz = project(hand_outline(T_world_tcp, width, hand), T_world_cam, K)
    out = np.ascontiguousarray(image).copy()
    if np.all(uvz[:, 2] > 1e-3):
        pixels = np.round(uvz[:, :2]).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pixels], False, color, 2, cv2.LINE_AA)
        cv2.circle(out, tuple(int(v) for v in np.round(uvz[0, :2])), 3, color, -1)
        cv2.circle(out, tuple(int(v) for v in np.round(uvz[3, :2])), 3, color, -1)
    return out


def logged_action(line: dict) -> dict[str, Any]:
    """The environment action of a logged attempt line."""
    if line["grasp_pose"] is None:
        return NO_GRASP_ACTION
    return {
        "grasp_pose": np.asarray(line["grasp_pose"], dtype=float),
        "width": np.array([float(line["width"])]),
        "no_grasp": 0,
    }


def _compared(line: dict, info: dict) -> tuple[dict, dict]:
    """(logged, replayed) values of `COMPARED_FIELDS` of a logged line and its replayed step."""
    replayed = {f: info.get(f) or None for f in COMPARED_FIELDS}
    logged = {f: line.get(f) or None for f in COMPARED_FIELDS}
    if line["grasp_pose"] is None:  # the agent's reason, not the environment's
        replayed["failure_reason"] = logged["failure_reason"]
    return logged, replayed


def replay_to(env, lines: list[dict], attempt: int) -> tuple[dict, dict] | None:
    """Reset `env` (the round's cell, `make_env`) to the round's seeded scene and execute its
    logged steps before `attempt`: the (obs, info) the logged decision `attempt` was taken on,
    or None if one of those steps ended otherwise than logged (the scene is not the logged one)."""
    obs, info = env.reset(seed=lines[0]["seed"])
    for line in lines[:attempt]:
        obs, _, terminated, truncated, info = env.step(logged_action(line))
        logged, replayed = _compared(line, info)
        if logged != replayed or terminated or truncated:
            return None
    return obs, info


def load_round(
    run_dir: Path, method: str, scene: str, materials: str, trajectory: str, round_index: int
) -> tuple[BenchmarkConfig, list[dict]]:
    """The run's config and the attempt lines of one of its rounds, in order."""
    config = load_config(run_dir)
    key = (method, scene, materials, trajectory, round_index)
    lines = [a for a in read_jsonl(run_dir / "attempts.jsonl") if round_key(a) == key]
    if not lines:
        raise ValueError(
            f"{run_dir} has no attempts of round {round_index} of {method} / {scene} / "
            f"{materials} / {trajectory}"
        )
    lines.sort(key=lambda a: a["attempt"])
    if [a["attempt"] for a in lines] != list(range(len(lines))):
        raise ValueError(f"{run_dir}: the attempts of that round are not 0..n-1 once each")
    return config, lines


def play_round(
    config: BenchmarkConfig, method: str, scene: str, materials: str, trajectory: str
) -> list[dict]:
    """Play round 0 of a cell live with the benchmark's runner; its attempt lines."""
    lines: list[dict] = []
    runner = RoundRunner(config)
    try:
        runner.run(
            (method, scene, materials, trajectory, 0),
            lambda kind, line: lines.append(line) if kind == "attempt" else None,
        )
    finally:
        runner.close()
    return lines


def replay_round(
    config: BenchmarkConfig,
    lines: list[dict],
    out: Path | None = None,
    hand: HandGeometry = SIMULATED_PANDA_HAND,
    before_step: Callable[[Any, dict], None] | None = None,
) -> list[dict]:
    """Execute a round's logged grasps again in its seeded scene, drawing each step into `out`
    when given; per step, the logged and the replayed outcome, reason and object, and whether
    they agree. `before_step(env, line)`, when given, sees the unwrapped environment in the
    state the logged decision was taken in, before its step runs. The replay stops after the
    first step that ends otherwise than logged: from there on the scene is not the logged one."""
    first = lines[0]
    env = make_env(config, first["scene"], first["materials"], first["trajectory"], "rgb_array")
    steps = []
    try:
        obs, _ = env.reset(seed=first["seed"])
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        for line in lines:
            action = logged_action(line)
            if out is not None:
                _write_before(env, obs, line, out, hand)
            if before_step is not None:
                before_step(env.unwrapped, line)
            obs, _, terminated, truncated, info = env.step(action)
            logged, replayed = _compared(line, info)
            steps.append(
                {
                    "attempt": line["attempt"],
                    "logged": logged,
                    "replayed": replayed,
                    "matches": logged == replayed,
                }
            )
            if out is not None:
                after = env.render()
                cv2.imwrite(str(out / f"attempt_{line['attempt']}_after.png"), after[..., ::-1])
            if terminated or truncated or not steps[-1]["matches"]:
                break
    finally:
        env.close()
    if out is not None:
        (out / "replay.json").write_text(json.dumps(steps, indent=1) + "\n")
    return steps


def _write_before(env, obs: dict, line: dict, out: Path, hand: HandGeometry) -> None:
    k = line["attempt"]
    cv2.imwrite(str(out / f"attempt_{k}_views.png"), image_grid(obs["rgb"])[..., ::-1])
    if line["grasp_pose"] is None:
        return
    pose = np.asarray(line["grasp_pose"], dtype=float)
    T_world_tcp = pose_from_position_quaternion(pose[:3], pose[3:])
    poses = close_view_poses(T_world_tcp)
    rendered = env.unwrapped.render_views(poses)["rgb"]
    color = (40, 200, 40) if line["outcome"] == "success" else (230, 40, 40)
    panels = [
        draw_hand(rgb, T_world_tcp, line["width"], T, obs["intrinsic_cv"], hand, color)
        for rgb, T in zip(rendered, poses, strict=True)
    ]
    image = np.concatenate(panels, axis=1)
    label = f"{line['outcome']} {line['failure_reason']} {line.get('grasped_object') or ''}"
    cv2.putText(image, label.strip(), (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1)
    cv2.imwrite(str(out / f"attempt_{k}_grasp.png"), image[..., ::-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replay", type=Path, help="a benchmark run directory")
    parser.add_argument("--method", default="gt-depth")
    parser.add_argument("--scene", default="pile", choices=["pile", "packed"])
    parser.add_argument("--materials", default="mixed")
    parser.add_argument("--trajectory", default="approach")
    parser.add_argument("--round", type=int, default=0, help="round of the run (--replay)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (live)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"))
    args = parser.parse_args(argv)
    cell = (args.method, args.scene, args.materials, args.trajectory)
    if args.replay is not None:
        config, lines = load_round(args.replay, *cell, args.round)
    else:
        config = dataclasses.replace(
            BenchmarkConfig(), methods=(args.method,), rounds=1, seed=args.seed
        )
        lines = play_round(config, *cell)
    steps = replay_round(config, lines, args.out)
    for line, step in zip(lines, steps, strict=False):  # a diverged replay may end early
        flag = "" if step["matches"] else f"  REPLAY DIFFERS: {step['replayed']}"
        print(
            f"attempt {line['attempt']}: {line['outcome']} {line['failure_reason']} "
            f"{line.get('grasped_object') or ''}{flag}"
        )
    print(f"{sum(s['matches'] for s in steps)} of {len(lines)} steps replayed as logged")
    print(f"images written to {args.out}/")


if __name__ == "__main__":
    main()
