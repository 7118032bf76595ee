"""What decides a run's records: the policies (as JSON-able specs that any process can rebuild)
and the cells and rounds they play. `config.json` of a run directory is `config_to_json`;
`load_config` also reads the config.json of runs logged before policies were specs, and of runs
logged before the Panda's fingers were a choice (they had gymnasium-robotics' 1.75x fingers).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rgbgrasp_env.trajectories import load_trajectory_file, trajectory_label
from rgbgrasp_task.registry import is_entry_point, resolve_entry_point, short_name

METHOD_POLICY_FACTORY = "rgbgrasp_agent.policy:method_policy"
"""The factory of the built-in agent's named methods: `(workspace, *, method, detector=None,
detector_options=None, reconstructor=None, reconstructor_options=None) -> policy`. A string:
the protocol never imports the agent, a worker resolves it."""
LEGACY_NERF_METHODS = ("rgbgrasp", "rgbgrasp-no-rank", "instant-ngp")
"""The methods that old config.json files' `nerf_steps` / `nerf_warm_start_steps` applied to."""
POLICY_LABELS = ("policy", "detector", "reconstructor")
"""The labels every round line carries (None where a spec does not set one)."""
LEGACY_FINGERS = "gymnasium-robotics"
"""The fingers of runs whose config.json names none: the only ones the environment had then."""
LEGACY_KEYS = ("methods", "nerf_steps", "nerf_warm_start_steps")
"""Fields of an old config.json that `config_from_json` translates."""


@dataclass(frozen=True)
class PolicySpec:
    """A policy as a worker process or Ray actor rebuilds it:
    `resolve_entry_point(factory)(workspace, **options)`."""

    name: str
    """Its name in the run: the `method` field of every record (the report groups by it)."""
    factory: str
    """"module:attribute" of a callable `(workspace, **options) -> policy`; a policy has
    `reset()` and `act(obs, info) -> action` (`rgbgrasp_task.policy`)."""
    options: Mapping[str, Any] = field(default_factory=dict)
    """Keyword arguments of the factory (JSON-able)."""
    labels: Mapping[str, Any] = field(default_factory=dict)
    """What names the policy in round lines: `policy` (the method or the entry point),
    `detector`, `reconstructor` (None: the policy's own); JSON-able."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise ValueError(f"a policy name must be a non-empty string without '/': {self.name!r}")
        if not is_entry_point(self.factory):
            raise ValueError(f"policy {self.name!r}: factory {self.factory!r} is not module:attr")
        for what in ("options", "labels"):
            try:
                json.dumps(getattr(self, what))
            except (TypeError, ValueError) as error:
                message = f"policy {self.name!r}: {what} must be JSON-able: {error}"
                raise ValueError(message) from None
        object.__setattr__(self, "options", _plain(self.options))
        object.__setattr__(self, "labels", _plain(self.labels))

    def build(self, workspace: Any, hand: Any = None) -> Any:
        """The policy, built for `workspace` (imports the factory's module); a factory with a
        `hand` parameter that the options do not set also gets `hand` (the environment's
        `rgbgrasp_task.hand.HandGeometry`, when given), so that it plans for the fingers the
        environment has."""
        factory = resolve_entry_point(self.factory)
        if not callable(factory):
            raise TypeError(f"policy {self.name!r}: {self.factory!r} is not callable")
        options = dict(self.options)
        if hand is not None and "hand" not in options and _takes_hand(factory):
            options["hand"] = hand
        return factory(workspace, **options)

    def round_labels(self) -> dict[str, Any]:
        """`POLICY_LABELS` (the factory when no `policy` label is set), then any other label."""
        labels = {key: self.labels.get(key) for key in POLICY_LABELS}
        labels["policy"] = labels["policy"] or self.factory
        labels.update({k: v for k, v in self.labels.items() if k not in labels})
        return labels


def method_spec(
    method: str,
    *,
    name: str | None = None,
    detector: str | None = None,
    detector_options: Mapping[str, Any] | None = None,
    reconstructor: str | None = None,
    reconstructor_options: Mapping[str, Any] | None = None,
) -> PolicySpec:
    """The spec of a named method of the built-in agent (`METHOD_POLICY_FACTORY`), with any
    part replaced: `detector` / `reconstructor` a registered name or a "module:attr" (None: the
    method's own), their options keyword arguments (dotted keys go through as they are)."""
    options: dict[str, Any] = {"method": method}
    if detector is not None:
        options["detector"] = detector
    if detector_options:
        options["detector_options"] = dict(detector_options)
    if reconstructor is not None:
        options["reconstructor"] = reconstructor
    if reconstructor_options:
        options["reconstructor_options"] = dict(reconstructor_options)
    labels = {"policy": method, "detector": detector, "reconstructor": reconstructor}
    return PolicySpec(name or method, METHOD_POLICY_FACTORY, options, labels)


def user_policy_spec(
    entry_point: str, *, name: str | None = None, options: Mapping[str, Any] | None = None
) -> PolicySpec:
    """The spec of a user's policy factory "module:attr"; named after the attribute by default."""
    if not is_entry_point(entry_point):
        raise ValueError(f"{entry_point!r} is not a 'module:attribute' entry point")
    default = short_name(entry_point)
    return PolicySpec(name or default, entry_point, dict(options or {}), {"policy": entry_point})


@dataclass(frozen=True)
class ProtocolConfig:
    """Everything that decides a run's records (the worker count and the backend do not)."""

    policies: tuple[PolicySpec, ...] = ()
    """The policies to evaluate, each a `PolicySpec` (`method_spec`, `user_policy_spec`)."""
    scenes: tuple[str, ...] = ("pile", "packed")
    """Scene types: pile | packed."""
    materials: tuple[str, ...] = ("diffuse", "mixed")
    """Material modes: diffuse | specular | transparent | mixed."""
    trajectories: tuple[str, ...] = ("approach",)
    """Camera trajectories: approach | approach-arc-<degrees> (the approach over another arc) |
    circular-<view range in degrees> (the paper's: 90, 180, 270, 360) | a name registered in
    `rgbgrasp_env.trajectories` | a "module:attr" | the label of a `trajectory_files` entry."""
    trajectory_files: Mapping[str, str] = field(default_factory=dict)
    """User trajectories: label ("user-<hash>") -> path of a (V, 4, 4) .npy of camera-to-world
    poses (OpenCV, metres); each worker loads the file and checks its label."""
    rounds: int = 20
    """Clutter-removal rounds per cell."""
    seed: int = 0
    """Scene seed of round 0; round r uses seed + r in every cell."""
    num_objects: int = 5
    """Objects per scene."""
    num_views: int = 12
    """Views per trajectory (a trajectory file has its own)."""
    image_size: tuple[int, int] = (240, 320)
    """(height, width) of the views, pixels."""
    robot: str = "panda"
    """panda (the full arm, IK) | flying (a free hand, as VGN simulates)."""
    fingers: str = "franka"
    """The Panda's fingers: franka (the real Franka Hand's) | gymnasium-robotics (the model's
    1.75x ones, which runs logged before this field had); the methods plan for them."""
    object_set: str = "test"
    """train | test (procedural split) or a folder of meshes."""
    rmse_stride: int = 2
    """Depth RMSE over every rmse_stride-th pixel of each view (all policies alike)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "policies", tuple(self.policies))
        for name in ("scenes", "materials", "trajectories"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "image_size", tuple(int(v) for v in self.image_size))
        object.__setattr__(self, "trajectory_files", dict(self.trajectory_files))
        names = [p.name for p in self.policies]
        if len(set(names)) != len(names):
            raise ValueError(f"policy names must be distinct: {names}")
        if len(set(self.trajectories)) != len(self.trajectories):
            raise ValueError(f"trajectories must be distinct: {list(self.trajectories)}")
        for label in self.trajectories:
            if label not in self.trajectory_files:
                _check_trajectory_name(label)
        for name, least in (("rounds", 1), ("seed", 0), ("rmse_stride", 1)):
            check_whole_number(name, getattr(self, name), least)
        from rgbgrasp_env.robot import check_fingers  # the robot model's import is slow

        check_fingers(self.fingers)

    def check(self) -> None:
        """Check every cell's environment arguments as the environment itself does
        (`rgbgrasp_env.clutter_removal_env.check_env_arguments`: scene, materials, robot,
        object set, number of objects and views, image size, trajectory), without building
        one: a ValueError (FileNotFoundError for a missing mesh folder) whose one-line message
        names the bad value. What a run calls before its first round; the constructor checks
        only what needs no file and no environment, so that any run directory's config loads."""
        from rgbgrasp_env.clutter_removal_env import check_env_arguments  # imports MuJoCo

        for scene in self.scenes:
            for materials in self.materials:
                for label in self.trajectories:
                    check_env_arguments(
                        scene=scene,
                        num_objects=self.num_objects,
                        materials=materials,
                        trajectory=self.trajectory(label),
                        num_views=self.num_views,
                        image_size=self.image_size,
                        robot=self.robot,
                        object_set=self.object_set,
                        fingers=self.fingers,
                    )

    @property
    def policy_names(self) -> tuple[str, ...]:
        """The policies' names, in run order."""
        return tuple(p.name for p in self.policies)

    def policy(self, name: str) -> PolicySpec:
        """The spec named `name`."""
        for spec in self.policies:
            if spec.name == name:
                return spec
        raise KeyError(f"no policy {name!r} in this config: {list(self.policy_names)}")

    def cells(self) -> list[tuple[str, str, str, str]]:
        """(policy name, scene, materials, trajectory) of every cell, in run order."""
        return [
            (p, s, m, t)
            for s in self.scenes
            for m in self.materials
            for t in self.trajectories
            for p in self.policy_names
        ]

    def trajectory(self, label: str) -> str | np.ndarray:
        """What the environment's `trajectory=` takes for `label`: the built-in name, or the
        (V, 4, 4) poses of its file (ValueError if the file no longer has that label)."""
        if label not in self.trajectory_files:
            return label
        path = self.trajectory_files[label]
        poses = load_trajectory_file(path)
        if trajectory_label(poses) != label:
            raise ValueError(f"trajectory file {path} changed since the run began (not {label})")
        return poses


def check_whole_number(name: str, value: Any, least: int) -> None:
    """ValueError naming `name` and `value` unless `value` is an integer (not a bool) >= `least`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < least:
        raise ValueError(f"{name} must be a whole number >= {least}, got {value!r}")


# -- trajectories -------------------------------------------------------------------------------


def _check_trajectory_name(name: str) -> None:
    """ValueError unless `name` is a registered trajectory (or family member) or an entry point."""
    from rgbgrasp_env.trajectories import parse_trajectory_name

    if not is_entry_point(name):
        parse_trajectory_name(name)


def trajectory_file_entry(path: str | Path) -> tuple[str, str]:
    """(label, absolute path) of a trajectory file, for `ProtocolConfig.trajectory_files`."""
    resolved = Path(path).expanduser().resolve()
    return trajectory_label(load_trajectory_file(resolved)), str(resolved)


# -- config.json --------------------------------------------------------------------------------


def config_to_json(config: ProtocolConfig) -> dict[str, Any]:
    """The config as plain JSON types (what config.json holds)."""
    return _plain(dataclasses.asdict(config))


def config_from_json(data: Mapping[str, Any]) -> ProtocolConfig:
    """A `ProtocolConfig` from `config_to_json`'s output, or from an old config.json (fields
    `methods`, `nerf_steps`, `nerf_warm_start_steps`: each method becomes its `method_spec`; no
    `fingers`: `LEGACY_FINGERS`, the fingers it was logged with)."""
    fields = {f.name for f in dataclasses.fields(ProtocolConfig)}
    unknown = sorted(set(data) - fields - set(LEGACY_KEYS))
    if unknown:
        # Dropping them would give defaults where the file meant something else (a decision
        # benchmark's config.json nests its settings under "environment").
        raise ValueError(f"not a clutter-removal protocol config: unknown fields {unknown}")
    given = {k: v for k, v in data.items() if k in fields}
    given.setdefault("fingers", LEGACY_FINGERS)
    if "methods" in data and "policies" not in data:
        given["policies"] = [
            dataclasses.asdict(_legacy_method_spec(m, data)) for m in data["methods"]
        ]
    given["policies"] = tuple(PolicySpec(**p) for p in given.get("policies", ()))
    for name in ("scenes", "materials", "trajectories", "image_size"):
        if name in given:
            given[name] = tuple(given[name])
    return ProtocolConfig(**given)


def _legacy_method_spec(method: str, data: Mapping[str, Any]) -> PolicySpec:
    options = {}
    if method in LEGACY_NERF_METHODS:
        if data.get("nerf_steps") is not None:
            options["steps"] = data["nerf_steps"]
        if data.get("nerf_warm_start_steps") is not None:
            options["warm_start_steps"] = data["nerf_warm_start_steps"]
    return method_spec(method, reconstructor_options=options)


def load_config(run_dir: str | Path) -> ProtocolConfig:
    """The config stored in a run directory's config.json (either format)."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run directory: it has no config.json")
    try:
        return config_from_json(json.loads(path.read_text()))
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None


def same_config(stored: Mapping[str, Any], config: ProtocolConfig) -> bool:
    """Whether a config.json's content (either format) is `config`."""
    return config_to_json(config_from_json(stored)) == config_to_json(config)


def field_docs(cls: type) -> dict[str, str]:
    """Each dataclass field's docstring (the string literal under it in the class body)."""
    body = ast.parse(inspect.getsource(cls)).body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr):
            if isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = inspect.cleandoc(nxt.value.value)
    return docs


def _takes_hand(factory: Any) -> bool:
    try:
        return "hand" in inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a callable without a signature (a builtin)
        return False


def _plain(value: Any) -> Any:
    """`value` as JSON reads it back (tuples become lists, mappings dicts)."""
    return json.loads(json.dumps(value))
