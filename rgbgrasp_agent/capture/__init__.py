"""Captures from outside the simulator: reading a folder of posed views in nerfstudio's format
into this project's frames (`folder`), and writing what the agent found on them (`outputs`).
`rgbgrasp_agent.from_images` is the command and the functions built on these."""

from rgbgrasp_agent.capture.folder import (
    HANDS,
    Capture,
    CaptureError,
    CaptureFormatError,
    DepthImageError,
    ImageSizeError,
    MissingImageError,
    NotARotationError,
    PoseNotMetricError,
    UnsupportedCameraError,
    WorkspaceNotInViewError,
    check_arrays,
    check_poses,
    read_capture,
)

__all__ = [
    "HANDS",
    "Capture",
    "CaptureError",
    "CaptureFormatError",
    "DepthImageError",
    "ImageSizeError",
    "MissingImageError",
    "NotARotationError",
    "PoseNotMetricError",
    "UnsupportedCameraError",
    "WorkspaceNotInViewError",
    "check_arrays",
    "check_poses",
    "read_capture",
]
