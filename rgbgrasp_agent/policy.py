"""The grasping agent: reconstruct the scene from the views, detect grasps on the scene estimate,
select one, and answer the clutter-removal environment's action; plus the named methods that the
benchmark compares.

A method is a named recipe (`Method`: reconstructor, detector, selection rule, their options);
`METHODS` holds them and `register_method` adds one. Built in:

- `rgbgrasp`: NeRF with the proposal sampler and the depth rank loss against the monocular
  depth prior that `rgbgrasp_agent.depth_prior` ships (`prior=` plugs in your own; without
  shipped weights `available_methods()` leaves the method out);
- `rgbgrasp-no-rank`: the same NeRF without the rank loss; `instant-ngp`: occupancy-grid
  sampling, photometric loss only;
- `rgbd-single` / `rgbd-fused`: simulated sensor depth of the last view / of all views fused;
- `gt-depth`: **ORACLE, ground-truth depth**. It is the only method that reads the
  environment's `info` (`info["gt_depth"]`); `act(obs, info)` forwards `info` to no other
  reconstructor. Its numbers are the ceiling of perception, not a method a robot can run.

Every agent is a policy of the evaluation protocol (`rgbgrasp_task.policy`: `reset()`,
`act(obs, info)`, and `decide(obs, info)` for the records). Give it the hand that executes the
grasps: in this project's simulator that is `env.unwrapped.hand` (`PANDA_HAND`, the real Franka
Hand, unless the environment was made with `fingers="gymnasium-robotics"`)::

    import gymnasium as gym
    import rgbgrasp_env
    from rgbgrasp_agent.policy import make_agent

    env = gym.make("RGBGrasp/Pile-v1", sensor_depth=True)   # the RGB-D baselines need it
    agent = make_agent("rgbd-fused", env.unwrapped.workspace, hand=env.unwrapped.hand)
    obs, info = env.reset(seed=0)
    agent.reset()          # a new round (parts that keep state between attempts forget it)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(agent.act(obs))

The NeRF methods train from scratch on every observation, as the paper does. Dotted options
reach nested NeRF settings: `reconstructor_options={"trainer.steps": 200,
"loss.rank_weight": 0.05}`.

Plugging in your own parts: a detector is anything with `detect(scene, *, seed=None) ->
[Grasp]` (`rgbgrasp_agent.grasping`), a reconstructor anything with `uses_ground_truth = False`
and `reconstruct(obs) -> Reconstruction` (`rgbgrasp_agent.reconstruction`), a selection rule a
callable `(grasps, workspace) -> Grasp | None`. Each may be given as an object, a registered
name, or a "module:attribute" entry point. A reconstructor factory with an `inner` parameter
wraps the method's own reconstructor instead of replacing it (e.g. a filter on the NeRF's
depth)::

    from rgbgrasp_agent.policy import GraspingAgent, Method, make_agent, register_method
    from rgbgrasp_agent.reconstruction import DepthMapReconstruction
    from rgbgrasp_task.grasp import Grasp

    class TopPointDetector:
        def detect(self, scene, *, seed=None):
            points = scene.cloud.points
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
    register_method("rgbd-top", Method("rgbd-fused", detector="my_pkg.detectors:Top"))
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbgrasp_agent.grasping import GraspDetector, PointCloud, SceneEstimate, make_detector
from rgbgrasp_agent.reconstruction import Reconstruction, Reconstructor, make_reconstructor
from rgbgrasp_task.grasp import Grasp, grasp_action, no_grasp_action
from rgbgrasp_task.hand import PANDA_HAND, HandGeometry
from rgbgrasp_task.policy import Decision
from rgbgrasp_task.registry import Registry
from rgbgrasp_task.workspace import Workspace, WorkspaceLike

REACH_MARGIN_M = 0.05
"""A grasp's TCP may lie this far outside the workspace (the environment's safety limit)."""

SelectRule = Callable[[Sequence[Grasp], Workspace], "Grasp | None"]


def feasible(
    grasp: Grasp, workspace: WorkspaceLike, max_width: float = PANDA_HAND.max_width
) -> bool:
    """Whether the robot can execute `grasp`: TCP within the workspace grown by
    `REACH_MARGIN_M`, opening within the hand's, approach not from below the table top."""
    ws = Workspace.coerce(workspace)
    p = grasp.position
    inside = bool(ws.contains(p, REACH_MARGIN_M))
    return inside and 0.0 < grasp.width <= max_width and float(grasp.approach[2]) <= 0.0


def select_best_feasible(
    grasps: Sequence[Grasp], workspace: WorkspaceLike, hand: HandGeometry = PANDA_HAND
) -> Grasp | None:
    """The highest-scored grasp that `feasible` accepts for `hand`'s opening; None when there
    is none."""
    ranked = sorted(grasps, key=lambda g: -g.score)
    return next((g for g in ranked if feasible(g, workspace, hand.max_width)), None)


