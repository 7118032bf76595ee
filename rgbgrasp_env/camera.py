"""The simulated wrist camera's pinhole model (intrinsics in pixels, and the MuJoCo field of view
it implies). Frames, look-at poses, projection and the OpenCV <-> MuJoCo/OpenGL flip are defined
once, for the environment and the agent alike, in `rgbgrasp_task.frames`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera with square pixels and no distortion; all values in pixels.

    The default matches a RealSense D415 colour stream cropped to 4:3: about 65 degrees of
    horizontal field of view (the D415 datasheet gives 69 x 42 degrees at 16:9).
    """

    width: int = 320
    height: int = 240
    fx: float = 251.2
    fy: float = 251.2
    cx: float = 159.5
    cy: float = 119.5

    @classmethod
    def from_hfov(cls, width: int, height: int, hfov_deg: float = 65.0) -> CameraIntrinsics:
        """Intrinsics with a horizontal field of view (degrees) and a centred principal point."""
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got width={width}, height={height}")
        if not 1.0 < hfov_deg < 179.0:
            raise ValueError(f"hfov_deg must lie in (1, 179), got {hfov_deg}")
        f = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=float)

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view in degrees: what a MuJoCo camera takes."""
        return math.degrees(2 * math.atan(0.5 * self.height / self.fy))
