"""The grasping agent: reconstruct the scene from the views, detect grasps on its point cloud,
select one, and answer the clutter-removal environment's action; plus the named methods that the
benchmark compares, which share everything but the reconstruction.

Methods (`make_agent(name, workspace, detector=...)`):

- `rgbgrasp`: NeRF with the proposal sampler and the depth rank loss against the monocular
  depth prior that `rgbgrasp_agent.depth_prior` ships (`prior=` plugs in your own; without
  shipped weights `available_methods()` leaves the method out);
- `rgbgrasp-no-rank`: the same NeRF without the rank loss; `instant-ngp`: occupancy-grid
  sampling, photometric loss only;
- `rgbd-single` / `rgbd-fused`: simulated sensor depth of the last view / of all views fused;
- `gt-depth`: **ORACLE, ground-truth depth**. It is the only method that reads the
  environment's `info` (`info["gt_depth"]`); `act(obs, info)` forwards `info` to no other
  reconstructor. Its numbers are the ceiling of perception, not a method a robot can run.

Using it with the environment (the detector should model the hand that executes the grasps;
for this project's simulator that is `SIMULATED_PANDA_HAND`)::

    import gymnasium as gym
    import rgbgrasp_env
    from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND, make_detector
    from rgbgrasp_agent.policy import make_agent

    env = gym.make("RGBGrasp/Pile-v0", sensor_depth=True)   # the RGB-D baselines need it
    agent = make_agent("rgbd-fused", env.unwrapped.workspace,
                       detector=make_detector("antipodal", hand=SIMULATED_PANDA_HAND))
    obs, info = env.reset(seed=0)
    agent.reset()          # a new round (a warm-started NeRF forgets the last one)
    terminated = False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs))

The NeRF methods train from scratch on every observation, as the paper does; with
`reconstructor_options={"warm_start_steps": 100}` each attempt after the first of a round
continues from the previous NeRF for 100 steps instead: a third of the time, but a lifted
object can survive as a ghost that grasps close on (`benchmarks/results/nerf_warm_start.md`;
the clutter benchmark trains from scratch).

Plugging in your own parts: a detector is anything with `detect(points, workspace) -> [Grasp]`
(see `rgbgrasp_agent.grasping`), a reconstructor anything with `uses_ground_truth = False` and
`reconstruct(obs) -> Reconstruction` (see `rgbgrasp_agent.reconstruction`), a selection rule a
callable `(grasps, workspace) -> Grasp | None`::

    from rgbgrasp_agent.grasping import Grasp
    from rgbgrasp_agent.policy import GraspingAgent
    from rgbgrasp_agent.reconstruction import DepthMapReconstruction

    class TopPointDetector:
        def detect(self, points, workspace, *, normals=None, colors=None, seed=None):
            pose = np.eye(4)
            pose[:3, :3] = np.diag([1.0, -1.0, -1.0])          # approach straight down
            pose[:3, 3] = points[np.argmax(points[:, 2])] - [0.0, 0.0, 0.01]
            return [Grasp(pose, 0.08, score=1.0)]

    class LastViewSensor:
        uses_ground_truth = False

        def reconstruct(self, obs):
            last = len(obs["rgb"]) - 1
            return DepthMapReconstruction({last: obs["sensor_depth"][last]},
                                          obs["cam2world_cv"], obs["intrinsic_cv"])

    agent = GraspingAgent(LastViewSensor(), TopPointDetector(), workspace)
    agent = make_agent("rgbd-fused", workspace, detector=TopPointDetector())  # swap one part
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbgrasp_agent.grasping import Grasp, GraspDetector, make_detector, workspace_bounds
from rgbgrasp_agent.reconstruction import Reconstruction, Reconstructor, make_reconstructor

MAX_WIDTH_M = 0.08
"""The Panda hand's largest opening, metres (the environment refuses wider)."""
REACH_MARGIN_M = 0.05
"""A grasp's TCP may lie this far outside the workspace (the environment's safety limit)."""

SelectRule = Callable[[Sequence[Grasp], Any], "Grasp | None"]


