"""Grasps from your own robot's images: the agent on a folder of posed RGB (or RGB-D) views in
nerfstudio's format, outside the simulator.

    python -m rgbgrasp_agent.from_images FOLDER --workspace X Y Z SIZE [--method rgbgrasp] \\
        [--detector NAME|MODULE:ATTR] [--detector-option K=V] [--reconstructor-option K=V] \\
        [--hand panda|simulated|HAND.json|MODULE:ATTR] [--depth-unit-scale M] --out OUT

    from rgbgrasp_agent.from_images import grasps_from_arrays, grasps_from_folder
    grasps, plan = grasps_from_folder("capture/", ((0.30, -0.15, 0.0), 0.30), method="rgbgrasp")
    grasps, plan = grasps_from_arrays(rgb, cam2world_cv, intrinsic_cv, workspace, depth=None)

The folder holds `transforms.json` and the images it names (`rgbgrasp_agent.capture.folder`
says exactly what is read): per frame a `file_path` relative to the folder and a
camera-to-world `transform_matrix` in the OpenGL camera convention (x right, y up, z back),
intrinsics `fl_x, fl_y, cx, cy, w, h` shared at the top level or per frame, and optionally a
`depth_file_path` per frame (a 16-bit PNG in `depth_unit_scale_factor` metres per unit,
default 0.001: millimetres) for `rgbd-single` and `rgbd-fused`. `applied_transform`, which
nerfstudio writes after COLMAP, is already in the poses: it is reported, never applied again.

Conventions, and what the poses must be:
- **The poses must be metric (metres) and in the robot base frame**, the frame the grasps come
  back in and the `--workspace` is given in (z up, the workspace an axis-aligned box on the
  table: lower corner X Y Z and edge SIZE, metres). A wrist camera's poses from the arm's
  forward kinematics and the hand-eye calibration are; COLMAP's (up to scale) and nerfstudio's
  auto-scaled ones are not. Poses are checked: a camera more than 2 m from the workspace, or
  one that does not look at it, is refused with the frame named (`CaptureError` subclasses).
- The conversion to this project's OpenCV cameras (x right, y down, z forward) happens in one
  place: `rgbgrasp_task.frames.cv_from_gl` on each `transform_matrix`; nerfstudio's principal
  point (top-left pixel centre at 0.5) becomes ours (at 0) by subtracting half a pixel.
- Grasps: `T_world_tcp` of the hand's TCP (between the fingertip pads; z along the approach, y
  along the closing direction), position in metres and quaternion (w, x, y, z), opening width
  in metres, score (higher is better). `grasps` are ranked: feasible ones (within reach of the
  workspace, opening within the hand's, not from below the table) first, each group by score;
  with the default selection rule the first is `plan.grasp`, the one the agent would execute.
- The hand is the real Franka hand (`PANDA_HAND`) unless `--hand` or the capture's
  `rgbgrasp.hand` says otherwise (`rgbgrasp_env.export` writes the environment's hand and the
  workspace there, which become the defaults). `--hand` takes what
  `rgbgrasp_task.hand.load_hand` reads: "panda", "simulated" (this project's former MuJoCo
  fingers), a JSON (or TOML) file giving every `HandGeometry` field in metres (your own
  gripper: `examples/hands/robotiq_2f85.json`, a Robotiq 2F-85), or a "module:attr" naming a
  `HandGeometry`. The detector plans with it, feasibility checks its opening, and the picture
  draws it.

Methods: every method that uses only RGB and poses (`rgbgrasp`, `rgbgrasp-no-rank`,
`instant-ngp`, or a user's reconstructor); `rgbd-single` / `rgbd-fused` when the capture has
depth images. The `gt-depth` oracle needs ground truth and is refused (a folder's
`ground_truth/` is never read). The agent is `rgbgrasp_agent.policy.make_agent`'s, so the same
views, poses and settings give the same grasps as in the simulator.

Writes to OUT: `grasps.json` (the ranked grasps, which one was selected or why none was, the
method and the parts that replaced its own as given (`detector`, `reconstructor`: a name or
the whole "module:attr"), the hand's name and fields, the workspace, what the reader did to
the capture, and the timing of each stage), `cloud.ply` (the reconstruction's cleaned points,
coloured from the views), and `views_with_grasps.png` (the top grasps' hand outlines on the
first and last view; the selected one green).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rgbgrasp_agent.capture.folder import (
    HANDS,
    Capture,
    CaptureError,
    DepthImageError,
    check_arrays,
    check_poses,
    read_capture,
)
from rgbgrasp_agent.capture.outputs import (
    cloud_colors,
    grasp_record,
    views_with_grasps,
    write_json,
    write_ply,
    write_rgb_png,
)
from rgbgrasp_agent.policy import METHODS, Plan, feasible, make_agent
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND, HandGeometry, load_hand
from rgbgrasp_task.hand import hand_name as named_hand
from rgbgrasp_task.options import parse_options
from rgbgrasp_task.workspace import Workspace, WorkspaceLike

DEPTH_METHODS = ("rgbd-single", "rgbd-fused")
"""Methods that read depth images (`depth_file_path`)."""
FRAME_NOTE = (
    "world frame of the capture's poses (the robot base frame), metres; TCP z along the "
    "approach, y along the closing direction; quaternion w, x, y, z"
)


class _RecordingDetector:
    """A detector that keeps the grasps of its last call (the agent keeps only its choice)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.grasps: list[Grasp] = []

    def detect(self, scene: Any, *, seed: int | None = None) -> list[Grasp]:
        self.grasps = list(self.inner.detect(scene, seed=seed))
        return self.grasps

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def resolve_hand(hand: str | HandGeometry | None, capture: Capture | None = None) -> HandGeometry:
    """The hand given (anything `rgbgrasp_task.hand.load_hand` reads: a `HandGeometry`, a
    name in `HANDS`, a .json / .toml file of its fields, a "module:attr"), else the capture's
    `rgbgrasp.hand`, else the real Franka hand."""
    if hand is not None:
        return load_hand(hand)
    name = capture.hand if capture is not None else None
    return PANDA_HAND if name is None else HANDS[name]