def select_best(grasps: Sequence[Grasp], workspace: WorkspaceLike) -> Grasp | None:
    """The highest-scored grasp, feasible or not (to study the detector alone)."""
    return max(grasps, key=lambda g: g.score, default=None)


SELECT_RULES: Registry = Registry(
    "selection rule", {"best-feasible": select_best_feasible, "best": select_best}
)
"""Selection rules by name."""


@dataclass
class Plan(Decision):
    """What the agent decided on one observation (a protocol `Decision`), with its parts."""

    grasp: Grasp | None = None
    """The selected grasp; None for "no grasp"."""
    reconstruction: Reconstruction | None = None
    """The reconstruction (kept for evaluation, e.g. depth RMSE)."""
    scene: SceneEstimate | None = None
    """The scene estimate the detector received."""


class GraspingAgent:
    """Reconstruct -> scene estimate -> detect -> select: a policy for `RGBGrasp/*-v1`.

    Args:
        reconstructor: views -> `Reconstruction` (a `Reconstructor`).
        detector: scene estimate -> ranked grasps (a `GraspDetector`).
        workspace: where to look and grasp (a `Workspace`, anything with `.lower`/`.upper`,
            metres, world, or a `(lower, upper)` pair).
        select: a rule name from `SELECT_RULES` or a callable `(grasps, workspace) -> Grasp | None`
            (one with a `hand` parameter also gets `hand`).
        detect_seed: seed handed to the detector on every call (same scene, same grasps).
        hand: the hand that executes the grasps (the detector plans with it unless it was built
            with a hand of its own; feasibility checks its opening).
    """

    def __init__(
        self,
        reconstructor: Reconstructor,
        detector: GraspDetector,
        workspace: WorkspaceLike,
        select: str | SelectRule = "best-feasible",
        detect_seed: int = 0,
        hand: HandGeometry = PANDA_HAND,
    ) -> None:
        self.reconstructor = reconstructor
        self.detector = detector
        self.workspace = Workspace.coerce(workspace)
        self.select = SELECT_RULES.get(select) if isinstance(select, str) else select
        self.detect_seed = detect_seed
        self.hand = hand

    @property
    def uses_ground_truth(self) -> bool:
        """True for the oracle: `act` needs the environment's `info` (ground-truth depth)."""
        return bool(getattr(self.reconstructor, "uses_ground_truth", False))

    def reset(self) -> None:
        """Start of a clutter-removal round (call after `env.reset`): parts that carry state
        from one attempt to the next forget it."""
        for part in (self.reconstructor, self.detector):
            reset = getattr(part, "reset", None)
            if callable(reset):
                reset()

    def scene_estimate(
        self, reconstruction: Reconstruction, obs: Mapping[str, np.ndarray]
    ) -> SceneEstimate:
        """The detector's view of `reconstruction`: its depth maps and cameras, and its cleaned
        cloud built on first access; its surfaces are true (`SceneEstimate.true_surfaces`)
        for the ground-truth oracle alone."""
        return SceneEstimate(
            cam2world_cv=reconstruction.cam2world_cv,
            intrinsic_cv=reconstruction.intrinsic_cv,
            image_size=reconstruction.image_size,
            depth_maps=reconstruction.depth_maps,
            cloud=lambda: PointCloud(reconstruction.point_cloud(self.workspace)),
            workspace=self.workspace,
            hand=self.hand,
            rgb=obs.get("rgb"),
            true_surfaces=self.uses_ground_truth,
        )

    def decide(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> Plan:
        """Decide on one observation; `info` is read only by a ground-truth oracle reconstructor
        (and must then hold `gt_depth`), never by any other.

        A "no grasp" decision says why (`no_grasp_reason`): the reconstruction's own
        `failure_reason` where it has one (e.g. "featureless_views": views without texture, on
        which a NeRF is not trained), "empty_cloud" (no surface in the workspace),
        "no_grasp_detected" or "none_feasible" (no detected grasp the robot can execute)."""
        if self.uses_ground_truth:
            if info is None or "gt_depth" not in info:
                raise ValueError(
                    "this agent's reconstructor is the ground-truth oracle: pass the "
                    "environment's info (with 'gt_depth') to act/decide"
                )
            obs = {**obs, "gt_depth": info["gt_depth"]}
        t0 = time.perf_counter()
        reconstruction = self.reconstructor.reconstruct(obs)
        t1 = time.perf_counter()
        scene = self.scene_estimate(reconstruction, obs)
        failed = getattr(reconstruction, "failure_reason", "")
        grasps = [] if failed else self.detector.detect(scene, seed=self.detect_seed)
        t2 = time.perf_counter()
        num_points = len(scene.cloud) if scene.cloud_built else None
        # An empty cloud is "nothing seen", whatever a detector made of it.
        # A rule that takes the hand (best-feasible: its opening) gets the agent's.
        hand = {"hand": self.hand} if _accepts(self.select, "hand") else {}
        grasp = None if num_points == 0 else self.select(grasps, self.workspace, **hand)
        timing = {
            "reconstruct_s": t1 - t0,
            "cloud_s": scene.cloud_seconds,
            "detect_s": t2 - t1 - scene.cloud_seconds,
            "select_s": time.perf_counter() - t2,
        }
        if getattr(reconstruction, "reused", False):
            # Loaded, not made (`NerfReconstructor(fit_cache=...)`): not a reconstruction time.
            timing["reconstruction_reused"] = 1.0
        if grasp is None:
            if failed:
                reason = failed
            elif num_points == 0:
                reason = "empty_cloud"
            else:
                reason = "none_feasible" if grasps else "no_grasp_detected"
            action = no_grasp_action()
        else:
            reason, action = "", grasp_action(grasp)
        return Plan(
            action=action,
            score=None if grasp is None else grasp.score,
            num_grasps=len(grasps),
            num_points=num_points,
            no_grasp_reason=reason,
            timing=timing,
            depth_maps=reconstruction.depth_maps,
            grasp=grasp,
            reconstruction=reconstruction,
            scene=scene,
        )

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> dict:
        """The environment action for `obs` (see `Decision.action`)."""
        return self.decide(obs, info).action


class VectorAgents:
    """Agents for a Gymnasium vector environment (`gym.make_vec`): one agent per
    sub-environment, acting on the batched observations.

    Each sub-environment has its own agent, so parts that keep state from one attempt to the
    next keep it per round. Written for the vector environments' default
    autoreset (`AutoresetMode.NEXT_STEP`): the step after a sub-environment's round ended resets
    it and ignores its action, so pass that step's `ended` and the agent of such a
    sub-environment is reset instead of planning::

        envs = gym.make_vec("RGBGrasp/Pile-v1", num_envs=2, sensor_depth=True)
        workspace = rgbgrasp_env.Workspace()  # the environments' default
        agents = VectorAgents([
            make_agent("rgbd-fused", workspace, hand=PANDA_HAND) for _ in range(2)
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
            self.last_plans[i] = agent.decide(_sub_environment(obs, i), sub_info)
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
    """A named method: a recipe of parts, each a registered name or a "module:attribute"."""

    reconstructor: str
    """Reconstructor (`rgbgrasp_agent.reconstruction.RECONSTRUCTORS`)."""
    reconstructor_options: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of the reconstructor."""
    detector: str = "antipodal"
    """Grasp detector (`rgbgrasp_agent.grasping.DETECTORS`)."""
    detector_options: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of the detector."""
    select: str = "best-feasible"
    """Selection rule (`SELECT_RULES`)."""
    description: str = ""
    """One line for tables and `--help`."""


METHODS: Registry = Registry(
    "method",
    {
        "rgbgrasp": Method(
            "nerf", {"config": "rgbgrasp"}, description="NeRF, proposal sampler, depth rank loss"
        ),
        "rgbgrasp-no-rank": Method(
            "nerf", {"config": "rgbgrasp-no-rank"}, description="RGBGrasp w/o rank loss"
        ),
        "instant-ngp": Method(
            "nerf", {"config": "instant-ngp"}, description="NeRF, occupancy grid sampling"
        ),
        "rgbd-single": Method("rgbd-single", description="sensor depth of the last view"),
        "rgbd-fused": Method("rgbd-fused", description="sensor depth of all views, fused"),
        "gt-depth": Method("gt-depth", description="ORACLE: ground-truth depth of all views"),
    },
    factories=False,
)
"""The methods the benchmark compares, by name (`register_method` adds one)."""


def register_method(name: str, method: Method, *, overwrite: bool = False) -> None:
    """Add `method` under `name` (ValueError if taken and not `overwrite`)."""
    if not isinstance(method, Method):
        raise TypeError(f"register_method takes a Method, got {type(method).__name__}")
    METHODS.register(name, method, overwrite=overwrite)


def method_unavailable_reason(name: str) -> str:
    """Why method `name` cannot be built with its defaults here, or "" if it can."""
    if name not in METHODS:
        return f"no method {name!r}; choose from {METHODS.names()}"
    if METHODS.get(name).reconstructor_options.get("config") == "rgbgrasp":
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
    return [name for name in METHODS.names() if not method_unavailable_reason(name)]


def _accepts(factory: Any, parameter: str) -> bool:
    try:
        return parameter in inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return False


def _build_reconstructor(
    spec: Method | None,
    workspace: Workspace,
    reconstructor: str | Reconstructor | None,
    options: Mapping[str, Any],
    prior: Callable[[np.ndarray], np.ndarray] | None,
) -> Reconstructor:
    """The method's reconstructor, or the one given: replacing it, or wrapping it (`inner=`)
    when the given factory takes an `inner` argument."""

    def own() -> Reconstructor:
        if spec is None:
            raise ValueError("give a method name or a reconstructor")
        kwargs = {**spec.reconstructor_options, **options}
        if prior is not None:
            kwargs["prior"] = prior
        return make_reconstructor(spec.reconstructor, workspace, **kwargs)

    if reconstructor is None:
        return own()
    if not isinstance(reconstructor, str):
        return reconstructor
    from rgbgrasp_agent.reconstruction import RECONSTRUCTORS

    factory = RECONSTRUCTORS.get_or_import(reconstructor)
    if _accepts(factory, "inner"):
        return make_reconstructor(reconstructor, workspace, inner=own())
    return make_reconstructor(reconstructor, workspace, **options)


def make_agent(
    method: str | None,
    workspace: WorkspaceLike,
    *,
    hand: HandGeometry = PANDA_HAND,
    reconstructor: str | Reconstructor | None = None,
    detector: str | GraspDetector | None = None,
    select: str | SelectRule | None = None,
    reconstructor_options: Mapping[str, Any] | None = None,
    detector_options: Mapping[str, Any] | None = None,
    prior: Callable[[np.ndarray], np.ndarray] | None = None,
) -> GraspingAgent:
    """The agent of a named method, with any part replaced by name, entry point or object.

    Args:
        method: a name in `METHODS`, or None when `reconstructor` is given.
        workspace: the workspace, metres, world frame.
        hand: the hand that executes the grasps (`env.unwrapped.hand` in this simulator).
        reconstructor: replaces the method's reconstructor: a registered name, a
            "module:attribute" factory (one with an `inner` parameter wraps the method's own
            reconstructor instead, and the method's options go to that one), or an object.
        detector: replaces the method's detector (name, entry point or object).
        select: replaces the method's selection rule (name or callable).
        reconstructor_options: add to or override the reconstructor's keyword arguments (dotted
            keys reach nested NeRF settings: `{"trainer.steps": 200}`).
        detector_options: add to or override the detector's keyword arguments.
        prior: monocular depth prior for the NeRF's rank loss (`rgbgrasp`).
    """
    ws = Workspace.coerce(workspace)
    spec: Method | None = None
    if method is not None:
        spec = METHODS.get(method)
        reason = method_unavailable_reason(method) if prior is None else ""
        if reason and reconstructor is None:
            raise RuntimeError(reason)
    elif reconstructor is None:
        raise ValueError("give a method name or a reconstructor")
    recon = _build_reconstructor(spec, ws, reconstructor, reconstructor_options or {}, prior)
    if detector is None or isinstance(detector, str):
        name = detector or (spec.detector if spec else "antipodal")
        base = dict(spec.detector_options) if spec and detector is None else {}
        detector = make_detector(name, **{**base, **dict(detector_options or {})})
    if select is None:
        select = spec.select if spec else "best-feasible"
    return GraspingAgent(recon, detector, ws, select, hand=hand)


def method_policy(
    workspace: WorkspaceLike,
    *,
    method: str,
    hand: HandGeometry | None = None,
    detector: str | None = None,
    detector_options: Mapping[str, Any] | None = None,
    reconstructor: str | None = None,
    reconstructor_options: Mapping[str, Any] | None = None,
    select: str | None = None,
) -> GraspingAgent:
    """The benchmark's factory of the built-in agent (`rgbgrasp_agent.policy:method_policy`):
    `make_agent` from JSON-able options, with the real Franka Hand (`PANDA_HAND`, the
    environment's default fingers) unless `hand` is given. The clutter-removal protocol calls it
    in every worker with the environment's workspace and hand (`env.unwrapped.hand`)."""
    return make_agent(
        method,
        workspace,
        hand=PANDA_HAND if hand is None else hand,
        reconstructor=reconstructor,
        detector=detector,
        select=select,
        reconstructor_options=reconstructor_options,
        detector_options=detector_options,
    )


__all__ = [
    "METHODS",
    "SELECT_RULES",
    "GraspingAgent",
    "Method",
    "Plan",
    "VectorAgents",
    "available_methods",
    "feasible",
    "make_agent",
    "method_policy",
    "method_unavailable_reason",
    "register_method",
    "select_best",
    "select_best_feasible",
]
