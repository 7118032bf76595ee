"""Replaying a logged round: the same round loop, with a policy that returns the logged actions
and an observer that checks every step ends as it was logged.

The environment is deterministic given the scene seed, so a replay in the seeded scene should
reproduce each step's outcome, failure reason and grasped object (the poses are logged rounded
to 1e-6 m and 1e-6 of a quaternion component, which can tip a grasp at the edge of failing). A
step that does not, or a round that ends before its log does, is flagged, and the replay stops
there: from then on the scene is not the logged one. No reconstruction runs, so a replay takes
seconds; this is how to look at a failure or test something on the very states a run decided in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbgrasp_env.protocol.round_loop import Observer, RoundResult, call_hook, play_round
from rgbgrasp_task.grasp import no_grasp_action
from rgbgrasp_task.policy import Decision

COMPARED_FIELDS = ("outcome", "failure_reason", "grasped_object")
"""What a replayed step must reproduce of its logged line."""
COMPARED_ROUND_FIELDS = ("objects", "removed", "attempts", "successes", "end")
"""What a replayed round must reproduce of its logged round line."""


def logged_action(line: Mapping[str, Any]) -> dict[str, Any]:
    """The environment action of a logged attempt line."""
    if line["grasp_pose"] is None:
        return no_grasp_action()
    return {
        "grasp_pose": np.asarray(line["grasp_pose"], dtype=float),
        "width": np.array([float(line["width"])]),
        "no_grasp": 0,
    }


def compared(line: Mapping[str, Any], info: Mapping[str, Any]) -> tuple[dict, dict]:
    """(logged, replayed) values of `COMPARED_FIELDS` of a logged line and its replayed step."""
    replayed = {f: info.get(f) or None for f in COMPARED_FIELDS}
    logged = {f: line.get(f) or None for f in COMPARED_FIELDS}
    if line["grasp_pose"] is None:  # the policy's reason, not the environment's
        replayed["failure_reason"] = logged["failure_reason"]
    return logged, replayed


class LoggedPolicy:
    """A policy that returns a round's logged actions in order (then "no grasp")."""

    uses_ground_truth = False

    def __init__(self, lines: Sequence[Mapping[str, Any]]) -> None:
        self.lines = list(lines)
        self.next = 0

    def reset(self) -> None:
        self.next = 0

    def act(self, obs: Mapping[str, np.ndarray], info: Mapping[str, Any] | None = None) -> dict:
        if self.next >= len(self.lines):
            return no_grasp_action()
        line = self.lines[self.next]
        self.next += 1
        return logged_action(line)


class ReplayCheck:
    """Observer that compares each replayed step with its logged line and stops the round at the
    first step that differs, or after the last logged step; forwards every hook to `inner`."""

    def __init__(self, lines: Sequence[Mapping[str, Any]], inner: Observer | None = None) -> None:
        self.lines, self.inner = list(lines), inner
        self.steps: list[dict] = []

    def before_step(self, obs: Any, info: Any, decision: Decision) -> bool:
        return call_hook(self.inner, "before_step", obs, info, decision)

    def after_step(
        self, obs: Any, reward: float, terminated: bool, truncated: bool, info: Mapping
    ) -> bool:
        k = len(self.steps)
        line = self.lines[k]
        logged, replayed = compared(line, info)
        last = k == len(self.lines) - 1
        ended_early = (terminated or truncated) and not last
        self.steps.append(
            {
                "attempt": line["attempt"],
                "logged": logged,
                "replayed": replayed,
                "matches": logged == replayed and not ended_early,
            }
        )
        stop = call_hook(self.inner, "after_step", obs, reward, terminated, truncated, info)
        return stop or last or not self.steps[-1]["matches"]

    def on_step(self, index: int, step: Any) -> None:
        call_hook(self.inner, "on_step", index, step)

    @property
    def matches(self) -> bool:
        """Whether every logged step was replayed and ended as logged."""
        return len(self.steps) == len(self.lines) and all(s["matches"] for s in self.steps)


@dataclass
class Replay:
    """A replayed round: per step, the logged and the replayed outcome, reason and object and
    whether they agree; the played round; and, when the round line was given, its counts."""

    steps: list[dict]
    result: RoundResult
    logged_round: dict[str, Any] | None = None
    replayed_round: dict[str, Any] = field(default_factory=dict)

    @property
    def steps_match(self) -> bool:
        return bool(self.steps) and all(s["matches"] for s in self.steps)

    @property
    def matches(self) -> bool:
        """Every step as logged and, when the round line is known, the round's counts too."""
        same_round = self.logged_round is None or self.logged_round == self.replayed_round
        return self.steps_match and same_round


def replay_round(
    env: Any,
    lines: Sequence[Mapping[str, Any]],
    *,
    round_line: Mapping[str, Any] | None = None,
    observer: Observer | None = None,
) -> Replay:
    """Execute a round's logged attempt lines (in order, attempts 0..n-1) again in `env` (the
    round's cell, `make_env`), reset to the round's seed, through `play_round`. `observer`, when
    given, sees every replayed step (in the state the logged decision was taken in, before its
    step runs; then what the step returned). With `round_line` the replayed round's
    `COMPARED_ROUND_FIELDS` are compared too."""
    if not lines:
        raise ValueError("a replay needs the round's attempt lines; got none")
    check = ReplayCheck(lines, observer)
    result = play_round(env, LoggedPolicy(lines), int(lines[0]["seed"]), observer=check)
    replay = Replay(check.steps, result)
    if round_line is not None:
        replay.logged_round = {f: round_line.get(f) for f in COMPARED_ROUND_FIELDS}
        replay.replayed_round = {f: getattr(result, f) for f in COMPARED_ROUND_FIELDS}
    return replay


class _StopBefore:
    """Observer that keeps the state before decision `attempt` and stops the round there."""

    def __init__(self, attempt: int) -> None:
        self.attempt, self.seen, self.state = attempt, 0, None

    def before_step(self, obs: Any, info: Any, decision: Decision) -> bool:
        if self.seen == self.attempt:
            self.state = (obs, info)
            return True
        self.seen += 1
        return False


def replay_to(
    env: Any, lines: Sequence[Mapping[str, Any]], attempt: int
) -> tuple[dict, dict] | None:
    """Reset `env` to the round's seeded scene and execute its logged steps before `attempt`:
    the (obs, info) the logged decision `attempt` was taken on, with `env` in that state; None
    if one of those steps ended otherwise than logged (the scene is not the logged one)."""
    stop = _StopBefore(attempt)
    check = ReplayCheck(lines, stop)
    play_round(env, LoggedPolicy(lines), int(lines[0]["seed"]), observer=check)
    if stop.state is None or not all(s["matches"] for s in check.steps):
        return None
    return stop.state