def hand_name(hand: HandGeometry) -> str:
    """The `HANDS` name of `hand`, or "custom"."""
    return named_hand(hand) or "custom"


def rank_grasps(
    grasps: Sequence[Grasp], workspace: WorkspaceLike, hand: HandGeometry
) -> list[Grasp]:
    """Feasible grasps first (`rgbgrasp_agent.policy.feasible`), each group by descending score
    (stable: equal scores keep the detector's order)."""
    return sorted(grasps, key=lambda g: (not feasible(g, workspace, hand.max_width), -g.score))


def _check_method(method: str | None, reconstructor: Any, depth: np.ndarray | None) -> None:
    if method is None or reconstructor is not None or method not in METHODS:
        return  # make_agent names an unknown method; a user's reconstructor reads what it reads
    name = METHODS.get(method).reconstructor
    if name == "gt-depth":
        raise ValueError(
            f"method {method!r} is the ground-truth ORACLE: a capture gives no ground truth "
            "(from_images never reads a folder's ground_truth/); choose an RGB or RGB-D method"
        )
    if name in DEPTH_METHODS and depth is None:
        raise DepthImageError(
            f"method {method!r} reads depth images, and the capture has none: give every frame "
            "a 'depth_file_path' (or depth=...), or use an RGB method (rgbgrasp, "
            "rgbgrasp-no-rank, instant-ngp)"
        )


def grasps_from_arrays(
    rgb: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    workspace: WorkspaceLike,
    *,
    method: str | None = "rgbgrasp",
    depth: np.ndarray | None = None,
    hand: str | HandGeometry | None = None,
    detector: Any = None,
    detector_options: Mapping[str, Any] | None = None,
    reconstructor: Any = None,
    reconstructor_options: Mapping[str, Any] | None = None,
    select: Any = None,
    prior: Callable[[np.ndarray], np.ndarray] | None = None,
    check: bool = True,
) -> tuple[list[Grasp], Plan]:
    """Ranked grasps (see `rank_grasps`) and the agent's `Plan` for posed views given as arrays.

    Args:
        rgb: (V, H, W, 3) uint8 views.
        cam2world_cv: (V, 4, 4) OpenCV camera-to-world poses `T_world_cam`, metres, robot base
            frame (the grasps come back in it).
        intrinsic_cv: (3, 3) K, pixels (pixel (0, 0) the centre of the top-left pixel).
        workspace: where the clutter is, robot base frame, metres (a `Workspace`, a
            `(lower, upper)` pair, or anything with `.lower` / `.upper`).
        method: a method of `rgbgrasp_agent.policy.METHODS` (None with `reconstructor`).
        depth: (V, H, W) z-depth in metres, 0 = invalid, for rgbd-single / rgbd-fused.
        hand: the executing hand: a `HandGeometry`, "panda" (default), "simulated", a .json /
            .toml file of its fields or a "module:attr" (`rgbgrasp_task.hand.load_hand`).
        detector, detector_options, reconstructor, reconstructor_options, select, prior: as
            `make_agent` takes them (names, "module:attr" entry points or objects).
        check: check the poses against the workspace (`check_poses`).
    """
    rgb, poses, k, depth = check_arrays(rgb, cam2world_cv, intrinsic_cv, depth)
    ws = Workspace.coerce(workspace)
    if check:
        check_poses(poses, k, rgb.shape[1:3], ws)
    _check_method(method, reconstructor, depth)
    the_hand = resolve_hand(hand)
    agent = make_agent(
        method,
        ws,
        hand=the_hand,
        reconstructor=reconstructor,
        detector=detector,
        select=select,
        reconstructor_options=reconstructor_options,
        detector_options=detector_options,
        prior=prior,
    )
    recorder = _RecordingDetector(agent.detector)
    agent.detector = recorder
    obs = {"rgb": rgb, "cam2world_cv": poses, "intrinsic_cv": k}
    if depth is not None:
        obs["sensor_depth"] = depth
    start = time.perf_counter()
    plan = agent.decide(obs)
    plan.timing["decide_s"] = time.perf_counter() - start
    return rank_grasps(recorder.grasps, ws, the_hand), plan


