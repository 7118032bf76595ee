"""The one clutter-removal round loop: reset the seeded scene, then decide, measure, step until
the round ends. Benchmarks, replays, diagnoses and studies are all uses of `play_round`: they
differ in the policy they hand it (a method, a user's, the logged actions) and in the observer
that looks at each step (drawing images, checking a replay, measuring something else).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from rgbgrasp_task.depth_metrics import depth_maps_rmse
from rgbgrasp_task.policy import Decision, decide

ROUND_ENDS = ("cleared", "failures", "no_grasp", "stopped")
"""How a round ends: the workspace is clear; consecutive failures (or a step limit) ended it;
the policy found no grasp; an observer stopped it (never in a benchmark's records)."""


class Observer(Protocol):
    """Looks at every step of a round; each hook may return True to stop the round there.

    `before_step` sees the observation and `info` (ground truth) the decision was taken on,
    with the environment still in that state; returning True stops before the decision is
    executed. `after_step` sees what `env.step` returned; then `on_step` gets the step's
    record (`Step`, what the run directory's attempt line is made of). Implement any of them
    (a missing hook is skipped).
    """

    def before_step(
        self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any], decision: Decision
    ) -> bool | None: ...

    def after_step(
        self,
        obs: Mapping[str, np.ndarray],
        reward: float,
        terminated: bool,
        truncated: bool,
        info: Mapping[str, Any],
    ) -> bool | None: ...

    def on_step(self, index: int, step: Step) -> None: ...


@dataclass
class Step:
    """One decision of a round and how its execution ended."""

    decision: Decision
    """What the policy decided: the record fields only (`Decision`, no `depth_maps` and no
    reconstruction, which may hold a whole model; observers see the whole decision)."""
    depth_rmse_m: float | None
    """Depth RMSE of the policy's estimate against the true depth of the views it saw (m);
    None where the policy estimates no depth or the views show no workspace pixel."""
    reward: float
    info: dict[str, Any]
    """The step's `info` without its arrays: outcome, failure_reason, grasped_object, the
    round's running counts, timing."""

    @property
    def no_grasp(self) -> bool:
        """Whether the decision was "no grasp" (which ends the round)."""
        return bool(int(np.asarray(self.decision.action["no_grasp"]).item()))


@dataclass
class RoundResult:
    """A played round: its steps in order, its counts, and how it ended."""

    seed: int
    objects: int
    """Objects placed (`objects_at_start`)."""
    steps: list[Step] = field(default_factory=list)
    end: str = "failures"
    """One of `ROUND_ENDS`."""
    removed: int = 0
    attempts: int = 0
    """Executed grasps ("no grasp" is not one)."""
    successes: int = 0
    view_range_deg: float | None = None
    """The trajectory's view range as the environment reports it (`info["view_range_deg"]`)."""
    wall_s: float = 0.0

    @property
    def depth_rmse_m(self) -> float | None:
        """Mean of the steps' depth RMSEs (m); None when no step has one."""
        rmses = [s.depth_rmse_m for s in self.steps if s.depth_rmse_m is not None]
        return float(np.mean(rmses)) if rmses else None


def play_round(
    env: Any,
    policy: Any,
    seed: int,
    *,
    observer: Observer | None = None,
    rmse_stride: int = 2,
) -> RoundResult:
    """Play one clutter-removal round of `env` (a `RGBGrasp/*-v1` environment) with `policy`.

    `env.reset(seed=seed)`, `policy.reset()`, then until the round ends: the policy decides
    (`rgbgrasp_task.policy.decide`: `info` reaches only a policy with `uses_ground_truth`); the
    depth RMSE of its estimate, when it has one (`Decision.depth_maps`), is measured against
    `info["gt_depth"]` over every `rmse_stride`-th pixel of the workspace pixels, before the
    step; the decision is executed. The round ends when the environment terminates it, after a
    "no grasp" decision, or when an observer's hook returns True.
    """
    start = time.perf_counter()
    workspace = env.unwrapped.workspace
    obs, info = env.reset(seed=seed)
    policy.reset()
    result = RoundResult(
        seed=seed,
        objects=int(info["objects_at_start"]),
        view_range_deg=_float_or_none(info.get("view_range_deg")),
    )
    last = info
    while True:
        decision = decide(policy, obs, info)
        rmse = None
        if decision.depth_maps is not None:
            rmse = depth_maps_rmse(
                decision.depth_maps(rmse_stride),
                info["gt_depth"],
                obs["cam2world_cv"],
                obs["intrinsic_cv"],
                workspace,
                rmse_stride,
            )
        if call_hook(observer, "before_step", obs, info, decision):
            result.end = "stopped"
            break
        obs, reward, terminated, truncated, last = env.step(decision.action)
        step = Step(_without_depth_maps(decision), rmse, float(reward), _slim(last))
        result.steps.append(step)
        stop = call_hook(observer, "after_step", obs, reward, terminated, truncated, last)
        call_hook(observer, "on_step", len(result.steps) - 1, step)
        if step.no_grasp:
            result.end = "no_grasp"
            break
        if terminated or truncated:
            result.end = "cleared" if last["objects_remaining"] == 0 else "failures"
            break
        if stop:
            result.end = "stopped"
            break
        info = last
    result.removed = int(last["objects_removed"])
    result.attempts = int(last["attempts"])
    result.successes = int(last["successes"])
    result.wall_s = time.perf_counter() - start
    return result


def call_hook(observer: Any, hook: str, *args: Any) -> bool:
    """Call `observer.<hook>(*args)` if the observer has that hook; whether it asked to stop."""
    method = getattr(observer, hook, None)
    return bool(method(*args)) if callable(method) else False


def _without_depth_maps(decision: Decision) -> Decision:
    """The decision's record fields as a plain `Decision`, without `depth_maps` and without
    what a policy's own decision type adds (a reconstruction, a scene estimate): those may hold
    a whole model, and a round keeps every step."""
    fields = {f.name: getattr(decision, f.name) for f in dataclasses.fields(Decision)}
    return Decision(**{**fields, "depth_maps": None})


def _slim(info: Mapping[str, Any]) -> dict[str, Any]:
    """`info` without its arrays (ground-truth images and poses)."""
    return {k: v for k, v in info.items() if not isinstance(v, np.ndarray)}


def _float_or_none(value: Any) -> float | None:
    return None if value is None else float(value)