def feasible(grasp: Grasp, workspace: Any, max_width: float = MAX_WIDTH_M) -> bool:
    """Whether the robot can execute `grasp`: TCP within the workspace grown by
    `REACH_MARGIN_M`, opening within the hand's, approach not from below the table top."""
    lower, upper = workspace_bounds(workspace)
    p = grasp.position
    inside = bool(np.all(p >= lower - REACH_MARGIN_M) and np.all(p <= upper + REACH_MARGIN_M))
    return inside and 0.0 < grasp.width <= max_width and float(grasp.approach[2]) <= 0.0


def select_best_feasible(grasps: Sequence[Grasp], workspace: Any) -> Grasp | None:
    """The highest-scored grasp that `feasible` accepts; None when there is none."""
    ranked = sorted(grasps, key=lambda g: -g.score)
    return next((g for g in ranked if feasible(g, workspace)), None)


def select_best(grasps: Sequence[Grasp], workspace: Any) -> Grasp | None:
    """The highest-scored grasp, feasible or not (to study the detector alone)."""
    return max(grasps, key=lambda g: g.score, default=None)


SELECT_RULES: dict[str, SelectRule] = {
    "best-feasible": select_best_feasible,
    "best": select_best,
}
"""Selection rules by name."""


@dataclass
class Plan:
    """What the agent decided on one observation, and how long each stage took."""

    action: dict[str, Any]
    """The environment action: `grasp_pose` (7,) TCP xyz (m, world) + quaternion wxyz, `width`
    (1,) m, `no_grasp` 0 | 1."""
    grasp: Grasp | None
    """The selected grasp; None for "no grasp"."""
    num_grasps: int
    """How many grasps the detector returned."""
    num_points: int
    """Points in the cloud handed to the detector."""
    reconstruction: Reconstruction | None
    """The reconstruction (kept for evaluation, e.g. depth RMSE)."""
    no_grasp_reason: str = ""
    """"" when a grasp was selected, else "empty_cloud", "no_grasp_detected" or "none_feasible"."""
    timing: dict[str, float] = field(default_factory=dict)
    """Seconds per stage: `reconstruct_s`, `cloud_s`, `detect_s`, `select_s`."""


def no_grasp_action() -> dict[str, Any]:
    """The action that tells the environment there is nothing left to grasp."""
    return {
        "grasp_pose": np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        "width": np.zeros(1),
        "no_grasp": 1,
    }


