"""A user's code through the command line: a policy and a detector from modules that are not part
of the package (a folder on PYTHONPATH), and a trajectory file, give a run directory whose records
name them, and a report."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks.policy_args import add_policy_arguments, build_policies
from rgbgrasp_env.protocol import load_config, read_jsonl
from rgbgrasp_env.trajectories import TrajectoryConfig, circular_trajectory, trajectory_label
from rgbgrasp_task.workspace import Workspace

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "user_modules", ROOT / "tests" / "protocol" / "user_modules.py"
)
user_modules = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(user_modules)
SMALL = ["--scenes", "pile", "--materials", "mixed", "--rounds", "1", "--seed", "1"]
SMALL += ["--num-objects", "2", "--num-views", "3", "--image-size", "48", "64", "--robot", "flying"]


def _run(args: list[str], user_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(user_dir), str(ROOT)])}
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=ROOT, env=env, capture_output=True, text=True
    )


def test_a_users_policy_detector_and_trajectory_run_through_the_command_line(tmp_path: Path):
    user_dir = tmp_path / "user_code"
    user_dir.mkdir()
    user_modules.write_user_modules(user_dir)
    poses = circular_trajectory(Workspace(), 60.0, 3, TrajectoryConfig()).T_world_cam
    np.save(tmp_path / "views.npy", poses)
    label = trajectory_label(poses)
    run_dir = tmp_path / "run"
    done = _run(
        ["benchmarks.clutter_removal", "--policy", "mypolicies:make", "--methods", "gt-depth"]
        + ["--detector", "mydetectors:TopDetector", "--detector-option", "depth=0.015"]
        + ["--trajectories", "approach", "--trajectory", str(tmp_path / "views.npy")]
        + SMALL
        + ["--out", str(run_dir)],
        user_dir,
    )
    assert done.returncode == 0, done.stderr
    config = load_config(run_dir)
    # A method whose detector is replaced is a variant of its own name in the records.
    assert config.policy_names == ("gt-depth+mydetectors:TopDetector", "make")
    assert config.trajectories == ("approach", label)
    rounds = read_jsonl(run_dir / "rounds.jsonl")
    assert len(rounds) == 4  # 2 policies x 2 trajectories
    by = {(r["method"], r["trajectory"]): r for r in rounds}
    mine = by[("make", label)]
    assert (mine["policy"], mine["detector"]) == ("mypolicies:make", None)
    assert mine["trajectory_file"] == str((tmp_path / "views.npy").resolve())
    assert abs(mine["view_range_deg"] - 60.0) < 1e-3  # measured about the scene by the env
    oracle = by[("gt-depth+mydetectors:TopDetector", "approach")]
    assert (oracle["policy"], oracle["detector"]) == ("gt-depth", "mydetectors:TopDetector")
    attempts = read_jsonl(run_dir / "attempts.jsonl")
    assert {a["method"] for a in attempts} == {"gt-depth+mydetectors:TopDetector", "make"}
    # TopDetector returns one grasp per cloud; the user's policy reports no extras.
    assert all(
        a["num_grasps"] == 1 for a in attempts if a["method"] == "gt-depth+mydetectors:TopDetector"
    )
    assert all(a["score"] is None for a in attempts if a["method"] == "make")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert {(r["method"], r["trajectory"]) for r in summary["rows"]} == set(by)

    report = _run(["benchmarks.clutter_removal_report", str(run_dir), "--name", "mine"], user_dir)
    assert report.returncode == 0, report.stderr
    table = (run_dir / "mine.md").read_text()
    assert f"### {label}:" in table and "| make |" in table

    again = _run(["benchmarks.clutter_removal", "--resume", str(run_dir)], user_dir)
    assert again.returncode == 0 and "4 rounds done, 0 to run" in again.stdout


def test_a_policy_that_does_not_import_fails_before_any_round(tmp_path: Path):
    done = _run(
        ["benchmarks.clutter_removal", "--policy", "nowhere:make", "--out", str(tmp_path / "r")],
        tmp_path,
    )
    assert done.returncode != 0 and "cannot import 'nowhere'" in done.stderr
    assert not (tmp_path / "r").exists()


def test_a_variant_of_one_method_gets_its_own_name():
    parser = argparse.ArgumentParser()
    add_policy_arguments(parser, ("gt-depth",))
    args = parser.parse_args(["--methods", "rgbgrasp", "--nerf-steps", "150", "--variant", "fast"])
    (spec,) = build_policies(args, ("gt-depth",))
    assert spec.name == "fast" and spec.options["reconstructor_options"]["steps"] == 150
    two = parser.parse_args(["--methods", "gt-depth", "rgbd-fused", "--variant", "x"])
    with pytest.raises(SystemExit, match="--variant names one method"):
        build_policies(two, ("gt-depth",))
