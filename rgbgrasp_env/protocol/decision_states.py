"""Frozen decision states: the scenes that logged rounds decided in, kept as object poses so that
any policy can decide once on each and have its grasp executed from that very state.

A `DecisionState` is a cell (scene, materials, trajectory), the round's scene seed, and where
the scene's objects were just before logged decision `attempt` of that round
(`rgbgrasp_env.scene_state`: positions m and quaternions w-first, world frame, and which were
present). A pool is built once by replaying logged rounds with their own run's config
(`replay.replay_to`); after that a state is restored without replaying anything:
`env.reset(seed=seed, options=state.reset_options())` builds the seeded scene (the same objects,
materials and sizes) and moves the objects to the logged poses, at rest. So a state stays valid
when the robot, its hand or the grasp execution changes, which would make a replay of the
logged actions leave the logged scene. The restored capture is the environment's own (the
camera trajectory and sensor noise are drawn after the scene is built), the same for every
policy that decides on the state; for a first decision it is the logged observation itself.

`build_pool` chooses, per cell, an equal number of first and of later decisions from each
source method's rounds (a common pool: no method is judged only on the states its own mistakes
led to), deterministically given a seed; states whose replay does not end as logged are
skipped. `write_states` / `read_states` keep a pool as JSON lines at full float precision.
`play_state` lets a policy decide on a restored state through the one round loop and executes
its grasp, with the failure kind against the true surfaces (`diagnosis`).
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rgbgrasp_env.grasp_execution import GraspExecutionConfig
from rgbgrasp_env.protocol.config import ProtocolConfig, load_config
from rgbgrasp_env.protocol.diagnosis import (
    GraspDiagnosis,
    diagnose_grasp,
    logged_grasp,
    true_surfaces,
)
from rgbgrasp_env.protocol.records import attempt_line, load_runs, round_key
from rgbgrasp_env.protocol.replay import replay_to
from rgbgrasp_env.protocol.round_loop import Step, play_round
from rgbgrasp_env.protocol.runner import make_env
from rgbgrasp_env.scene_state import object_state


class StateMismatchError(RuntimeError):
    """The environment's seeded scene is not the one a state was taken in (other objects: the
    object set or the scene generation changed since the pool was built)."""


@dataclass(frozen=True, eq=False)
class DecisionState:
    """The scene just before one logged decision, as object poses."""

    id: str
    """Unique in a pool: "<scene>-<materials>-<trajectory>-seed<seed>-attempt<attempt>-
    <source method>"."""
    scene: str
    """pile | packed."""
    materials: str
    trajectory: str
    """The trajectory label of the round (`ProtocolConfig.trajectories`)."""
    seed: int
    """The round's scene seed (`env.reset(seed=...)`)."""
    attempt: int
    """Index of the logged decision this state precedes in its round (0: the round's first)."""
    source_method: str
    """The method whose logged round led to this state (for a first decision, nominal: the
    first state of a seed is the same for every method)."""
    source_run: str
    """The run directory of that round, as given to `build_pool`."""
    source_round: int
    num_objects: int
    """`num_objects` of the environment (the length of the arrays below)."""
    object_set: str
    """`object_set` of the environment (the seed picks the scene's objects from it)."""
    object_poses: np.ndarray
    """(N, 7) float64: each object's position (m) and unit quaternion (w, x, y, z), world
    frame; an absent object's row is its parking pose (not used)."""
    object_present: np.ndarray
    """(N,) bool: which objects are in the scene."""
    object_names: tuple[str, ...]
    """The scene's object names, checked on restore."""

    def __post_init__(self) -> None:
        poses = np.array(self.object_poses, dtype=np.float64)
        present = np.array(self.object_present, dtype=bool)
        if poses.shape != (self.num_objects, 7) or present.shape != (self.num_objects,):
            raise ValueError(
                f"state {self.id}: object_poses {poses.shape} and object_present "
                f"{present.shape} do not fit {self.num_objects} objects"
            )
        poses.flags.writeable = False
        present.flags.writeable = False
        object.__setattr__(self, "object_poses", poses)
        object.__setattr__(self, "object_present", present)
        object.__setattr__(self, "object_names", tuple(self.object_names))

    @property
    def first(self) -> bool:
        """Whether this is the state of a round's first decision."""
        return self.attempt == 0

    @property
    def cell(self) -> tuple[str, str, str]:
        """(scene, materials, trajectory)."""
        return self.scene, self.materials, self.trajectory

    def reset_options(self) -> dict[str, np.ndarray]:
        """`env.reset(seed=self.seed, options=...)` that restores the state (fresh arrays)."""
        return {
            "object_poses": self.object_poses.copy(),
            "object_present": self.object_present.copy(),
        }

    def to_json(self) -> dict[str, Any]:
        """The state as plain JSON types; floats keep every bit (Python's float repr)."""
        return {
            "id": self.id,
            "scene": self.scene,
            "materials": self.materials,
            "trajectory": self.trajectory,
            "seed": self.seed,
            "attempt": self.attempt,
            "source_method": self.source_method,
            "source_run": self.source_run,
            "source_round": self.source_round,
            "num_objects": self.num_objects,
            "object_set": self.object_set,
            "object_poses": self.object_poses.tolist(),
            "object_present": self.object_present.tolist(),
            "object_names": list(self.object_names),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> DecisionState:
        return cls(**data)


ALL = "all"
"""The scene and materials of the cell that holds every state."""


def in_cell(line: Mapping[str, Any], cell: tuple[str, str]) -> bool:
    """Whether a decision line (or anything with "scene" and "materials") belongs to `cell`
    (scene, materials); (ALL, ALL) holds all."""
    return cell == (ALL, ALL) or (line["scene"], line["materials"]) == cell


def state_id(scene: str, materials: str, trajectory: str, seed: int, attempt: int, method: str):
    return f"{scene}-{materials}-{trajectory}-seed{seed}-attempt{attempt}-{method}"


# -- JSON lines -----------------------------------------------------------------------------------


def write_states(path: str | Path, states: Iterable[DecisionState]) -> None:
    """Write a pool, one state per line (ValueError on a repeated id)."""
    states = list(states)
    ids = [s.id for s in states]
    if len(set(ids)) != len(ids):
        raise ValueError("state ids must be unique in a pool")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("".join(json.dumps(s.to_json()) + "\n" for s in states))


def read_states(path: str | Path) -> list[DecisionState]:
    """The states of a pool file, in order (a line that does not parse is an error: a pool is
    written whole, never appended to)."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"no decision states at {path}: build them first")
    states = []
    for number, text in enumerate(Path(path).read_text().splitlines(), 1):
        try:
            states.append(DecisionState.from_json(json.loads(text)))
        except (ValueError, TypeError) as error:
            raise ValueError(f"{path}:{number}: not a decision state: {error}") from None
    return states


# -- restoring and deciding ------------------------------------------------------------------------


def restore(env: Any, state: DecisionState) -> tuple[dict, dict]:
    """Reset `env` (the state's cell, with `num_objects` and `object_set` as the state's) to the
    state: (obs, info) of its capture. `StateMismatchError` when the seeded scene holds other
    objects than the state's."""
    obs, info = env.reset(seed=state.seed, options=state.reset_options())
    names = tuple(info["object_names"])
    if names != state.object_names:
        raise StateMismatchError(
            f"state {state.id}: the seeded scene holds {list(names)}, the state "
            f"{list(state.object_names)}"
        )
    return obs, info


class _Restoring(gym.Wrapper):
    """The environment whose `reset(seed=...)` restores a state (what `play_round` calls)."""

    def __init__(self, env: Any, state: DecisionState) -> None:
        super().__init__(env)
        self.state = state

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed != self.state.seed or options:
            raise ValueError(f"a restored state resets only to its own seed {self.state.seed}")
        return restore(self.env, self.state)


class _FirstDecision:
    """Observer that samples the true surfaces of the state and stops after its one step."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.surfaces: list = []

    def before_step(self, obs: Any, info: Any, decision: Any) -> None:
        self.surfaces = true_surfaces(self.env.unwrapped.world)

    def after_step(self, *args: Any) -> bool:
        return True


@dataclass(frozen=True)
class StateDecision:
    """A policy's one decision on a restored state and how its execution ended."""

    step: Step
    """The decision's record fields, its depth RMSE against the true depth (m), and the
    step's outcome (`round_loop.Step`)."""
    line: dict[str, Any]
    """The step as an attempt line (`records.attempt_line`, keyed by the state's cell)."""
    diagnosis: GraspDiagnosis | None
    """The grasp against the state's true surfaces; None for "no grasp"."""


def play_state(
    env: Any,
    policy: Any,
    state: DecisionState,
    *,
    rmse_stride: int = 2,
) -> StateDecision:
    """Restore `state` in `env`, let `policy` decide once (`policy.reset()` first, as at a
    round's start), execute its action, and set the grasp against the true surfaces of the
    objects in the state (`diagnosis.diagnose_grasp` with the environment's hand and the grasp
    execution's transit distance); timing and depth RMSE as `play_round` measures them."""
    observer = _FirstDecision(env)
    result = play_round(
        _Restoring(env, state), policy, state.seed, observer=observer, rmse_stride=rmse_stride
    )
    step = result.steps[0]
    key = (state.source_method, state.scene, state.materials, state.trajectory, state.source_round)
    line = attempt_line(key, state.seed, state.attempt, step)
    grasp = logged_grasp(line)
    diagnosis = None
    if grasp is not None:
        sweep = GraspExecutionConfig().transit_distance
        diagnosis = diagnose_grasp(observer.surfaces, grasp, env.unwrapped.hand, sweep)
    return StateDecision(step, line, diagnosis)


# -- building a pool -------------------------------------------------------------------------------


def capture_state(
    env: Any,
    lines: Sequence[Mapping[str, Any]],
    attempt: int,
    source_run: str,
    object_set: str,
) -> DecisionState | None:
    """The state before logged decision `attempt` of a round (its attempt lines in order),
    replayed in `env` (the round's cell, built from its run's config, whose `object_set` is
    given); None if a step before it did not end as logged."""
    if replay_to(env, lines, attempt) is None:
        return None
    first = lines[0]
    unwrapped = env.unwrapped
    poses, present = object_state(unwrapped.world)
    return DecisionState(
        id=state_id(
            first["scene"],
            first["materials"],
            first["trajectory"],
            first["seed"],
            attempt,
            first["method"],
        ),
        scene=first["scene"],
        materials=first["materials"],
        trajectory=first["trajectory"],
        seed=int(first["seed"]),
        attempt=attempt,
        source_method=first["method"],
        source_run=source_run,
        source_round=int(first["round"]),
        num_objects=int(unwrapped.num_objects),
        object_set=object_set,
        object_poses=poses,
        object_present=present,
        object_names=tuple(o.mesh.name for o in unwrapped.world.objects),
    )


Capture = Callable[[Sequence[Mapping[str, Any]], int], "DecisionState | None"]
"""`(a round's attempt lines in order, attempt) -> its state, or None if its replay diverged`."""


def choose_states(
    rounds: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]],
    first: int,
    later: int,
    seed: int,
    capture: Capture,
) -> list[DecisionState]:
    """The states of one cell: for each source method (`rounds`: method -> its rounds of the
    cell, each its attempt lines in order), `first` first decisions and `later` later ones.

    First decisions come from distinct seeds across the sources (the first state of a seed is
    the same whoever plays it), drawn among the seeds every source played; later decisions from
    distinct rounds of each source, a random later attempt of each, another of the same round
    when its replay diverges, and the next round when none replays. The draws come from
    `seed` and the cell alone; a source with too few rounds gives fewer (a ValueError says so).
    """
    if not rounds:
        return []
    cell = _cell_of(rounds)
    rng = np.random.default_rng([seed, zlib.crc32("/".join(cell).encode())])
    methods = sorted(rounds)
    by_seed = {m: {int(r[0]["seed"]): r for r in rounds[m]} for m in methods}
    common = sorted(set.intersection(*(set(s) for s in by_seed.values())))
    if len(common) < first * len(methods):
        raise ValueError(
            f"{' / '.join(cell)}: {len(common)} seeds played by every source, too few for "
            f"{first} first decisions from each of {len(methods)}"
        )
    seeds = rng.permutation(common).tolist()
    states: list[DecisionState] = []
    for k, method in enumerate(methods):
        for s in seeds[k * first : (k + 1) * first]:
            state = capture(by_seed[method][s], 0)
            if state is None:  # a reset alone: never diverges
                raise RuntimeError(f"{method} seed {s}: the first state did not restore")
            states.append(state)
    for method in methods:
        taken = 0
        order = rng.permutation(len(rounds[method])).tolist()
        for index in order:
            if taken == later:
                break
            lines = rounds[method][index]
            for attempt in rng.permutation(np.arange(1, len(lines))).tolist():
                state = capture(lines, int(attempt))
                if state is not None:
                    states.append(state)
                    taken += 1
                    break
        if taken < later:
            raise ValueError(
                f"{' / '.join(cell)}: {method} has {taken} later decisions that replay, not {later}"
            )
    return states