class GraspingAgent:
    """Reconstruct -> point cloud -> detect -> select: a policy for `RGBGrasp/*-v0`.

    Args:
        reconstructor: views -> `Reconstruction` (a `Reconstructor`).
        detector: point cloud -> ranked grasps (a `GraspDetector`). Give it the geometry of the
            hand that executes the grasps.
        workspace: where to look and grasp: anything with `.lower`/`.upper` (metres, world) or a
            `(lower, upper)` pair.
        select: a rule name from `SELECT_RULES` or a callable `(grasps, workspace) -> Grasp | None`.
        detect_seed: seed handed to the detector on every call (same cloud, same grasps).
    """

    def __init__(
        self,
        reconstructor: Reconstructor,
        detector: GraspDetector,
        workspace: Any,
        select: str | SelectRule = "best-feasible",
        detect_seed: int = 0,
    ) -> None:
        self.reconstructor = reconstructor
        self.detector = detector
        self.workspace = workspace
        workspace_bounds(workspace)  # fail now on a malformed workspace
        if isinstance(select, str):
            if select not in SELECT_RULES:
                raise KeyError(f"no selection rule {select!r}; choose from {sorted(SELECT_RULES)}")
            select = SELECT_RULES[select]
        self.select = select
        self.detect_seed = detect_seed

    @property
    def uses_ground_truth(self) -> bool:
        """True for the oracle: `act` needs the environment's `info` (ground-truth depth)."""
        return bool(getattr(self.reconstructor, "uses_ground_truth", False))

    def reset(self) -> None:
        """Start of a clutter-removal round (call after `env.reset`): parts that carry state
        from one attempt to the next (a warm-started NeRF) forget it."""
        for part in (self.reconstructor, self.detector):
            reset = getattr(part, "reset", None)
            if callable(reset):
                reset()

    def plan(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> Plan:
        """Decide on one observation; `info` is read only by a ground-truth oracle reconstructor
        (and must then hold `gt_depth`), never by any other."""
        if self.uses_ground_truth:
            if info is None or "gt_depth" not in info:
                raise ValueError(
                    "this agent's reconstructor is the ground-truth oracle: pass the "
                    "environment's info (with 'gt_depth') to act/plan"
                )
            obs = {**obs, "gt_depth": info["gt_depth"]}
        timing: dict[str, float] = {}
        t0 = time.perf_counter()
        reconstruction = self.reconstructor.reconstruct(obs)
        t1 = time.perf_counter()
        cloud = reconstruction.point_cloud(self.workspace)
        t2 = time.perf_counter()
        timing.update(reconstruct_s=t1 - t0, cloud_s=t2 - t1)
        if len(cloud) == 0:
            timing.update(detect_s=0.0, select_s=0.0)
            return Plan(no_grasp_action(), None, 0, 0, reconstruction, "empty_cloud", timing)
        grasps = self.detector.detect(cloud, self.workspace, seed=self.detect_seed)
        t3 = time.perf_counter()
        grasp = self.select(grasps, self.workspace)
        timing.update(detect_s=t3 - t2, select_s=time.perf_counter() - t3)
        if grasp is None:
            reason = "none_feasible" if grasps else "no_grasp_detected"
            return Plan(
                no_grasp_action(), None, len(grasps), len(cloud), reconstruction, reason, timing
            )
        action = {"grasp_pose": grasp.pose7(), "width": np.array([grasp.width]), "no_grasp": 0}
        return Plan(action, grasp, len(grasps), len(cloud), reconstruction, "", timing)

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> dict:
        """The environment action for `obs` (see `Plan.action`)."""
        return self.plan(obs, info).action


class VectorAgents:
    """Agents for a Gymnasium vector environment (`gym.make_vec`): one agent per
    sub-environment, acting on the batched observations.

    Each sub-environment has its own agent, so parts that keep state from one attempt to the
    next (a warm-started NeRF) keep it per round. Written for the vector environments' default
    autoreset (`AutoresetMode.NEXT_STEP`): the step after a sub-environment's round ended resets
    it and ignores its action, so pass that step's `ended` and the agent of such a
    sub-environment is reset instead of planning::

        envs = gym.make_vec("RGBGrasp/Pile-v0", num_envs=2, sensor_depth=True)
        workspace = rgbgrasp_env.Workspace()  # the environments' default
        agents = VectorAgents([
            make_agent("rgbd-fused", workspace,
                       detector=make_detector("antipodal", hand=SIMULATED_PANDA_HAND))
            for _ in range(2)
        ])
        obs, info = envs.reset(seed=0)
        ended = np.zeros(2, bool)
        for _ in range(10):
            obs, reward, terminated, truncated, info = envs.step(agents.act(obs, info, ended))
            ended = terminated | truncated
    """

    def __init__(self, agents: Sequence[GraspingAgent]) -> None:
        if not agents:
            raise ValueError("VectorAgents needs one agent per sub-environment, got none")
        if len({id(a) for a in agents}) != len(agents):
            raise ValueError("give each sub-environment its own agent object")
        self.agents = list(agents)
        self.last_plans: list[Plan | None] = [None] * len(self.agents)
        """The plan of each sub-environment at the last `act` (None where it was reset)."""

    def act(
        self,
        obs: Mapping[str, np.ndarray],
        info: Mapping[str, Any] | None = None,
        ended: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """The batched action for batched `obs` (every array with a leading sub-environment
        axis); `info` the vector env's info (read only by a ground-truth oracle); `ended` (N,)
        bool, the previous step's `terminated | truncated`."""
        n = len(self.agents)
        sizes = {k: len(v) for k, v in obs.items()}
        if set(sizes.values()) != {n}:
            raise ValueError(f"observations must be batched over {n} sub-environments: {sizes}")
        ended = np.zeros(n, bool) if ended is None else np.asarray(ended, bool).reshape(-1)
        if ended.shape != (n,):
            raise ValueError(
                f"ended must have one entry per sub-environment ({n}), got {ended.shape}"
            )
        actions = []
        for i, agent in enumerate(self.agents):
            if ended[i]:
                agent.reset()
                self.last_plans[i] = None
                actions.append(no_grasp_action())
                continue
            sub_info = None
            if info is not None and agent.uses_ground_truth:
                sub_info = _sub_environment(info, i)
            self.last_plans[i] = agent.plan(_sub_environment(obs, i), sub_info)
            actions.append(self.last_plans[i].action)
        return {
            "grasp_pose": np.stack([np.asarray(a["grasp_pose"], float) for a in actions]),
            "width": np.stack([np.asarray(a["width"], float).reshape(1) for a in actions]),
            "no_grasp": np.array([int(a["no_grasp"]) for a in actions]),
        }


def _sub_environment(batch: Mapping[str, Any], i: int) -> dict[str, Any]:
    """Entry i of a vector env's observation or info (nested dicts too; the info's `_key`
    masks left out)."""
    return {
        k: _sub_environment(v, i) if isinstance(v, Mapping) else v[i]
        for k, v in batch.items()
        if not k.startswith("_")
    }


@dataclass(frozen=True)
class Method:
    """A named method: which reconstructor, built with which options."""

    reconstructor: str
    """Registered reconstructor name (`rgbgrasp_agent.reconstruction`)."""
    options: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the reconstructor."""
    description: str = ""
    """One line for tables and `--help`."""


METHODS: dict[str, Method] = {
    "rgbgrasp": Method("nerf", {"config": "rgbgrasp"}, "NeRF, proposal sampler, depth rank loss"),
    "rgbgrasp-no-rank": Method("nerf", {"config": "rgbgrasp-no-rank"}, "RGBGrasp w/o rank loss"),
    "instant-ngp": Method("nerf", {"config": "instant-ngp"}, "NeRF, occupancy grid sampling"),
    "rgbd-single": Method("rgbd-single", {}, "sensor depth of the last view"),
    "rgbd-fused": Method("rgbd-fused", {}, "sensor depth of all views, fused"),
    "gt-depth": Method("gt-depth", {}, "ORACLE: ground-truth depth of all views"),
}
"""The methods the benchmark compares; they differ only in the reconstructor."""


def method_unavailable_reason(name: str) -> str:
    """Why method `name` cannot be built with its defaults here, or "" if it can."""
    if name not in METHODS:
        return f"no method {name!r}; choose from {sorted(METHODS)}"
    if METHODS[name].options.get("config") == "rgbgrasp":
        from rgbgrasp_agent.reconstruction.nerf import shipped_prior_path

        if shipped_prior_path() is None:
            return (
                "'rgbgrasp' needs the depth prior behind its rank loss, and "
                "rgbgrasp_agent.depth_prior ships no weights yet; pass prior=<callable> to "
                "make_agent, or run 'rgbgrasp-no-rank'"
            )
    return ""


def available_methods() -> list[str]:
    """The methods that `make_agent(name, workspace)` can build here without extra arguments."""
    return [name for name in METHODS if not method_unavailable_reason(name)]


def make_agent(
    method: str | None,
    workspace: Any,
    *,
    reconstructor: str | Reconstructor | None = None,
    detector: str | GraspDetector = "antipodal",
    select: str | SelectRule = "best-feasible",
    reconstructor_options: Mapping[str, Any] | None = None,
    detector_options: Mapping[str, Any] | None = None,
    prior: Callable[[np.ndarray], np.ndarray] | None = None,
) -> GraspingAgent:
    """The agent of a named method, with any part replaced by name or by object.

    Args:
        method: a key of `METHODS`, or None when `reconstructor` is given.
        workspace: the workspace (`.lower`/`.upper` or a pair), metres, world frame.
        reconstructor: replaces the method's reconstructor (a registered name or an object).
        detector: a registered detector name (built with `detector_options`, e.g.
            `hand=HandGeometry(...)`) or a detector object.
        select: selection rule name or callable.
        reconstructor_options: override or add keyword arguments of the reconstructor.
        prior: monocular depth prior for the NeRF's rank loss (`rgbgrasp`).
    """
    options: dict[str, Any] = {}
    if reconstructor is None:
        if method is None:
            raise ValueError("give a method name or a reconstructor")
        if method not in METHODS:
            raise KeyError(f"no method {method!r}; choose from {sorted(METHODS)}")
        spec = METHODS[method]
        reason = method_unavailable_reason(method) if prior is None else ""
        if reason:
            raise RuntimeError(reason)
        reconstructor, options = spec.reconstructor, dict(spec.options)
        if prior is not None:
            options["prior"] = prior
    options.update(reconstructor_options or {})
    if isinstance(reconstructor, str):
        reconstructor = make_reconstructor(reconstructor, workspace, **options)
    if isinstance(detector, str):
        detector = make_detector(detector, **dict(detector_options or {}))
    return GraspingAgent(reconstructor, detector, workspace, select)
