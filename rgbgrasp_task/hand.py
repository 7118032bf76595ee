"""Geometry of a parallel-jaw hand, as boxes in the TCP frame: the one record the environment
builds its gripper checks from and the grasp detectors plan with.

The TCP frame is the grasp frame (`rgbgrasp_task.grasp`): origin between the fingertip pads'
centres, z along the approach, y along the closing direction. `PANDA_HAND` holds the Franka
Hand's numbers: an 80 mm stroke (0 to 40 mm per finger), the TCP 103.4 mm from the flange
(Franka's default flange-to-EE transform), and extents measured on the hand and finger meshes
that gymnasium-robotics ships (`kitchen_franka/franka_assets/meshes/collision/{hand,finger}.stl`)
at their real size: hand casing 63 x 204 x 92 mm (x, y, z), fingers 21 mm wide (x), up to 26 mm
thick (y), 54 mm long, their bases 58.4 mm below the flange, so the pads' tips are 8.8 mm beyond
the TCP and the casing's front face is 37.4 mm behind it. This project's MuJoCo environment
builds this hand by default (`fingers="franka"`: the finger meshes at their real size, collision
boxes fitted to them); `SIMULATED_PANDA_HAND` is the hand it builds with gymnasium-robotics'
fingers as shipped (`fingers="gymnasium-robotics"`), which runs logged before that option used.
`rgbgrasp_env.robot.FINGER_HANDS` maps each finger model to its record.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HandGeometry:
    """A two-finger hand as boxes in the TCP frame (metres). z > 0 is in front of the TCP."""

    max_width: float = 0.08
    """Largest opening between the fingers' inner faces."""
    finger_width: float = 0.021
    """Extent of a finger (and its pad) across the closing plane, along x."""
    finger_thickness: float = 0.018
    """Extent of a finger along y, from its inner (pad) face outwards, near the tip, where the
    fingers meet the clutter (the Franka finger tapers from 20 mm 18 mm behind its tip to 14 mm
    at it, 17 mm at the TCP); the 26 mm at the finger's base is inside the palm's footprint."""
    tip_z: float = 0.0088
    """z of the fingertips: how far they reach beyond the TCP."""
    palm_z: float = -0.0374
    """z of the hand casing's front face (where the fingers leave it), behind the TCP."""
    palm_width: float = 0.204
    """Extent of the hand casing along y (the closing axis)."""
    palm_thickness: float = 0.063
    """Extent of the hand casing along x."""
    palm_length: float = 0.092
    """Extent of the hand casing along z, behind its front face; the wrist and arm follow."""
    tcp_z_in_flange: float = 0.2104
    """TCP position along the Panda's link7 z axis (the flange sits 0.107 m along it): where a
    simulator or a robot puts the TCP frame on the arm."""

    @property
    def finger_length(self) -> float:
        """Free length of the fingers, from the casing's front face to the tips."""
        return self.tip_z - self.palm_z

    def __post_init__(self) -> None:
        if not 0.0 < self.max_width:
            raise ValueError("max_width must be positive")
        if not self.palm_z < 0.0 < self.tip_z:
            raise ValueError("need palm_z < 0 < tip_z: the TCP lies between the finger ends")
        if self.palm_width < self.max_width + 2 * self.finger_thickness:
            raise ValueError("the palm must span both open fingers")


PANDA_HAND = HandGeometry()
"""The Franka Emika Panda hand with its standard fingers (the environment's default)."""

SIMULATED_PANDA_HAND = HandGeometry(
    finger_width=0.037,
    finger_thickness=0.025,
    tip_z=0.04,
    palm_z=-0.047,
    palm_thickness=0.064,
    palm_width=0.208,
    palm_length=0.092,
    tcp_z_in_flange=0.22,
)
"""The Panda hand of gymnasium-robotics' model as shipped, whose finger meshes are scaled 1.75x
along and across the finger (longer and broader fingers; measured on the model, not taken from
the datasheet), with the TCP where the environment puts it for them: the hand of
`fingers="gymnasium-robotics"` and of every run logged before that option."""


HANDS: dict[str, HandGeometry] = {"panda": PANDA_HAND, "simulated": SIMULATED_PANDA_HAND}
"""Hands by the name a capture folder's `rgbgrasp.hand` (or `--hand`) gives: the real Franka
hand (the environment's default), and the environment's former 1.75x fingers."""


def hand_name(hand: HandGeometry) -> str | None:
    """The `HANDS` name of `hand`; None for a hand without one."""
    return next((name for name, h in HANDS.items() if h == hand), None)
