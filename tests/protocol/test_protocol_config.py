"""The protocol's config: specs any process rebuilds, config.json in both formats (the committed
runs' old one resumes as it is), trajectory files by label, and no agent code imported."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rgbgrasp_env.protocol import (
    METHOD_POLICY_FACTORY,
    PolicySpec,
    ProtocolConfig,
    config_from_json,
    config_to_json,
    load_config,
    method_spec,
    round_key,
    rounds_to_run,
    run_benchmark,
    trajectory_file_entry,
    user_policy_spec,
)
from rgbgrasp_env.protocol.run_dir import (
    POLICY_RECORDS_FILE,
    AnotherConfigError,
    check_policy_records,
    open_run_dir,
    policy_records,
)
from rgbgrasp_env.trajectories import TrajectoryConfig, circular_trajectory
from rgbgrasp_task.workspace import Workspace
from tests.tiny import tiny_config

COMMITTED_RUNS = sorted(
    p.parent
    for p in (Path(__file__).parents[2] / "benchmarks/results/runs").glob("**/config.json")
    if (p.parent / "rounds.jsonl").is_file()  # clutter-removal runs, not the decision benchmark's
)


def test_the_protocol_imports_no_agent_code():
    code = (
        "import sys, rgbgrasp_env.protocol, rgbgrasp_env.protocol.diagnosis, "
        "rgbgrasp_env.protocol.statistics, rgbgrasp_env.protocol.replay\n"
        "top = {m.split('.')[0] for m in sys.modules}\n"
        "bad = sorted(top & {'rgbgrasp_agent', 'benchmarks'})\n"
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


@pytest.mark.parametrize("run_dir", COMMITTED_RUNS, ids=lambda p: p.name)
def test_a_committed_run_loads_and_resumes_without_rerunning_a_round(run_dir: Path, tmp_path: Path):
    config = load_config(run_dir)
    old = json.loads((run_dir / "config.json").read_text())
    assert all(p.factory == METHOD_POLICY_FACTORY for p in config.policies)
    if "methods" in old:  # written before policies were specs
        assert config.policy_names == tuple(old["methods"])
        assert config.policies[0].options["method"] == old["methods"][0]
        assert (config.trajectories, config.rounds) == (tuple(old["trajectories"]), old["rounds"])
    copy = tmp_path / run_dir.name
    shutil.copytree(
        run_dir, copy, ignore=shutil.ignore_patterns("*.png", "summary*", "sessions.jsonl")
    )
    committed = {round_key(r) for r in open_run_dir(config, copy)}  # not "another config"
    todo = rounds_to_run(config, committed)
    # A committed run may be a chunk of a longer one: what is left is exactly what it lacks.
    assert len(committed) + len(todo) == config.rounds * len(config.cells())
    assert committed.isdisjoint(todo)
    assert run_benchmark(config, copy, max_rounds=0) == 0
    assert (copy / "config.json").read_text() == (run_dir / "config.json").read_text()
    assert (copy / "rounds.jsonl").read_text() == (run_dir / "rounds.jsonl").read_text()
    with pytest.raises(AnotherConfigError, match="another config"):
        open_run_dir(ProtocolConfig(policies=config.policies, rounds=1), copy)


def test_old_nerf_step_fields_become_the_nerf_methods_reconstructor_options():
    old = {"methods": ["rgbgrasp", "gt-depth"], "nerf_steps": 5, "nerf_warm_start_steps": 2}
    config = config_from_json({**old, "rounds": 3, "image_size": [48, 64]})
    nerf, oracle = config.policies
    assert nerf.options == {
        "method": "rgbgrasp",
        "reconstructor_options": {"steps": 5, "warm_start_steps": 2},
    }
    assert oracle.options == {"method": "gt-depth"}
    assert config.image_size == (48, 64) and config.rounds == 3
    assert config_from_json(config_to_json(config)) == config


def test_a_config_round_trips_through_json_with_user_policies_and_trajectory_files(
    tmp_path: Path,
):
    poses = circular_trajectory(Workspace(), 45.0, 3, TrajectoryConfig()).T_world_cam
    np.save(tmp_path / "views.npy", poses)
    label, path = trajectory_file_entry(tmp_path / "views.npy")
    assert label.startswith("user-") and Path(path).is_absolute()
    config = ProtocolConfig(
        policies=(
            method_spec("rgbd-fused", detector="mydetectors:Top", detector_options={"k": 2}),
            user_policy_spec("mypolicies:make", options={"width": 0.07}),
        ),
        trajectories=("circular-22.5", label),
        trajectory_files={label: path},
    )
    assert config.policy_names == ("rgbd-fused", "make")
    assert config.policy("rgbd-fused").round_labels() == {
        "policy": "rgbd-fused",
        "detector": "mydetectors:Top",
        "reconstructor": None,
    }
    assert config.policy("make").round_labels()["policy"] == "mypolicies:make"
    again = config_from_json(json.loads(json.dumps(config_to_json(config))))
    assert again == config
    np.testing.assert_array_equal(config.trajectory(label), poses)
    assert config.trajectory("circular-22.5") == "circular-22.5"
    np.save(tmp_path / "views.npy", poses[:2])  # the file changed under the run
    with pytest.raises(ValueError, match="changed since the run began"):
        config.trajectory(label)


def test_bad_specs_fail_when_made():
    with pytest.raises(ValueError, match="module:attr"):
        PolicySpec("x", "not_an_entry_point")
    with pytest.raises(ValueError, match="JSON-able"):
        PolicySpec("x", "m:f", options={"a": object()})
    with pytest.raises(ValueError, match="distinct"):
        ProtocolConfig(policies=(method_spec("gt-depth"), method_spec("gt-depth")))
    with pytest.raises(ValueError, match="unknown trajectory"):
        ProtocolConfig(trajectories=("spiral",))
    spec = user_policy_spec("mypolicies:make", name="mine")
    assert spec.name == "mine" and spec.labels == {"policy": "mypolicies:make"}


def test_a_config_with_unknown_fields_is_refused():
    """A field the protocol does not know is an error, never a default read in its place."""
    with pytest.raises(ValueError, match=r"unknown fields \['environment'\]"):
        config_from_json({"environment": {"fingers": "franka"}})
    with pytest.raises(ValueError, match="unknown fields"):
        config_from_json({**config_to_json(ProtocolConfig()), "num_object": 3})


def test_a_resume_with_a_policy_built_otherwise_is_refused_before_any_round(
    user_modules_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    """`policies.json` records each policy as built, defaults included: a default changed
    between two sessions of one run stops the resume, naming what changed, and adds no round."""
    import mypolicies

    config = tiny_config((), rounds=2)
    config = dataclasses.replace(config, policies=(user_policy_spec("mypolicies:make"),))
    assert run_benchmark(config, tmp_path, max_rounds=1) == 0
    stored = json.loads((tmp_path / POLICY_RECORDS_FILE).read_text())
    assert stored["make"]["record"]["width"] == 0.08  # a default no option named
    rounds = (tmp_path / "rounds.jsonl").read_text()
    monkeypatch.setattr(mypolicies.TopDownOnObjects.__init__, "__defaults__", (0.07,))
    with pytest.raises(
        AnotherConfigError, match=r"'make' is built otherwise .*width: 0.08 -> 0.07"
    ):
        run_benchmark(config, tmp_path)
    assert (tmp_path / "rounds.jsonl").read_text() == rounds
    monkeypatch.undo()
    assert run_benchmark(config, tmp_path) == 0  # built as before: it goes on
    assert len((tmp_path / "rounds.jsonl").read_text().splitlines()) == 2


def test_a_run_from_before_records_gets_one_with_a_warning(user_modules_dir: Path, tmp_path: Path):
    spec = user_policy_spec("mypolicies:make")
    records = policy_records([spec], "franka")
    (warning,) = check_policy_records(tmp_path, records, held={"make"})
    assert "no record of how it was built" in warning and "unchecked" in warning
    assert check_policy_records(tmp_path, records, held={"make"}) == []  # recorded now
    other = policy_records([user_policy_spec("mypolicies:make", name="new")], "franka")
    assert check_policy_records(tmp_path, other) == []  # a new policy: nothing held, no warning
    assert set(json.loads((tmp_path / POLICY_RECORDS_FILE).read_text())) == {"make", "new"}


def test_a_setting_added_to_the_code_since_is_taken_with_a_warning(
    user_modules_dir: Path, tmp_path: Path
):
    """A record that lacks a field the code has gained since (its default does what the code
    did before) is brought up to date with a warning; a field that went away is refused."""
    records = policy_records([user_policy_spec("mypolicies:make")], "franka")
    check_policy_records(tmp_path, records)
    path = tmp_path / POLICY_RECORDS_FILE
    stored = json.loads(path.read_text())
    older = {k: v for k, v in stored["make"]["record"].items() if k != "resets"}
    path.write_text(json.dumps({"make": {"sha256": "old", "record": older}}))
    (warning,) = check_policy_records(tmp_path, records, held={"make"})
    assert "lacks" in warning and "resets: 0" in warning
    assert json.loads(path.read_text()) == stored
    gone = {**stored["make"]["record"], "retired_option": 3}
    path.write_text(json.dumps({"make": {"sha256": "old", "record": gone}}))
    with pytest.raises(AnotherConfigError, match=r"retired_option: 3 -> \(absent\)"):
        check_policy_records(tmp_path, records, held={"make"})