@dataclass
class FolderResult:
    """Everything `run_folder` made: the capture read, the ranked grasps, the plan, and the
    workspace and hand used."""

    capture: Capture
    grasps: list[Grasp]
    plan: Plan
    workspace: Workspace
    hand: HandGeometry


def run_folder(
    folder: str | Path,
    workspace: WorkspaceLike | None = None,
    *,
    hand: str | HandGeometry | None = None,
    depth_unit_scale: float | None = None,
    **options: Any,
) -> FolderResult:
    """`grasps_from_folder` with the capture, workspace and hand it used."""
    start = time.perf_counter()
    capture = read_capture(folder, depth_unit_scale)
    if workspace is None and capture.workspace is None:
        raise CaptureError(
            f"no workspace: {folder} states none (rgbgrasp.workspace in transforms.json); give "
            "workspace= (--workspace X Y Z SIZE: lower corner and edge, metres, robot base frame)"
        )
    ws = Workspace.coerce(workspace) if workspace is not None else capture.workspace
    the_hand = resolve_hand(hand, capture)
    check_poses(
        capture.cam2world_cv, capture.intrinsic_cv, capture.image_size, ws, capture.file_paths
    )
    load_s = time.perf_counter() - start
    grasps, plan = grasps_from_arrays(
        capture.rgb,
        capture.cam2world_cv,
        capture.intrinsic_cv,
        ws,
        depth=capture.depth,
        hand=the_hand,
        check=False,
        **options,
    )
    plan.timing["load_s"] = load_s
    return FolderResult(capture, grasps, plan, ws, the_hand)


def grasps_from_folder(
    folder: str | Path,
    workspace: WorkspaceLike | None = None,
    *,
    method: str | None = "rgbgrasp",
    hand: str | HandGeometry | None = None,
    depth_unit_scale: float | None = None,
    **options: Any,
) -> tuple[list[Grasp], Plan]:
    """Ranked grasps and the agent's `Plan` for the capture in `folder` (nerfstudio format).

    `workspace` (robot base frame, metres) and `hand` default to the capture's `rgbgrasp` key,
    then (hand) to the real Franka hand; `depth_unit_scale` (metres per depth-image unit)
    overrides the capture's; `options` go to `grasps_from_arrays` (detector, detector_options,
    reconstructor, reconstructor_options, select, prior). A problem with the folder is a
    `rgbgrasp_agent.capture.CaptureError` naming the frame and why.
    """
    result = run_folder(
        folder, workspace, hand=hand, depth_unit_scale=depth_unit_scale, method=method, **options
    )
    return result.grasps, result.plan


