"""What `rgbgrasp_agent.from_images` writes: the ranked grasps as JSON, the reconstruction's cloud
as a PLY any viewer opens, and the top grasps drawn on two of the views.

Frames and units: grasps and points in the world frame of the capture's poses (the robot base
frame), metres; a grasp's TCP frame has z along the approach and y along the closing direction
(`rgbgrasp_task.grasp`); quaternions are w first.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rgbgrasp_task.frames import project
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import HandGeometry

_NUMBER_LIST = re.compile(r"\[\n\s*((?:-?[0-9][0-9.eE+-]*,?\s*)+)\]")

SELECTED_COLOR = (40, 210, 40)
"""RGB of the grasp the agent selected."""
OTHER_COLOR = (250, 190, 30)
"""RGB of the other top grasps."""
MIN_PANEL_WIDTH = 320
"""Views narrower than this are enlarged by an integer factor before drawing."""


def grasp_record(grasp: Grasp, rank: int, *, feasible: bool, selected: bool) -> dict[str, Any]:
    """One grasp as JSON: the TCP pose as a 4x4 and as position + quaternion (w, x, y, z)."""
    return {
        "rank": rank,
        "T_world_tcp": grasp.T_world_tcp.tolist(),
        "position_m": grasp.position.tolist(),
        "quaternion_wxyz": grasp.quaternion_wxyz.tolist(),
        "width_m": grasp.width,
        "score": grasp.score,
        "depth_m": grasp.depth,
        "feasible": feasible,
        "selected": selected,
    }


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """`payload` as indented JSON (numpy scalars and arrays become numbers and lists)."""

    def default(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, Path):
            return str(value)
        raise TypeError(f"{type(value).__name__} is not JSON-serialisable")

    text = json.dumps(payload, indent=1, default=default)
    # Lists of numbers on one line each (a 4x4 pose is four short lines, not twenty).
    text = _NUMBER_LIST.sub(lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
    path.write_text(text + "\n")


def cloud_colors(
    points: np.ndarray,
    rgb: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    cell_px: int = 4,
    tolerance_m: float = 0.01,
) -> np.ndarray:
    """(N, 3) uint8 colour of each world point: the mean over the views that see it of the pixel
    it projects to. A point is seen by a view when it lies inside the image and within
    `tolerance_m` of the nearest of the cloud's points that project into the same
    `cell_px`-pixel cell (a z-buffer of the cloud itself, so points hidden behind others take
    no colour from them). Points no view sees are grey."""
    points = np.asarray(points, dtype=float)
    n = len(points)
    total, count = np.zeros((n, 3)), np.zeros(n)
    if n == 0:
        return np.zeros((0, 3), np.uint8)
    _, h, w, _ = rgb.shape
    cells_w = w // cell_px + 1
    for view, T in zip(rgb, cam2world_cv, strict=True):
        uvz = project(points, T, intrinsic_cv)
        u = np.round(uvz[:, 0]).astype(np.int64)
        v = np.round(uvz[:, 1]).astype(np.int64)
        inside = (uvz[:, 2] > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        cell = np.where(inside, (v // cell_px) * cells_w + u // cell_px, 0)
        nearest = np.full((h // cell_px + 1) * cells_w, np.inf)
        np.minimum.at(nearest, cell[inside], uvz[inside, 2])
        seen = inside & (uvz[:, 2] <= nearest[cell] + tolerance_m)
        total[seen] += view[v[seen], u[seen]]
        count[seen] += 1
    colors = np.full((n, 3), 128.0)
    hit = count > 0
    colors[hit] = total[hit] / count[hit, None]
    return np.round(colors).astype(np.uint8)


def write_ply(path: Path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """A binary little-endian PLY of (N, 3) points (float32 x, y, z) with optional (N, 3) uint8
    colours (red, green, blue)."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.empty(len(points), dtype=fields)
    for k, name in enumerate("xyz"):
        vertices[name] = points[:, k]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(points)}"]
    header += ["property float x", "property float y", "property float z"]
    if colors is not None:
        colors = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
        for k, name in enumerate(("red", "green", "blue")):
            vertices[name] = colors[:, k]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(vertices.tobytes())


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(points (N, 3) float32, colours (N, 3) uint8 or None) of a PLY written by `write_ply`."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = int(next(line.split()[-1] for line in header if line.startswith("element vertex")))
    colored = "property uchar red" in header
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colored:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.frombuffer(data[end:], dtype=fields, count=n)
    points = np.stack([vertices[c] for c in "xyz"], axis=1)
    colors = np.stack([vertices[c] for c in ("red", "green", "blue")], axis=1) if colored else None
    return points, colors


