"""A decision-benchmark run directory: its files, checks and what it was decided in.

`config.json` holds the environment settings (what observes a state: `OBSERVATION_FLAGS`, and
`VIEW_TRAJECTORY_KEY` when the views were captured along another trajectory than the pool's)
with the path and SHA-256 of the pool of states; `variants.json` each variant's policy spec;
`policies.json` what each policy was built of (`rgbgrasp_env.protocol.run_dir`);
`decisions.jsonl` one line per (variant, state) decision; `sessions.jsonl` a line per session
that decided; `VIEW_POSES_FILE` a user's view poses. Paths in the files are relative to the
repository root where they lie in it.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbgrasp_env.protocol import PolicySpec, ProtocolConfig
from rgbgrasp_env.protocol.config import config_from_json, config_to_json
from rgbgrasp_env.protocol.decision_states import DecisionState, read_states
from rgbgrasp_env.protocol.records import reopen_jsonl
from rgbgrasp_env.protocol.run_dir import AnotherConfigError, check_policy_records, policy_records
from rgbgrasp_env.trajectories import load_trajectory_file, trajectory_label

__all__ = [
    "OBSERVATION_FLAGS",
    "ROOT",
    "RUN_DIR",
    "STATES_FILE",
    "VIEW_POSES_FILE",
    "VIEW_TRAJECTORY_KEY",
    "environment_json",
    "load_run_config",
    "observation_arguments",
    "open_run_dir",
    "pool_states",
    "read_variant_specs",
    "run_config",
    "run_view_trajectory",
    "shown_path",
    "view_trajectory_config",
]

ROOT = Path(__file__).resolve().parents[2]
"""The repository root (the folder that holds the `benchmarks` package)."""
STATES_FILE = ROOT / "benchmarks" / "decision_states.jsonl"
"""The committed pool of frozen states, shipped as package data of `benchmarks`."""
RUN_DIR = ROOT / "benchmarks" / "results" / "runs" / "decision_benchmark"
"""The committed run directory of the decision benchmark (the default `--out`)."""
OBSERVATION_FLAGS = ("num_views", "image_size", "robot", "rmse_stride")
"""`ProtocolConfig` fields that are options here: how a state is observed and measured."""
VIEW_TRAJECTORY_KEY = "view_trajectory"
"""The key of `config.json`'s environment that names the trajectory a run captured every
state's views along instead of the pool's (`--view-trajectory`); absent when it kept the pool's.
A user's poses are named by their label ("user-<hash>") and kept in `VIEW_POSES_FILE`."""
VIEW_POSES_FILE = "view_trajectory.npy"
"""The run directory's own copy of the poses a `.npy` given to `--view-trajectory` held, so the
run does not depend on where that file was."""


def run_config(states: Sequence[DecisionState], args: argparse.Namespace) -> ProtocolConfig:
    """The environment settings of the run: the pool's objects, the options' observation."""
    scene_fields = {(s.num_objects, s.object_set) for s in states}
    if len(scene_fields) != 1:
        raise SystemExit(f"the states mix object counts and sets: {sorted(scene_fields)}")
    num_objects, object_set = scene_fields.pop()
    given = {f: getattr(args, f) for f in OBSERVATION_FLAGS if getattr(args, f) is not None}
    if "image_size" in given:
        given["image_size"] = tuple(given["image_size"])
    return ProtocolConfig(num_objects=num_objects, object_set=object_set, **given)


def environment_json(config: ProtocolConfig) -> dict[str, Any]:
    """What of a config decides a state's decisions (not the policies, cells or rounds)."""
    skip = {"policies", "scenes", "materials", "trajectories", "trajectory_files", "rounds", "seed"}
    return {k: v for k, v in config_to_json(config).items() if k not in skip}


def load_run_config(run_dir: Path) -> ProtocolConfig:
    """The environment settings a decision-benchmark run directory decided in (its
    `config.json`, as `open_run_dir` wrote it), to rebuild its environments: no policies."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a decision-benchmark run: it has no config.json")
    stored = json.loads(path.read_text())
    if "environment" not in stored:
        raise ValueError(f"{path} is not a decision-benchmark config (no 'environment')")
    environment = dict(stored["environment"])
    label = environment.pop(VIEW_TRAJECTORY_KEY, None)
    poses = Path(run_dir) / VIEW_POSES_FILE
    if label is not None and poses.is_file():
        environment["trajectory_files"] = {label: str(poses.resolve())}
    return config_from_json(environment)


def run_view_trajectory(run_dir: Path) -> str | None:
    """The trajectory `run_dir` captured the states' views along instead of the pool's, or None
    when it kept each state's own (`--view-trajectory`): a registered name, or the label of the
    poses in its `VIEW_POSES_FILE`."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text())["environment"].get(VIEW_TRAJECTORY_KEY)


