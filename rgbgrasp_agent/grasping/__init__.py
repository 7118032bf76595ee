"""6-DoF grasp detection: the `GraspDetector` protocol and the `SceneEstimate` it receives, a
registry of detectors by name, the built-in antipodal detector (on the cloud) and an adapter for
VGN's published network (on a TSDF of the depth maps).

Frames and units: world frame, z up, table top at the workspace's lower z, metres. A grasp's
pose `T_world_tcp` has z along the approach and y along the finger closing direction, origin at
the TCP between the fingertip pads (`rgbgrasp_task.grasp`). `Grasp`, `HandGeometry` and the
pose conversions are defined once, in `rgbgrasp_task`, and re-exported here.

Detecting grasps (the agent builds the scene estimate from its reconstruction)::

    from rgbgrasp_agent.grasping import make_detector

    detector = make_detector("antipodal", top_k=16)     # plans with the scene's hand
    grasps = detector.detect(scene)                      # scene: a SceneEstimate
    points_only = detector.detect_points(points, workspace, hand=PANDA_HAND)

`detector.last_counts` says how many candidates survived each check of the last call, which is
where to look when a cloud gives no grasp. `rgbgrasp_task.hand_collision.in_collision(points,
grasp, table_z, hand, sweep)` is an exact (slow) check of one grasp against a cloud, for any
detector's output.

Your own detector is anything with `detect(scene, *, seed=None) -> list[Grasp]`. Read what it
needs from the scene: `scene.cloud.points` (built on first access only), or
`scene.depth_maps(stride)` with `scene.cam2world_cv` and `scene.intrinsics(stride)` (a TSDF or
image-based detector never pays for the cloud), `scene.workspace`, `scene.hand`. Register a
factory, or give a "module:attribute" entry point wherever a detector name is taken::

    from rgbgrasp_agent.grasping import Grasp, register_detector

    class HighestPointDetector:
        def __init__(self, width: float = 0.08):
            self.width = width

        def detect(self, scene, *, seed=None):
            points = scene.cloud.points
            top = points[np.argmax(points[:, 2])]
            pose = np.eye(4)
            pose[:3, :3] = np.diag([1.0, -1.0, -1.0])   # straight down, fingers close along -y
            pose[:3, 3] = top - [0.0, 0.0, 0.02]
            return [Grasp(pose, min(self.width, scene.hand.max_width), score=1.0)]

    register_detector("highest-point", HighestPointDetector)
    register_detector("my-net", "my_package.grasping:MyNetDetector")   # imported on first use
    detector = make_detector("highest-point", width=0.06)

Wrapping an external detector such as AnyGrasp: convert its output into `Grasp` records in
this package's TCP frame. AnyGrasp (graspnetAPI's `GraspGroup`) gives per grasp a centre
`translation`, a `rotation_matrix` whose first column is the approach and second the closing
axis, a `width`, a `depth` (how far the fingertips go past the centre) and a `score`. Our z is
their approach, our y their closing axis, and our TCP sits between the pads, `hand.tip_z`
behind the fingertips::

    from rgbgrasp_agent.grasping import Grasp, register_detector
    from rgbgrasp_task.rotations import frame_from_axes

    class AnyGraspDetector:
        def __init__(self, checkpoint_path: str, top_k: int = 32):
            from gsnet import AnyGrasp           # licensed SDK, not a dependency of this project
            self.net = AnyGrasp(make_cfg(checkpoint_path))  # make_cfg: your SDK settings
            self.net.load_net()
            self.top_k = top_k

        def detect(self, scene, *, seed=None):
            ws, hand, cloud = scene.workspace, scene.hand, scene.cloud
            lims = [ws.lower[0], ws.upper[0], ws.lower[1], ws.upper[1], ws.lower[2], ws.upper[2]]
            rgb = cloud.colors if cloud.colors is not None else np.full_like(cloud.points, 0.5)
            group, _ = self.net.get_grasp(
                cloud.points.astype(np.float32), rgb.astype(np.float32), lims=lims,
                apply_object_mask=True, collision_detection=True,
            )
            group = group.nms().sort_by_score()[: self.top_k]
            grasps = []
            for t, r, w, d, s in zip(group.translations, group.rotation_matrices,
                                     group.widths, group.depths, group.scores):
                pose = np.eye(4)
                pose[:3, :3] = frame_from_axes(approach=r[:, 0], closing=r[:, 1])
                pose[:3, 3] = t + (d - hand.tip_z) * r[:, 0]
                grasps.append(Grasp(pose, min(w, hand.max_width), float(s), float(d)))
            return grasps

    register_detector("anygrasp", AnyGraspDetector)

Check the SDK's own documentation for its exact call signature and frame before relying on
the sketch above; AnyGrasp expects the cloud in its camera frame in its own demos, so transform
points into the camera frame and the poses back if your version requires it.
"""

from rgbgrasp_agent.grasping.detector import GraspDetector, validate_point_cloud
from rgbgrasp_agent.grasping.registry import (
    DETECTORS,
    available_detectors,
    make_detector,
    register_detector,
    unregister_detector,
)
from rgbgrasp_agent.grasping.scene import PointCloud, SceneEstimate
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND, HandGeometry
from rgbgrasp_task.rotations import (
    matrix_from_quaternion,
    pose_from_position_quaternion,
    position_quaternion_from_pose,
    quaternion_from_matrix,
)

__all__ = [
    "DETECTORS",
    "PANDA_HAND",
    "SIMULATED_PANDA_HAND",
    "Grasp",
    "GraspDetector",
    "HandGeometry",
    "PointCloud",
    "SceneEstimate",
    "available_detectors",
    "make_detector",
    "matrix_from_quaternion",
    "pose_from_position_quaternion",
    "position_quaternion_from_pose",
    "quaternion_from_matrix",
    "register_detector",
    "unregister_detector",
    "validate_point_cloud",
]
