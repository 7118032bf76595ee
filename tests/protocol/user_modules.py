"""Sources of a user's policy and detector modules, written by tests into a folder that is put
on PYTHONPATH: code that is not part of the package, as a user would bring it."""

POLICY_MODULE = '''
import numpy as np

from rgbgrasp_task.grasp import grasp_action, no_grasp_action


class TopDownOnObjects:
    """Grasps straight down at the highest object still present (reads the ground truth)."""

    uses_ground_truth = True

    def __init__(self, workspace, width=0.08):
        self.workspace, self.width = workspace, width
        self.resets = 0

    def reset(self):
        self.resets += 1

    def act(self, obs, info=None):
        if info is None:
            raise ValueError("this oracle needs the environment's info")
        poses = np.asarray(info["gt_object_poses"])[np.asarray(info["gt_object_present"])]
        inside = [T for T in poses if self.workspace.contains(T[:3, 3], margin=0.02)]
        if not inside:
            return no_grasp_action()
        top = max(inside, key=lambda T: T[2, 3])
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach along world -z
        T[:3, 3] = top[:3, 3]
        return grasp_action(T, self.width)


def make(workspace, **options):
    return TopDownOnObjects(workspace, **options)
'''

DETECTOR_MODULE = '''
import numpy as np

from rgbgrasp_task.grasp import Grasp


class TopDetector:
    """One grasp straight down at the highest point of the cloud."""

    def __init__(self, depth=0.01):
        self.depth = depth

    def detect(self, scene, *, seed=None):
        points = scene.cloud.points
        if len(points) == 0:
            return []
        pose = np.eye(4)
        pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
        pose[:3, 3] = points[np.argmax(points[:, 2])] - [0.0, 0.0, self.depth]
        return [Grasp(pose, scene.hand.max_width, score=1.0)]
'''


def write_user_modules(folder) -> None:
    """Write `mypolicies.py` and `mydetectors.py` into `folder`."""
    (folder / "mypolicies.py").write_text(POLICY_MODULE)
    (folder / "mydetectors.py").write_text(DETECTOR_MODULE)
