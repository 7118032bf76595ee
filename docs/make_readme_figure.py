"""Make the README's picture, `docs/readme_env_grasp.png`: a pile of mixed materials seen by the
environment's overview camera (`render_mode="rgb_array"`), with the grasp that the `gt-depth`
agent chooses there drawn on it, beside the first and last wrist-camera views that the agent
received, the same grasp drawn on each.

    python docs/make_readme_figure.py [--seed 0] [--out docs/readme_env_grasp.png]

With `--object-set low --scene packed --num-objects 3 --wrist-views-only` it draws a low
object's grasp on the two wrist views alone, at their size
(`benchmarks/results/low_object_grasp.png`, the picture of `benchmarks/results/low_objects.md`).

The grasp is drawn, not executed: the scene is the one `reset(seed)` builds. The overview
camera's pose comes from the MuJoCo model (it looks along its -z axis with y up) and becomes an
OpenCV camera-to-world pose with `rgbgrasp_task.frames.cv_from_gl`, its intrinsics from its
vertical field of view; pixel (0, 0) is the centre of the top-left pixel.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the ids)
from rgbgrasp_agent.capture.outputs import draw_grasps, views_with_grasps
from rgbgrasp_agent.policy import make_agent
from rgbgrasp_env.scene import OVERVIEW_CAMERA
from rgbgrasp_task.frames import cv_from_gl

OUT = Path(__file__).resolve().parent / "readme_env_grasp.png"
CROP_ROWS, CROP_COLUMNS = slice(40, 400), slice(120, 600)
"""The part of the (480, 640) overview image that the figure keeps."""
FIGURE_WIDTH = 600
"""Width of the written picture in pixels."""


def overview_camera(env: gym.Env, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(4, 4) OpenCV camera-to-world pose and (3, 3) K in pixels of the overview camera."""
    import mujoco  # after rgbgrasp_env, which chooses the OpenGL backend (MUJOCO_GL)

    world = env.unwrapped.world
    cam = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_CAMERA, OVERVIEW_CAMERA)
    T_world_gl = np.eye(4)
    T_world_gl[:3, :3] = world.data.cam_xmat[cam].reshape(3, 3)
    T_world_gl[:3, 3] = world.data.cam_xpos[cam]
    f = 0.5 * height / np.tan(0.5 * np.deg2rad(world.model.cam_fovy[cam]))
    K = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return cv_from_gl(T_world_gl), K


def make_figure(
    seed: int,
    scene: str = "pile",
    object_set: str = "test",
    num_objects: int = 5,
    wrist_views_only: bool = False,
) -> np.ndarray:
    """The picture as an (H, W, 3) uint8 RGB image (the two wrist views side by side, at
    their size, with `wrist_views_only`)."""
    env = gym.make(
        f"RGBGrasp/{scene.capitalize()}-v1",
        materials="mixed",
        render_mode="rgb_array",
        object_set=object_set,
        num_objects=num_objects,
    )
    try:
        workspace, hand = env.unwrapped.workspace, env.unwrapped.hand
        agent = make_agent("gt-depth", workspace, hand=hand)
        obs, info = env.reset(seed=seed)
        agent.reset()
        decision = agent.decide(obs, info)
        if decision.grasp is None:
            raise RuntimeError(f"gt-depth found no grasp on seed {seed}; try another --seed")
        overview = env.render()
        T_world_cam, K = overview_camera(env, *overview.shape[:2])
        left = draw_grasps(overview, [decision.grasp], T_world_cam, K, hand, decision.grasp)
        left = left[CROP_ROWS, CROP_COLUMNS]  # the robot and the table around the workspace
        views = views_with_grasps(
            obs["rgb"],
            obs["cam2world_cv"],
            obs["intrinsic_cv"],
            [decision.grasp],
            hand,
            decision.grasp,
        )
    finally:
        env.close()
    if wrist_views_only:
        return views
    # The two wrist views stacked, scaled to the overview's height.
    half = views.shape[1] // 2
    right = np.concatenate([views[:, :half], views[:, half:]], axis=0)
    scale = left.shape[0] / right.shape[0]
    right = cv2.resize(
        right, (round(right.shape[1] * scale), left.shape[0]), interpolation=cv2.INTER_AREA
    )
    figure = np.concatenate([left, right], axis=1)
    # Small enough for a README: under 300 KB as PNG.
    width = FIGURE_WIDTH
    height = round(figure.shape[0] * width / figure.shape[1])
    return cv2.resize(figure, (width, height), interpolation=cv2.INTER_AREA)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0, help="scene seed (%(default)s)")
    parser.add_argument("--out", type=Path, default=OUT, help="PNG to write (%(default)s)")
    parser.add_argument("--scene", default="pile", choices=["pile", "packed"])
    parser.add_argument("--object-set", default="test", help="a built-in set (%(default)s)")
    parser.add_argument("--num-objects", type=int, default=5, help="(%(default)s)")
    parser.add_argument("--wrist-views-only", action="store_true", help="no overview camera")
    args = parser.parse_args()
    figure = make_figure(
        args.seed, args.scene, args.object_set, args.num_objects, args.wrist_views_only
    )
    cv2.imwrite(str(args.out), cv2.cvtColor(figure, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out} ({figure.shape[1]} x {figure.shape[0]} px)")


if __name__ == "__main__":
    main()
