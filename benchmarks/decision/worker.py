"""Deciding: the executor worker that makes (variant, state) decisions, the log that appends
them as they finish, and the check that decides logged ones again.

A worker builds each process's environments and policies once (`RoundRunner`), restores a
frozen state, lets the variant's policy decide on its observation and executes the grasp from
that state (`rgbgrasp_env.protocol.decision_states.play_state`); its line holds the grasp,
outcome, failure reason, failure kind against the true surfaces, depth RMSE (m), seconds per
stage, torch threads and machine.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from benchmarks.decision.run_dir import load_run_config, read_variant_specs, run_view_trajectory
from rgbgrasp_env.clutter_removal_env import TrajectoryUnreachableError
from rgbgrasp_env.protocol import PolicySpec, ProtocolConfig, RoundRunner, read_jsonl
from rgbgrasp_env.protocol.config import METHOD_POLICY_FACTORY
from rgbgrasp_env.protocol.decision_states import DecisionState, play_state
from rgbgrasp_env.protocol.executors import run_tasks, share_cores
from rgbgrasp_env.protocol.progress import duration_text
from rgbgrasp_env.protocol.records import KEY_FIELDS, machine_description
from rgbgrasp_env.protocol.run_dir import policy_record_changes, policy_records

__all__ = [
    "CAPTURE_REFUSED_KEY",
    "VERIFIED_FIELDS",
    "DecisionLog",
    "DecisionWorker",
    "base_method",
    "torch_threads",
    "verify",
]

CAPTURE_REFUSED_KEY = "capture_refused"
"""The key of a worker's answer for a state whose views the environment refused to capture
along the run's trajectory (`TrajectoryUnreachableError`: out of the robot's reach, or too
near the clutter): no decision is made or written, and a resume meets the same refusal."""


def base_method(spec: PolicySpec) -> str:
    """The built-in method a variant is made of; a user's policy is its own."""
    return spec.options["method"] if spec.factory == METHOD_POLICY_FACTORY else spec.name


def torch_threads() -> int | None:
    try:
        import torch
    except ImportError:
        return None
    return torch.get_num_threads()


class DecisionWorker:
    """Executor worker: decides (variant, state id) tasks; environments and policies built once
    per process (`RoundRunner`)."""

    def __init__(
        self,
        config: ProtocolConfig,
        states: Sequence[DecisionState],
        threads: int | None,
        view_trajectory: str | None = None,
    ) -> None:
        self.config, self.threads, self.view_trajectory = config, threads, view_trajectory
        self.states = {s.id: s for s in states}
        self.runner: RoundRunner | None = None

    def __call__(self) -> DecisionWorker:
        if self.threads is not None:
            share_cores(self.threads)
        self.runner = RoundRunner(self.config)
        return self

    def run(self, task: tuple[str, str], emit: Any) -> dict:
        name, state_id = task
        state = self.states[state_id]
        env = self.runner.env(
            state.scene, state.materials, self.view_trajectory or state.trajectory
        )
        unwrapped = env.unwrapped
        policy = self.runner.policy(name, unwrapped.workspace, unwrapped.hand)
        start = time.perf_counter()
        try:
            decided = play_state(env, policy, state, rmse_stride=self.config.rmse_stride)
        except TrajectoryUnreachableError as error:  # before the robot moved: no decision
            return {"variant": name, "state": state.id, CAPTURE_REFUSED_KEY: str(error)}
        wall_s = time.perf_counter() - start
        logged = {k: v for k, v in decided.line.items() if k not in (*KEY_FIELDS, "seed")}
        logged.pop("attempt")
        diagnosis = decided.diagnosis
        return {
            "variant": name,
            "method": base_method(self.config.policy(name)),
            "state": state.id,
            "scene": state.scene,
            "materials": state.materials,
            "trajectory": state.trajectory,
            **({"views_along": self.view_trajectory} if self.view_trajectory else {}),
            "seed": state.seed,
            "attempt": state.attempt,
            "source_method": state.source_method,
            **logged,
            "kind": None if diagnosis is None else diagnosis.kind,
            "target_material": None if diagnosis is None else diagnosis.target_material,
            "threads": torch_threads(),
            "wall_s": round(wall_s, 3),
            "machine": machine_description(),
        }

    def close(self) -> None:
        if self.runner is not None:
            self.runner.close()


