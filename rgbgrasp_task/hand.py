"""Geometry of a parallel-jaw hand, as boxes in the TCP frame: the one record the environment
builds its gripper checks from and the grasp detectors plan with.

The TCP frame is the grasp frame (`rgbgrasp_task.grasp`): origin between the fingertip pads'
centres, z along the approach, y along the closing direction. `PANDA_HAND` holds the Franka Hand's
numbers: an 80 mm stroke (0 to 40 mm per finger), the TCP 103.4 mm from the flange (Franka's default
flange-to-EE transform), and extents measured on the hand and finger meshes that gymnasium-robotics
ships (`kitchen_franka/franka_assets/meshes/collision/{hand,finger}.stl`) at their real size: hand
casing 63 x 204 x 92 mm (x, y, z), fingers 21 mm wide (x), up to 26 mm thick (y), 54 mm long, their
bases 58.4 mm below the flange, so the pads' tips are 8.8 mm beyond the TCP and the casing's front
face is 37.4 mm behind it; the pad (the flat inner face the fingers close with) runs 18.5 mm back
from the tip, and the inner face recedes behind it, 2.5 mm at the finger's base
(`rgbgrasp_env.robot.finger_pad_length` measures it on the mesh). This project's MuJoCo environment
builds this hand by default (`fingers="franka"`: the finger meshes at their real size, collision
boxes fitted to them); `SIMULATED_PANDA_HAND` is the hand it builds with gymnasium-robotics' fingers
as shipped (`fingers="gymnasium-robotics"`), which runs logged before that option used.
`rgbgrasp_env.robot.FINGER_HANDS` maps each finger model to its record.

Another hand is a `HandGeometry` of its own numbers; `load_hand` reads one from a name in
`HANDS`, a JSON or TOML file of the record's fields, or a "module:attr" entry point, which is
what the capture-folder command's `--hand` takes (`examples/hands/robotiq_2f85.json` is a
Robotiq 2F-85's; `examples/hands/README.md` gives the source of each number).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from rgbgrasp_task.registry import resolve_entry_point

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: JSON hand files only
    tomllib = None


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
    pad_length: float = 0.0185
    """Length of the pads, the fingers' gripping surface, from the tips back along z: the
    contacts of a grasp lie between `tip_z - pad_length` and `tip_z`. A low object is held
    on the pads' last millimetres while the tips stay clear of the table."""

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
        if not 0.0 < self.pad_length <= self.finger_length + 1e-12:
            raise ValueError("need 0 < pad_length <= tip_z - palm_z: the pads are on the fingers")

    @property
    def pad_z(self) -> float:
        """z of the pads' back end: contacts lie between it and `tip_z`."""
        return self.tip_z - self.pad_length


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
    pad_length=0.032,
)
"""The Panda hand of gymnasium-robotics' model as shipped, whose finger meshes are scaled 1.75x
along and across the finger (longer and broader fingers, the pad 1.75 x 18.5 mm; measured on the
model, not taken from the datasheet), with the TCP where the environment puts it for them: the hand
of `fingers="gymnasium-robotics"` and of every run logged before that option."""


HANDS: dict[str, HandGeometry] = {"panda": PANDA_HAND, "simulated": SIMULATED_PANDA_HAND}
"""Hands by the name a capture folder's `rgbgrasp.hand` (or `--hand`) gives: the real Franka
hand (the environment's default), and the environment's former 1.75x fingers."""


def hand_name(hand: HandGeometry) -> str | None:
    """The `HANDS` name of `hand`; None for a hand without one."""
    return next((name for name, h in HANDS.items() if h == hand), None)


HAND_FILE_SUFFIXES = (".json", ".toml")
"""Suffixes of the files `load_hand` reads."""


def hand_from_fields(fields: object, source: str = "hand") -> HandGeometry:
    """A `HandGeometry` of a mapping that gives every one of its fields (metres), no other key:
    a hand file's contents. ValueError naming `source` and the missing, unknown or non-numeric
    keys (a field left out would otherwise take the Panda's value unnoticed)."""
    if not isinstance(fields, dict):
        raise ValueError(f"{source}: a hand must be a table of HandGeometry fields")
    names = [f.name for f in dataclasses.fields(HandGeometry)]
    missing = [n for n in names if n not in fields]
    unknown = sorted(set(fields) - set(names))
    if missing or unknown:
        raise ValueError(
            f"{source}: a hand file gives every HandGeometry field in metres ({', '.join(names)})"
            + (f"; missing: {', '.join(missing)}" if missing else "")
            + (f"; unknown: {', '.join(unknown)}" if unknown else "")
        )
    values = {}
    for name in names:
        value = fields[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{source}: {name} must be a number (metres), got {value!r}")
        values[name] = float(value)
    try:
        return HandGeometry(**values)
    except ValueError as error:
        raise ValueError(f"{source}: {error}") from None


def load_hand(spec: str | HandGeometry) -> HandGeometry:
    """The hand `spec` names: a `HandGeometry` as it is; a name in `HANDS` ("panda",
    "simulated"); a path of a .json or .toml file holding every `HandGeometry` field at its top
    level (`hand_from_fields`); or a "module:attr" entry point naming a `HandGeometry` or a
    callable that returns one. ValueError saying which of these `spec` failed to be."""
    if isinstance(spec, HandGeometry):
        return spec
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"a hand is a name, a file or a module:attr, got {spec!r}")
    if spec in HANDS:
        return HANDS[spec]
    path = Path(spec)
    if path.suffix.lower() in HAND_FILE_SUFFIXES:
        if not path.is_file():
            raise ValueError(f"hand file {spec} does not exist")
        try:
            if path.suffix.lower() == ".toml":
                if tomllib is None:
                    raise ValueError("TOML needs Python 3.11 (tomllib): give the hand as JSON")
                fields = tomllib.loads(path.read_text())
            else:
                fields = json.loads(path.read_text())
        except (ValueError, UnicodeDecodeError) as error:  # JSON's and TOML's decode errors
            raise ValueError(f"hand file {spec}: {error}") from None
        return hand_from_fields(fields, f"hand file {spec}")
    if ":" in spec:
        found = resolve_entry_point(spec)
        if callable(found) and not isinstance(found, HandGeometry):
            found = found()
        if not isinstance(found, HandGeometry):
            raise ValueError(f"hand {spec} is a {type(found).__name__}, not a HandGeometry")
        return found
    raise ValueError(
        f"hand {spec!r} is none of: a name in {sorted(HANDS)}, a .json or .toml file of the "
        "HandGeometry fields, a module:attr"
    )
