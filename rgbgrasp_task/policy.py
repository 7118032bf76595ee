"""What a clutter-removal policy is, as the evaluation protocol (`rgbgrasp_env.protocol`) sees it.

A policy is any object with `reset()` (a new round begins) and `act(obs, info) -> action` (the
environment's action dict, `rgbgrasp_task.grasp`). `info` is the environment's ground truth: the
protocol passes it only to a policy whose `uses_ground_truth` is True (an oracle, such as the
`gt-depth` ceiling), and None to every other. A policy that can say more about its decision
(its grasp's score, how long each stage took, the depth it estimated, why it found no grasp)
implements `decide(obs, info) -> Decision` as well; the protocol then records those in the run
directory. Nothing here needs MuJoCo or torch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """Observation in, clutter-removal action out."""

    def reset(self) -> None:
        """A new round starts (called after `env.reset`)."""
        ...

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> dict:
        """The action for `obs`; `info` is ground truth, given to oracles only."""
        ...


@dataclass
class Decision:
    """What a policy decided on one observation, for the protocol's records."""

    action: dict[str, Any]
    """The environment action (`grasp_pose`, `width`, `no_grasp`)."""
    score: float | None = None
    """The chosen grasp's score (None: no grasp, or the policy has none)."""
    num_grasps: int | None = None
    """How many grasp candidates the policy weighed."""
    num_points: int | None = None
    """Points in the cloud the policy detected on (None where it built none)."""
    no_grasp_reason: str = ""
    """Why the policy found no grasp ("" when it chose one)."""
    timing: dict[str, float] = field(default_factory=dict)
    """Seconds per stage of the decision (`reconstruct_s`, `detect_s`, ...)."""
    depth_maps: Callable[[int], Mapping[int, np.ndarray]] | None = None
    """`stride -> {view index: z-depth (m) at pixels (stride * i, stride * j)}` of the scene as
    the policy estimated it, for the depth RMSE; None if it estimates no depth."""


def decide(policy: Any, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None) -> Decision:
    """`policy.decide(obs, info)` where the policy has it, else a `Decision` holding only
    `policy.act(obs, info)`. `info` reaches only a policy with `uses_ground_truth`."""
    given = info if getattr(policy, "uses_ground_truth", False) else None
    if callable(getattr(policy, "decide", None)):
        return policy.decide(obs, given)
    return Decision(action=policy.act(obs, given))
