"""Settings of the antipodal detector: one frozen dataclass, a docstring under every field."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from rgbgrasp_task.hand import HandGeometry


@dataclass(frozen=True)
class AntipodalDetectorConfig:
    """Settings of `AntipodalGraspDetector`. Lengths in metres, angles in degrees."""

    settings_before_they_existed: ClassVar[dict[str, Any]] = {
        "min_chord_estimated": 0.0,
        "retry_contacts": 0,
        "plan_on_pads": False,
    }
    """What the code did before these settings existed, where their default does otherwise: a
    run recorded before (`rgbgrasp_task.config_record`) is not resumed with the new default."""
    settings_removed: ClassVar[dict[str, Any]] = {"finger_margin": 0.0, "tip_margin": 0.0}
    """Settings removed from the library after commit 96f0e41, at the value the code now always
    behaves as (`rgbgrasp_task.config_record`); `benchmarks/studies/README.md` says where each
    went."""

    hand: HandGeometry | None = None
    """The hand whose grasps are detected and checked for collision. None: the scene's hand
    (`SceneEstimate.hand`) in `detect`, the `hand` argument of `detect_points` there, and
    `PANDA_HAND` when neither gives one. A hand set here wins over both."""
    top_k: int = 32
    """How many grasps to return at most, after suppression."""
    seed: int = 0
    """Seed of the contact and direction sampling when a call gets none."""
    voxel_size: float = 0.003
    """Voxel edge for thinning the cloud; bounds the cost on dense clouds."""
    crop_margin: float = 0.05
    """Points this far outside the workspace still count as obstacles (never as contacts): a
    pile spills over the workspace's edges, and a finger that lands on the spilled part of an
    object fails the grasp as surely as one inside."""
    table_margin: float = 0.008
    """At most this thick a layer above the table top counts as table (a noisy cloud's table
    points scatter this far); see `table_margin_min`."""
    table_margin_min: float = 0.002
    """At least this thick a layer counts as table. Between the two, the layer is the table
    points' own spread (4 robust standard deviations above this minimum): an object's lowest
    part inside the layer is invisible to the collision checks, so the layer is kept as thin as
    the cloud allows and the hand never goes into it."""
    table_clearance: float = 0.003
    """Lowest allowed height of any hand corner above the table top (and never lower than the
    table layer)."""
    outlier_radius: float = 0.01
    """Radius of the floater test."""
    outlier_min_neighbors: int = 4
    """Points with fewer neighbours within `outlier_radius` are dropped as floaters."""
    normal_neighbors: int = 30
    """Neighbours in the PCA normal estimate; many, so that millimetre noise barely tilts them."""
    num_contacts: int = 256
    """Contact points sampled on the cloud."""
    retry_contacts: int = 1024
    """When a detection returns no grasp, it samples this many contacts afresh and tries once
    more; 0 (or no more than `num_contacts`): no second try (the default until 2026-12-23). A
    detection that finds grasps is unchanged. Where few candidates pass every check (a dense
    pile; a cloud whose walls the floor forbids), 256 contacts can miss them all: on the
    decision benchmark, 1024 found a grasp on 8 of the 22 states where the floored NeRF (two
    fits) and fused sensor depth found none, and 5 of those grasps held
    (`benchmarks/results/findings.md`, 2026-12-23, ninth session)."""
    cone_tilts: tuple[float, ...] = (0.0, 25.0, 50.0)
    """Tilts from straight down of the approach-direction rings; the last is the cone's edge."""
    cone_azimuths: int = 8
    """Directions per tilted ring."""
    closing_angles: int = 3
    """Evenly turned closing directions per approach, besides the antipodal one."""
    depths: tuple[float, ...] | None = None
    """TCP offsets (metres) behind the sampled contact along the approach; negative puts the
    TCP in front of it. None: five from the fingertips just past the contact to the casing
    just short of it (`candidate_depths`). One more per candidate puts the fingertips just
    above the table."""
    pixel_size: float = 0.0025
    """Cell of the front-depth maps and of the closing-axis profile."""
    palm_pool: int = 3
    """The casing check reads maps min-pooled by this factor (coarser but conservative)."""
    finger_clearance: float = 0.0075
    """Free gap left between the object and each open finger; part of the width. Generous, as
    the cloud's surface may lie inside the true one (noise, a simulator's convex hulls)."""
    min_finger_clearance: float = 0.004
    """The clearance shrinks to this for objects nearly as wide as the hand's opening."""
    gap_tolerance: float = 0.005
    """Holes up to this long along the closing axis are bridged (noise, missing points)."""
    palm_margin: float = 0.004
    """Material this close in front of the casing face counts as a collision."""
    min_chord: float = 0.004
    """Thinnest run of the maps' cells between the fingers worth grasping."""
    min_chord_estimated: float = 0.014
    """On a cloud that estimates the surfaces (a NeRF's, a depth sensor's, a user's; every one
    but the ground-truth oracle's, `SceneEstimate.true_surfaces`), the thinnest material
    between the pads a returned grasp may close on, measured on the points after the widths
    are tightened; 0: no floor beyond `min_chord` (the default until 2026-12-23). Against wall
    pinches (a bowl's or a cup's rim, a few millimetres thick), which an estimated cloud's
    grasps rarely hold: measured in `benchmarks/results/wall_pinches_by_chord.md` and
    `benchmarks/results/wall_pinches.md`."""
    min_depth: float = 0.01
    """Least reach of the fingertips past the first material between them: a pinch of a rim's
    top few millimetres slips. A hand at its floor reaches as deep as it can (see
    `plan_on_pads`)."""
    plan_on_pads: bool = True
    """Plan with the hand as it is, for low objects (lids, coasters, dominoes) as well: every
    ray's deepest candidate puts the hand's lowest point (any corner of the fingertips or the
    casing, the fingers at their widest) on the floor, `table_clearance` above the table, so a
    tilted approach goes as low as a straight one; a candidate there whose fingertips are
    within `min_depth` of the floor is deep enough when they reach `min_depth_at_floor` past
    the material, since no hand goes deeper; contacts are judged on the pads
    (`HandGeometry.pad_length`), not on the whole finger. False: the detector before
    2026-12-25: the deepest candidate puts the contact's column of the tips 2 mm above the
    floor, `min_depth` everywhere, contacts anywhere between the first material and the tips;
    it grasps nothing lower than about 15 mm (`benchmarks/results/low_objects.md`)."""
    min_depth_at_floor: float = 0.002
    """Least reach of the fingertips past the first material for a hand at its floor
    (`plan_on_pads`): the pads then hold all of a low object's side above the floor."""
    friction_cone: float = 35.0
    """Largest angle between a contact normal and the closing axis (friction coefficient 0.7)."""
    min_antipodal: float = 0.3
    """Smallest antipodal quality (mean over both contacts, in [0, 1]) of a returned grasp."""
    contact_radius: float = 0.006
    """Radius around a finger contact whose normals judge antipodality."""
    unseen_blocks_fingers: bool = True
    """Finger columns with no point at all (not even the table) count as blocked."""
    seen_cell: float = 0.01
    """Cell of the seen-columns grid: holes in the cloud smaller than this are not unseen."""
    observed_margin: float = 0.045
    """The cloud is taken to cover the workspace grown by this; only columns through that box
    can be unseen (beyond it the cloud was cropped, and nothing is known either way)."""
    min_table_points: int = 200
    """Below this many table points the cloud is taken to be cropped above the table, and
    `unseen_blocks_fingers` is not applied."""
    edge_window: int = 8
    """Cells inwards from each end of the run searched for the outline across the pad."""
    unknown_contact_quality: float = 0.25
    """Antipodal quality of a contact with no points within `contact_radius` (a hole, an unseen
    face), averaged with what the silhouette says there."""
    nms_distance: float = 0.02
    """TCPs closer than this may be duplicates."""
    nms_angle: float = 30.0
    """Axes closer than this may be duplicates."""
    weight_antipodal: float = 0.4
    """Score weight of antipodality."""
    weight_support: float = 0.35
    """Score weight of support."""
    weight_approach: float = 0.25
    """Score weight of approach verticality."""
    hand_x_hint: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """World direction the TCP x axis should lean towards, of the two equivalent finger orders:
    the hand's x at rest. For a Panda at the world origin reaching along +x (this project's
    layout), +x keeps the last wrist joint near the middle of its range."""
    batch_size: int = 4096
    """Candidates evaluated per vectorised batch (bounds memory)."""