def view_trajectory_config(
    config: ProtocolConfig, spec: str
) -> tuple[ProtocolConfig, str, np.ndarray | None]:
    """`config` able to capture along `--view-trajectory spec`: (the config, the trajectory's
    label, the poses of a `.npy` spec or None for a name). SystemExit naming the problem when
    `spec` is neither a registered name nor a readable trajectory file."""
    poses = None
    try:
        if spec.lower().endswith(".npy"):
            path = Path(spec).expanduser().resolve()
            poses = load_trajectory_file(path)
            label = trajectory_label(poses)
            config = dataclasses.replace(config, trajectory_files={label: str(path)})
        else:
            label = spec
        dataclasses.replace(config, trajectories=(label,))  # the config checks the name
    except (ValueError, OSError) as error:
        raise SystemExit(f"--view-trajectory: {error}") from None
    return config, label, poses


def open_run_dir(
    run_dir: Path,
    config: ProtocolConfig,
    states_file: Path,
    specs: Sequence[PolicySpec],
    view_trajectory: str | None = None,
    view_poses: np.ndarray | None = None,
) -> list[dict]:
    """Create or check `run_dir` (its `config.json`: the environment settings, the label of
    `view_trajectory` and the pool's hash; `variants.json`: each variant's spec;
    `policies.json`: what each variant's policy is built of, defaults included, checked on every
    resume: `run_dir.check_policy_records`) and return its complete decision lines;
    `sessions.jsonl` gets a line per session that decides (`run_dir.session_record`). A user's
    `view_poses` are kept in `VIEW_POSES_FILE`."""
    run_dir.mkdir(parents=True, exist_ok=True)
    environment = environment_json(config)
    if view_trajectory is not None:
        environment[VIEW_TRAJECTORY_KEY] = view_trajectory
    stored = {
        "environment": environment,
        "states_file": shown_path(states_file),
        "states_sha256": hashlib.sha256(states_file.read_bytes()).hexdigest(),
    }
    path = run_dir / "config.json"
    if path.exists():
        old = json.loads(path.read_text())
        if (
            old["environment"] != stored["environment"]
            or old["states_sha256"] != (stored["states_sha256"])
        ):
            raise SystemExit(
                f"{run_dir} holds decisions on other states or in other settings "
                f"({old['states_file']}, {old['environment']}); use another --out"
            )
    else:
        path.write_text(json.dumps(stored, indent=2) + "\n")
    if view_poses is not None and not (run_dir / VIEW_POSES_FILE).is_file():
        np.save(run_dir / VIEW_POSES_FILE, view_poses)
    variants_path = run_dir / "variants.json"
    variants = json.loads(variants_path.read_text()) if variants_path.exists() else {}
    for spec in specs:
        new = json.loads(json.dumps(dataclasses.asdict(spec)))
        if variants.get(spec.name, new) != new:
            raise SystemExit(
                f"{run_dir} holds a variant {spec.name!r} built otherwise ({variants[spec.name]}); "
                "use another --out"
            )
        variants[spec.name] = new
    log = run_dir / "decisions.jsonl"
    lines = reopen_jsonl(log)
    records = policy_records(specs, config.fingers)
    try:
        warnings = check_policy_records(run_dir, records, {x["variant"] for x in lines})
    except AnotherConfigError as error:
        raise SystemExit(str(error)) from None
    for warning in warnings:
        print(warning, file=sys.stderr, flush=True)
    variants_path.write_text(json.dumps(variants, indent=2) + "\n")
    return lines


def shown_path(path: Path) -> str:
    """`path` relative to the repository root where it lies in it, else absolute."""
    resolved = Path(path).resolve()
    return str(resolved.relative_to(ROOT)) if resolved.is_relative_to(ROOT) else str(resolved)


def read_variant_specs(run_dir: Path) -> dict[str, dict]:
    """`run_dir/variants.json`: {variant: its policy spec}; {} where there is none."""
    path = run_dir / "variants.json"
    return json.loads(path.read_text()) if path.exists() else {}


def observation_arguments(run_dir: Path) -> list[str]:
    """The command-line flags that observe the states as `run_dir` did (those of
    `OBSERVATION_FLAGS` off their defaults) and `--out` when it is not the default run
    directory: what a command needs to decide in that run directory again."""
    args = []
    path = Path(run_dir) / "config.json"
    if path.is_file():
        environment = json.loads(path.read_text())["environment"]
        defaults = environment_json(ProtocolConfig())
        for flag in OBSERVATION_FLAGS:
            value = environment.get(flag, defaults[flag])
            if value != defaults[flag]:
                values = value if isinstance(value, list) else [value]
                args += [f"--{flag.replace('_', '-')}", *map(str, values)]
        if VIEW_TRAJECTORY_KEY in environment:
            poses = Path(run_dir) / VIEW_POSES_FILE
            shown = shown_path(poses) if poses.is_file() else environment[VIEW_TRAJECTORY_KEY]
            args += ["--view-trajectory", shown]
    if Path(run_dir).resolve() != RUN_DIR.resolve():
        args += ["--out", shown_path(run_dir)]
    return args


def pool_states(run_dir: Path) -> list[DecisionState] | None:
    """The states of the pool `run_dir` decided on (its config.json's states file), or None
    when that file is gone or changed."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        return None
    stored = json.loads(path.read_text())
    states_file = Path(stored["states_file"])
    states_file = states_file if states_file.is_absolute() else ROOT / states_file
    if not states_file.is_file():
        return None
    if hashlib.sha256(states_file.read_bytes()).hexdigest() != stored["states_sha256"]:
        return None
    return read_states(states_file)