def hand_polyline(T_world_tcp: np.ndarray, width: float, hand: HandGeometry) -> np.ndarray:
    """(8, 3) world points of the open hand seen from its side, as one polyline: a fingertip,
    down its finger to the palm, across the palm, up the other finger to its tip, back to the
    palm's centre and along the wrist (TCP frame: z approach, y closing)."""
    half, tip, palm = 0.5 * width, hand.tip_z, hand.palm_z
    local = np.array(
        [
            [0.0, half, tip],
            [0.0, half, palm],
            [0.0, 0.0, palm],
            [0.0, -half, palm],
            [0.0, -half, tip],
            [0.0, -half, palm],
            [0.0, 0.0, palm],
            [0.0, 0.0, palm - hand.palm_length],
        ]
    )
    T = np.asarray(T_world_tcp, dtype=float)
    return local @ T[:3, :3].T + T[:3, 3]


def draw_grasps(
    image: np.ndarray,
    grasps: Sequence[Grasp],
    T_world_cam: np.ndarray,
    K: np.ndarray,
    hand: HandGeometry,
    selected: Grasp | None = None,
) -> np.ndarray:
    """A copy of an RGB view with each grasp's hand outline drawn (`grasps` in rank order, the
    lowest rank drawn last, on top; `selected` green, the others amber, with their rank)."""
    out = np.ascontiguousarray(image).copy()
    scale = max(1, round(out.shape[1] / 320))
    for rank in reversed(range(len(grasps))):
        grasp = grasps[rank]
        uvz = project(hand_polyline(grasp.T_world_tcp, grasp.width, hand), T_world_cam, K)
        if np.any(uvz[:, 2] <= 1e-3):
            continue  # partly behind the camera
        is_selected = selected is not None and grasp == selected
        color = SELECTED_COLOR if is_selected else OTHER_COLOR
        pixels = np.round(uvz[:, :2]).astype(np.int32)
        cv2.polylines(out, [pixels.reshape(-1, 1, 2)], False, color, scale, cv2.LINE_AA)
        for tip in (pixels[0], pixels[4]):
            cv2.circle(out, (int(tip[0]), int(tip[1])), 2 * scale, color, -1, cv2.LINE_AA)
        label = (int(pixels[-1][0]) + 3, int(pixels[-1][1]))
        cv2.putText(out, str(rank + 1), label, cv2.FONT_HERSHEY_SIMPLEX, 0.4 * scale, color, 1)
    return out


def views_with_grasps(
    rgb: np.ndarray,
    cam2world_cv: np.ndarray,
    K: np.ndarray,
    grasps: Sequence[Grasp],
    hand: HandGeometry,
    selected: Grasp | None = None,
    views: Sequence[int] | None = None,
) -> np.ndarray:
    """Two views side by side (the first and the last, the widest baseline of a trajectory,
    unless `views` says which) with `grasps` drawn on each; RGB uint8."""
    chosen = list(views) if views is not None else sorted({0, len(rgb) - 1})
    # Small views are enlarged (nearest neighbour) so that the outlines stay legible.
    s = max(1, -(-MIN_PANEL_WIDTH // rgb.shape[2]))
    K_big = np.array(K, dtype=float)
    K_big[:2, :2] *= s
    K_big[:2, 2] = s * K_big[:2, 2] + 0.5 * (s - 1)  # pixel centres stay at integers
    panels = [
        draw_grasps(
            np.repeat(np.repeat(rgb[i], s, axis=0), s, axis=1),
            grasps,
            cam2world_cv[i],
            K_big,
            hand,
            selected,
        )
        for i in chosen
    ]
    for i, panel in zip(chosen, panels, strict=True):
        cv2.putText(panel, f"view {i}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
    return np.concatenate(panels, axis=1)


def write_rgb_png(path: Path, image: np.ndarray) -> None:
    """An RGB uint8 image as PNG (OpenCV writes BGR)."""
    if not cv2.imwrite(str(path), np.ascontiguousarray(image[..., ::-1])):
        raise OSError(f"could not write {path}")