class DecisionLog:
    """Appends each decision's line as it arrives; a bar and a printed line per decision.

    With `variants` (the variant of each decision to make, in any order) the line ends with
    the time left: each variant's decisions still to make at the mean wall seconds of its
    decisions made so far, over `parallel` workers. A variant with none made yet counts at the
    slowest variant's mean (a guess until its first decision ends: a NeRF variant's take ten
    times a depth variant's).
    """

    def __init__(
        self,
        path: Path,
        total: int,
        done_before: int,
        variants: Sequence[str] | None = None,
        parallel: int = 1,
    ) -> None:
        self.file = open(path, "a")
        self.errors, self.count, self.total = 0, done_before, done_before + total
        self.refused: list[str] = []  # states whose views could not be captured
        self.successes: Counter[str] = Counter()
        self.decided: Counter[str] = Counter()
        self.to_make = Counter(variants) if variants is not None else None
        self.parallel = max(parallel, 1)
        self.wall_s: Counter[str] = Counter()
        self.bar = tqdm(
            total=done_before + total,
            initial=done_before,
            unit="decision",
            dynamic_ncols=True,
            disable=None,
            file=sys.stderr,
        )

    def on_event(self, kind: str, payload: Any) -> None:
        pass

    def on_done(self, task: tuple[str, str], line: dict) -> None:
        name = line["variant"]
        self.count += 1
        if self.to_make is not None:
            self.to_make[name] -= 1
        if CAPTURE_REFUSED_KEY in line:
            self.refused.append(line["state"])
            said = f"no decision, the views cannot be captured: {line[CAPTURE_REFUSED_KEY]}"
        else:
            self.file.write(json.dumps(line) + "\n")
            self.file.flush()
            self.decided[name] += 1
            self.successes[name] += line["outcome"] == "success"
            kind = f" ({line['kind']})" if line["outcome"] == "failure" and line["kind"] else ""
            left = ""
            if self.to_make is not None:
                self.wall_s[name] += line["wall_s"]
                left = f" | ~{duration_text(self.seconds_left())} left"
            said = f"{line['outcome']}{kind}, {line['wall_s']:.1f} s{left}"
        tqdm.write(f"[{self.count}/{self.total}] {name} {line['state']}: {said}", file=sys.stdout)
        self.bar.update(1)
        self.bar.set_postfix_str(
            ", ".join(f"{n} {self.successes[n]}/{d}" for n, d in self.decided.items())
        )

    def seconds_left(self) -> float:
        """Estimated seconds until the decisions of `variants` are made (see the class)."""
        means = {v: self.wall_s[v] / self.decided[v] for v in self.wall_s if self.decided[v]}
        slowest = max(means.values(), default=0.0)
        work = sum(n * means.get(v, slowest) for v, n in self.to_make.items() if n > 0)
        return work / self.parallel

    def on_error(self, task: tuple[str, str], traceback: str) -> None:
        self.errors += 1
        if self.to_make is not None:
            self.to_make[task[0]] -= 1
        tqdm.write(f"{task[0]} on {task[1]} failed:\n{traceback}", file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
        self.file.close()


# -- the tables ------------------------------------------------------------------------------------


VERIFIED_FIELDS = (
    "grasp_pose", "width", "score", "num_grasps", "num_points", "outcome", "failure_reason",
    "grasped_object", "kind", "depth_rmse_m",
)  # fmt: skip
"""What of a logged decision `verify` compares with the one made again (not the seconds,
threads or machine)."""


def verify(
    run_dir: Path,
    states_file: Path,
    states: Sequence[DecisionState],
    variants: Sequence[str],
    count: int = 8,
    threads: int | None = None,
    workers: int = 1,
) -> None:
    """Decide again `count` of the decisions `run_dir` holds of each of `variants`, spread over
    the pool's order, from the variant's stored spec and the run's own environment settings,
    and compare `VERIFIED_FIELDS` with the logged lines; prints each difference, writes nothing
    to the run directory, exits 1 when one differs. `states_file` must be the pool the run
    decided on (its SHA-256 is checked)."""
    stored = json.loads((run_dir / "config.json").read_text())
    if stored["states_sha256"] != hashlib.sha256(states_file.read_bytes()).hexdigest():
        raise SystemExit(f"{run_dir} decided on other states than {states_file}")
    specs = read_variant_specs(run_dir)
    unknown = [name for name in variants if name not in specs]
    if unknown:
        raise SystemExit(f"{run_dir} holds no variant {unknown}; it holds {sorted(specs)}")
    order = {s.id: i for i, s in enumerate(states)}
    logged: dict[tuple[str, str], dict] = {}
    for line in read_jsonl(run_dir / "decisions.jsonl"):
        if line["variant"] in variants and line["state"] in order:
            logged.setdefault((line["variant"], line["state"]), line)
    todo = []
    for name in variants:
        held = sorted((k for k in logged if k[0] == name), key=lambda k: order[k[1]])
        if not held:
            raise SystemExit(f"{run_dir} holds no decision of {name!r} on these states")
        n = min(max(count, 1), len(held))
        todo += [held[i * len(held) // n] for i in range(n)]
    config = dataclasses.replace(
        load_run_config(run_dir),
        policies=tuple(PolicySpec(**specs[name]) for name in variants),
    )
    for name, differences in policy_record_changes(
        run_dir, policy_records(config.policies, config.fingers)
    ).items():
        shown = "; ".join(differences[:8]) + (" ..." if len(differences) > 8 else "")
        print(
            f"{name} is built otherwise than when it was logged ({shown}): a decision that "
            "differs below may be that change",
            flush=True,
        )
    made: dict[tuple[str, str], dict] = {}
    collector = _Collector(made, len(todo))
    worker = DecisionWorker(config, states, threads, run_view_trajectory(run_dir))
    run_tasks(worker, todo, collector, workers=workers)
    differing = 0
    for key in todo:
        if key not in made:
            differing += 1
            print(f"{key[0]} {key[1]}: not decided again (an error)")
            continue
        if CAPTURE_REFUSED_KEY in made[key]:
            differing += 1
            print(f"{key[0]} {key[1]}: not decided again: {made[key][CAPTURE_REFUSED_KEY]}")
            continue
        changes = [
            f"{field} {logged[key].get(field)!r} -> {made[key].get(field)!r}"
            for field in VERIFIED_FIELDS
            if logged[key].get(field) != made[key].get(field)
        ]
        differing += bool(changes)
        print(f"{key[0]} {key[1]}: " + ("; ".join(changes) if changes else "as logged"))
    print(f"{len(todo) - differing} of {len(todo)} decisions made again as logged")
    if differing:
        raise SystemExit(1)


class _Collector:
    """Keeps each decision line made again by `verify`, keyed by (variant, state)."""

    def __init__(self, made: dict[tuple[str, str], dict], total: int) -> None:
        self.made, self.total = made, total

    def on_event(self, kind: str, payload: Any) -> None:
        pass

    def on_done(self, task: tuple[str, str], line: dict) -> None:
        self.made[tuple(task)] = line
        print(f"[{len(self.made)}/{self.total}] {task[0]} {task[1]}: decided again", flush=True)

    def on_error(self, task: tuple[str, str], traceback: str) -> None:
        print(f"{task[0]} {task[1]} failed:\n{traceback}", file=sys.stderr, flush=True)