def _cell_of(rounds: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]]) -> tuple[str, ...]:
    cells = {
        (r[0]["scene"], r[0]["materials"], r[0]["trajectory"])
        for lines in rounds.values()
        for r in lines
    }
    if len(cells) != 1:
        raise ValueError(f"choose_states takes the rounds of one cell, got {sorted(cells)}")
    return next(iter(cells))


def source_rounds(
    run_dirs: Sequence[str | Path], methods: Sequence[str]
) -> dict[tuple[str, str, str], dict[str, tuple[str, list[list[dict]]]]]:
    """cell -> method -> (its run directory, its committed rounds' attempt lines in order), for
    the first run directory that holds each method."""
    out: dict[tuple[str, str, str], dict[str, tuple[str, list[list[dict]]]]] = {}
    seen: set[str] = set()
    for run_dir in run_dirs:
        _, attempts = load_runs([Path(run_dir)])
        by_round: dict[tuple, list[dict]] = {}
        for a in attempts:
            if a["method"] in methods and a["method"] not in seen:
                by_round.setdefault(round_key(a), []).append(a)
        found = set()
        for key, lines in sorted(by_round.items()):
            method, scene, materials, trajectory, _ = key
            found.add(method)
            cell = out.setdefault((scene, materials, trajectory), {})
            cell.setdefault(method, (str(run_dir), []))[1].append(
                sorted(lines, key=lambda a: a["attempt"])
            )
        seen |= found
    missing = set(methods) - seen
    if missing:
        raise ValueError(f"no committed rounds of {sorted(missing)} in {list(map(str, run_dirs))}")
    return out