def write_outputs(
    out: str | Path,
    result: FolderResult,
    *,
    method: str | None,
    top_k: int = 5,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write `grasps.json`, `cloud.ply` and `views_with_grasps.png` of `result` into `out`;
    the JSON written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    plan, capture, ws, hand = result.plan, result.capture, result.workspace, result.hand
    scene = plan.scene
    points = scene.cloud.points if scene is not None else np.zeros((0, 3))
    colors = cloud_colors(points, capture.rgb, capture.cam2world_cv, capture.intrinsic_cv)
    write_ply(out / "cloud.ply", points, colors)
    picture = views_with_grasps(
        capture.rgb,
        capture.cam2world_cv,
        capture.intrinsic_cv,
        result.grasps[:top_k],
        hand,
        plan.grasp,
    )
    write_rgb_png(out / "views_with_grasps.png", picture)
    selected = next((i for i, g in enumerate(result.grasps) if g == plan.grasp), None)
    records = [
        grasp_record(g, i + 1, feasible=feasible(g, ws, hand.max_width), selected=i == selected)
        for i, g in enumerate(result.grasps)
    ]
    timing = dict(plan.timing)
    timing["write_s"] = time.perf_counter() - start
    payload = {
        "method": method,
        "frame": FRAME_NOTE,
        "hand": hand_name(hand),
        "hand_geometry_m": dataclasses.asdict(hand),
        "workspace": {"lower": list(ws.lower), "size": ws.size},
        "selected_rank": None if selected is None else selected + 1,
        "no_grasp_reason": plan.no_grasp_reason,
        "num_points": len(points),
        "grasps": records,
        "timing": timing,
        "capture": {
            "folder": None if capture.folder is None else str(capture.folder),
            "num_views": len(capture.rgb),
            "image_size_hw": list(capture.image_size),
            "depth": capture.depth is not None,
            "applied_transform": capture.applied_transform,
            "notes": capture.notes,
        },
        **dict(extra or {}),
    }
    write_json(out / "grasps.json", payload)
    return payload


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m rgbgrasp_agent.from_images",
        description=__doc__.split("\n\n")[0],
        epilog="Poses must be metric and in the robot base frame, the frame of --workspace and "
        "of the grasps written (see the module docstring for every convention).",
    )
    parser.add_argument("folder", type=Path, help="folder with transforms.json (nerfstudio)")
    parser.add_argument(
        "--workspace",
        nargs=4,
        type=float,
        metavar=("X", "Y", "Z", "SIZE"),
        help="lower corner and edge of the workspace cube, metres, robot base frame (default: "
        "the capture's rgbgrasp.workspace)",
    )
    parser.add_argument("--method", default="rgbgrasp", help="a method of the agent")
    parser.add_argument("--detector", help="replace the method's detector (name or MODULE:ATTR)")
    parser.add_argument("--detector-option", action="append", default=[], metavar="K=V")
    parser.add_argument("--reconstructor", help="replace the reconstructor (name or MODULE:ATTR)")
    parser.add_argument("--reconstructor-option", action="append", default=[], metavar="K=V")
    parser.add_argument(
        "--hand",
        metavar="NAME|FILE|MODULE:ATTR",
        help=f"the executing hand: {' or '.join(sorted(HANDS))}, a .json / .toml file of every "
        "HandGeometry field (metres; examples/hands/robotiq_2f85.json) or a module:attr "
        "(default: the capture's rgbgrasp.hand, else panda, the real Franka hand)",
    )
    parser.add_argument(
        "--depth-unit-scale",
        type=float,
        metavar="M",
        help="metres per depth-image unit, overriding the capture's depth_unit_scale_factor",
    )
    parser.add_argument("--top-k", type=int, default=5, help="grasps drawn on the views")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    return parser


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    workspace = None
    if args.workspace is not None:
        x, y, z, size = args.workspace
        workspace = Workspace((x, y, z), size)
    try:
        result = run_folder(
            args.folder,
            workspace,
            hand=args.hand,
            depth_unit_scale=args.depth_unit_scale,
            method=args.method,
            detector=args.detector,
            detector_options=parse_options(args.detector_option),
            reconstructor=args.reconstructor,
            reconstructor_options=parse_options(args.reconstructor_option),
        )
    except (ValueError, RuntimeError) as error:  # CaptureError is a ValueError
        raise SystemExit(f"error: {error}") from None
    parts = {"detector": args.detector, "reconstructor": args.reconstructor}  # None: the method's
    payload = write_outputs(args.out, result, method=args.method, top_k=args.top_k, extra=parts)
    timing = payload["timing"]
    print(
        f"{len(result.capture.rgb)} views {result.capture.image_size[1]}x"
        f"{result.capture.image_size[0]}, method {args.method}, hand {payload['hand']}: "
        f"reconstruct {timing['reconstruct_s']:.1f} s, detect {timing['detect_s']:.1f} s, "
        f"{len(result.grasps)} grasps"
    )
    for note in result.capture.notes:
        print(f"note: {note}")
    grasp = result.plan.grasp
    if grasp is None:
        print(f"no grasp: {result.plan.no_grasp_reason}")
    else:
        p, q = np.round(grasp.position, 4).tolist(), np.round(grasp.quaternion_wxyz, 4).tolist()
        print(
            f"selected: position {p} m, quaternion wxyz {q}, width {grasp.width:.4f} m, "
            f"score {grasp.score:.3f}"
        )
    print(f"wrote {args.out}/grasps.json, cloud.ply, views_with_grasps.png")
    return payload


if __name__ == "__main__":
    main()
