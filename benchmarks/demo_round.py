"""Show one clutter-removal round: the views before each attempt, the grasp drawn on close views
of the scene, and the scene after it.

    python -m benchmarks.demo_round [--method gt-depth | --policy MODULE:ATTR] [--scene pile] \\
        [--materials mixed] [--trajectory approach] [--seed 0]
    python -m benchmarks.demo_round --replay RUN_DIR --method rgbgrasp --scene pile \\
        --materials mixed [--trajectory approach] --round 3

Both are the protocol's one round loop (`rgbgrasp_env.protocol.play_round`) with an observer
that draws each step. Without `--replay` the method (or your policy) plays a round live (a NeRF
method takes minutes). With `--replay` the round comes from a benchmark run directory: its
logged grasps are executed again in the same seeded scene, with no reconstruction, in seconds
(`rgbgrasp_env.protocol.replay`); a step that does not end as logged is flagged, and the replay
stops there. This is how to look at a failure: the grasp is drawn where the policy put it, on
the scene it saw.

Writes to `--out` (default `runs/demo`), for each attempt k: `attempt_<k>_views.png` (the
wrist-camera views the policy saw), `attempt_<k>_grasp.png` (the scene before the grasp from
along its approach and from its side, the hand drawn green where the grasp succeeded, red where
it failed) and `attempt_<k>_after.png` (overview camera after the step); with `--replay`,
`replay.json` (per step: logged and replayed outcome, reason, object). Prints one line per
attempt. With `--export DIR`, the observation of each attempt k also goes to `DIR/attempt_<k>/`
as a folder in nerfstudio's format with its ground truth alongside (`rgbgrasp_env.export`),
which `python -m rgbgrasp_agent.from_images DIR/attempt_0 --out OUT` takes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmarks.clutter_removal import benchmark_config
from rgbgrasp_env.export import export_observation, hand_name_of
from rgbgrasp_env.protocol import (
    MissingRoundError,
    ProtocolConfig,
    load_config,
    load_round,
    make_env,
    play_round,
    replay_round,
    user_policy_spec,
)
from rgbgrasp_env.protocol.records import attempt_lines
from rgbgrasp_task.frames import look_at, project
from rgbgrasp_task.grasp import parse_action
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.policy import Decision
from rgbgrasp_task.rotations import pose_from_position_quaternion

__all__ = ["DrawSteps", "close_view_poses", "draw_hand", "hand_outline", "image_grid", "main"]
__all__ += ["play_live", "replay_logged"]

CLOSE_VIEW_DISTANCE_M = 0.3
"""Distance of the close views' cameras from the grasp's TCP."""
SUCCESS_COLOR, FAILURE_COLOR = (40, 200, 40), (230, 40, 40)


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


class DrawSteps:
    """Observer that draws every step of a round into `out`: the views and the close views of
    the grasp before it (rendered then, the hand drawn once the outcome is known), and the
    overview after it. The environment needs `render_mode="rgb_array"`."""

    def __init__(
        self,
        env: Any,
        out: Path,
        hand: HandGeometry | None = None,
        export: Path | None = None,
    ) -> None:
        self.env, self.out = env, out
        self.hand = env.unwrapped.hand if hand is None else hand
        """The hand drawn on the close views: the environment's unless given."""
        self.export = export
        """Where each attempt's observation goes as a nerfstudio folder (None: nowhere)."""
        self.step = 0
        self._pending: tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray] | None = None
        out.mkdir(parents=True, exist_ok=True)

    def before_step(self, obs: Mapping[str, np.ndarray], info: Any, decision: Decision) -> None:
        k = self.step
        cv2.imwrite(str(self.out / f"attempt_{k}_views.png"), image_grid(obs["rgb"])[..., ::-1])
        if self.export is not None:
            folder = self.export / f"attempt_{k}"
            export_observation(
                obs,
                info,
                folder,
                workspace=self.env.unwrapped.workspace,
                hand_name=hand_name_of(self.env.unwrapped.hand),
            )
        pose, width, no_grasp = parse_action(decision.action)
        self._pending = None
        if not no_grasp:
            T_world_tcp = pose_from_position_quaternion(pose[:3], pose[3:])
            poses = close_view_poses(T_world_tcp)
            rendered = self.env.unwrapped.render_views(poses)["rgb"]
            self._pending = (T_world_tcp, width, poses, rendered, obs["intrinsic_cv"])

    def after_step(self, obs: Any, reward: float, terminated: bool, truncated: bool, info: Any):
        k = self.step
        self.step += 1
        if self._pending is not None:
            T_world_tcp, width, poses, rendered, K = self._pending
            color = SUCCESS_COLOR if info["outcome"] == "success" else FAILURE_COLOR
            panels = [
                draw_hand(rgb, T_world_tcp, width, T, K, self.hand, color)
                for rgb, T in zip(rendered, poses, strict=True)
            ]
            image = np.concatenate(panels, axis=1)
            label = f"{info['outcome']} {info.get('failure_reason') or ''} "
            label += info.get("grasped_object") or ""
            cv2.putText(image, label.strip(), (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1)
            cv2.imwrite(str(self.out / f"attempt_{k}_grasp.png"), image[..., ::-1])
        after = self.env.render()
        cv2.imwrite(str(self.out / f"attempt_{k}_after.png"), after[..., ::-1])


def play_live(
    config: ProtocolConfig, cell: Sequence[str], out: Path, export: Path | None = None
) -> list[dict]:
    """Play round 0 of a cell live with the config's one policy, drawing it into `out` (and
    exporting each observation under `export`); its attempt lines."""
    name, scene, materials, trajectory = cell
    env = make_env(config, scene, materials, trajectory, render_mode="rgb_array")
    try:
        policy = config.policy(name).build(env.unwrapped.workspace, env.unwrapped.hand)
        observer = DrawSteps(env, out, export=export)
        result = play_round(
            env, policy, config.seed, observer=observer, rmse_stride=config.rmse_stride
        )
    finally:
        env.close()
    return attempt_lines((*cell, 0), result)


def replay_logged(
    run_dir: Path, key: tuple, out: Path, export: Path | None = None
) -> tuple[list[dict], list[dict]]:
    """Replay a logged round of a run directory, drawing it into `out` (and exporting each
    observation under `export`); (its attempt lines, the replayed steps). SystemExit naming
    what the run has when it lacks the round."""
    try:
        config = load_config(run_dir)
        round_line, lines = load_round(run_dir, key)
    except (FileNotFoundError, MissingRoundError) as error:
        raise SystemExit(str(error)) from None
    env = make_env(config, *key[1:4], render_mode="rgb_array")
    try:
        observer = DrawSteps(env, out, export=export)
        replay = replay_round(env, lines, round_line=round_line, observer=observer)
    finally:
        env.close()
    (out / "replay.json").write_text(json.dumps(replay.steps, indent=1) + "\n")
    return lines, replay.steps


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="rgbgrasp-demo",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--replay", type=Path, help="a benchmark run directory")
    parser.add_argument("--method", default="gt-depth", help="a built-in method (or the run's)")
    parser.add_argument("--policy", metavar="MODULE:ATTR", help="your policy factory (live)")
    parser.add_argument("--scene", default="pile", choices=["pile", "packed"])
    parser.add_argument("--materials", default="mixed")
    parser.add_argument("--trajectory", default="approach")
    parser.add_argument("--round", type=int, default=0, help="round of the run (--replay)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (live)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="(./runs/demo)")
    parser.add_argument(
        "--export",
        type=Path,
        metavar="DIR",
        help="also write each attempt's observation to DIR/attempt_<k>/ (nerfstudio format)",
    )
    args = parser.parse_args(argv)
    if args.replay is not None:
        key = (args.method, args.scene, args.materials, args.trajectory, args.round)
        lines, steps = replay_logged(args.replay, key, args.out, args.export)
    else:
        config = benchmark_config(
            (args.method,), rounds=1, seed=args.seed, trajectories=(args.trajectory,)
        )
        if args.policy is not None:
            config = dataclasses.replace(config, policies=(user_policy_spec(args.policy),))
        cell = (config.policy_names[0], args.scene, args.materials, args.trajectory)
        lines = play_live(config, cell, args.out, args.export)
        steps = [{"matches": True} for _ in lines]
    for line, step in zip(lines, steps, strict=False):  # a diverged replay may end early
        flag = "" if step["matches"] else f"  REPLAY DIFFERS: {step['replayed']}"
        print(
            f"attempt {line['attempt']}: {line['outcome']} {line['failure_reason']} "
            f"{line.get('grasped_object') or ''}{flag}"
        )
    if args.replay is not None:
        print(f"{sum(s['matches'] for s in steps)} of {len(lines)} steps replayed as logged")
    print(f"images written to {args.out}/")
    if args.export is not None:
        print(f"observations exported to {args.export}/attempt_<k>/")


if __name__ == "__main__":
    main()