def build_pool(
    run_dirs: Sequence[str | Path],
    methods: Sequence[str],
    cells: Sequence[tuple[str, str, str]],
    *,
    first: int,
    later: int,
    seed: int = 0,
    on_state: Callable[[DecisionState], None] | None = None,
) -> list[DecisionState]:
    """A pool over `cells` ((scene, materials, trajectory)) from the committed rounds of
    `methods` in `run_dirs` (`choose_states` per cell), each state replayed with its run's own
    config (`load_config`, so the hand the rounds were logged with). `on_state` sees each state
    as it is taken (progress)."""
    sources = source_rounds(run_dirs, methods)
    pool: list[DecisionState] = []
    for cell in cells:
        if cell not in sources or set(sources[cell]) != set(methods):
            have = sorted(sources.get(cell, {}))
            raise ValueError(f"{' / '.join(cell)}: rounds of {have} only, not of {list(methods)}")
        envs: dict[str, Any] = {}
        configs: dict[str, ProtocolConfig] = {}

        def capture(lines, attempt, _cell=cell, _envs=envs, _configs=configs):
            method = lines[0]["method"]
            run_dir = sources[_cell][method][0]
            if run_dir not in _envs:
                _configs[run_dir] = load_config(run_dir)
                _envs[run_dir] = make_env(_configs[run_dir], *_cell)
            config = _configs[run_dir]
            state = capture_state(_envs[run_dir], lines, attempt, run_dir, config.object_set)
            if state is not None and on_state is not None:
                on_state(state)
            return state

        try:
            rounds = {m: sources[cell][m][1] for m in methods}
            pool += choose_states(rounds, first, later, seed, capture)
        finally:
            for env in envs.values():
                env.close()
    return pool
