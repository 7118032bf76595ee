"""The clutter-removal benchmark at tiny settings: a smoke run of the non-NeRF methods, resume
after a kill mid-round gives the records of an uninterrupted run, workers and Ray give the serial
records, SIGTERM stops on a committed round, and a run in the old config format resumes."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import signal
from pathlib import Path

import pytest

from benchmarks.clutter_removal import benchmark_config, main, parse_args
from benchmarks.report import write_summary
from benchmarks.report.machines import machines_of, seconds_by_machine
from benchmarks.report.write import write_report
from rgbgrasp_env.protocol import TIMING_KEYS, ProtocolConfig, load_runs, read_jsonl, round_key
from rgbgrasp_env.protocol import run_benchmark as run_protocol
from rgbgrasp_env.protocol.progress import Progress
from rgbgrasp_env.protocol.records import machine_description


def run_benchmark(config, run_dir, workers=1, max_rounds=None, backend="local"):
    """The protocol's run, with the run directory's tables, as the command line runs it."""
    return run_protocol(config, run_dir, workers, max_rounds, backend, report=write_summary)


TINY = benchmark_config(
    ("rgbd-single", "rgbd-fused", "gt-depth"),
    scenes=("pile",),
    materials=("mixed",),
    trajectories=("approach",),
    rounds=1,
    seed=1,  # a seed whose tiny scene gives grasps to attempt
    num_objects=2,
    num_views=3,
    image_size=(48, 64),
    robot="flying",
)


def _records(run_dir: Path, name: str) -> list[str]:
    """A log's lines without the fields that vary with the machine's speed, sorted."""
    out = []
    for record in read_jsonl(run_dir / f"{name}.jsonl"):
        for key in TIMING_KEYS:
            record.pop(key, None)
        out.append(json.dumps(record, sort_keys=True))
    return sorted(out)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("reference")
    assert run_benchmark(TINY, run_dir) == 0
    return run_dir


def test_smoke_run_writes_the_run_directory(reference_run: Path):
    assert {p.name for p in reference_run.iterdir()} >= {
        "config.json",
        "attempts.jsonl",
        "rounds.jsonl",
        "summary.json",
        "summary.md",
        "summary_outcomes.json",
        "summary_sr_dr.png",
    }
    assert "## In the paper's form" in (reference_run / "summary.md").read_text()
    rounds = read_jsonl(reference_run / "rounds.jsonl")
    assert sorted(r["method"] for r in rounds) == sorted(TINY.policy_names)
    assert all(r["policy"] == r["method"] and r["view_range_deg"] == 90.0 for r in rounds)
    assert len({r["seed"] for r in rounds}) == 1  # the same scene for every method
    assert {r["machine"] for r in rounds} == {machine_description()}
    attempts = read_jsonl(reference_run / "attempts.jsonl")
    assert any(a["outcome"] in ("success", "failure") for a in attempts)
    for a in attempts:
        assert {"grasp_pose", "width", "score", "outcome", "failure_reason", "timing"} <= set(a)
        assert {"reconstruct_s", "detect_s"} <= set(a["timing"])
        if a["grasp_pose"] is not None:
            assert len(a["grasp_pose"]) == 7
    for r in rounds:
        executed = [
            a for a in attempts if a["method"] == r["method"] and a["outcome"] != "no_grasp"
        ]
        assert r["attempts"] == len(executed)
        assert r["successes"] == sum(a["outcome"] == "success" for a in executed)
    oracle = [a for a in attempts if a["method"] == "gt-depth"]
    assert all(a["depth_rmse_m"] == 0.0 for a in oracle)
    rows = json.loads((reference_run / "summary.json").read_text())["rows"]
    assert {row["method"] for row in rows} == set(TINY.policy_names)
    assert {
        "success_rate",
        "declutter_rate",
        "success_rate_ci95",
        "depth_rmse_m",
        "reconstruct_s",
        "detect_s",
    } <= set(rows[0])
    assert run_benchmark(TINY, reference_run) == 0  # all committed: nothing reruns


def test_resume_after_a_kill_mid_round_gives_the_uninterrupted_records(
    reference_run: Path, tmp_path: Path
):
    run_dir = tmp_path / "killed"
    assert run_benchmark(TINY, run_dir, max_rounds=1) == 0  # round 1 of 3 committed
    # The kill: part of the next round's attempts were written, the last line torn mid-write.
    committed = {json.dumps(r, sort_keys=True) for r in read_jsonl(run_dir / "rounds.jsonl")}
    assert len(committed) == 1
    next_method = TINY.policy_names[1]
    lines = [
        line
        for line in (reference_run / "attempts.jsonl").read_text().splitlines()
        if json.loads(line)["method"] == next_method
    ]
    with open(run_dir / "attempts.jsonl", "a") as f:
        f.write(lines[0] + "\n" + lines[0][: len(lines[0]) // 2])
    with open(run_dir / "rounds.jsonl", "a") as f:
        f.write('{"method": "rgbd-fused", "sce')
    assert run_benchmark(TINY, run_dir) == 0
    for name in ("attempts", "rounds"):
        assert _records(run_dir, name) == _records(reference_run, name)
    with pytest.raises(ValueError, match="another config"):
        run_benchmark(benchmark_config(rounds=1), run_dir)


def test_parallel_workers_give_the_serial_records(reference_run: Path, tmp_path: Path):
    # Fresh processes and environments per worker; the same seeds must give the same rounds.
    run_dir = tmp_path / "parallel"
    assert run_benchmark(TINY, run_dir, workers=2) == 0
    for name in ("attempts", "rounds"):
        assert _records(run_dir, name) == _records(reference_run, name)


def test_a_copied_run_directory_resumes_with_nothing_to_do(reference_run: Path, tmp_path: Path):
    copy = tmp_path / "copy"
    shutil.copytree(reference_run, copy)
    assert run_benchmark(TINY, copy) == 0
    assert run_benchmark(TINY, copy, workers=2) == 0  # no worker processes for no rounds
    assert _records(copy, "attempts") == _records(reference_run, "attempts")


def test_time_left_counts_the_rounds_in_flight(capsys):
    # Two workers: when the first round ends at 100 s the other counts as half done, so
    # 1.5 rounds of work took 100 s and 8.5 remain (a serial run would say 900 s).
    progress = Progress(total=10, done_before=0, parallel=2)
    progress.done = 1
    assert math.isclose(progress.seconds_left(100.0), 8.5 * 100.0 / 1.5)
    serial = Progress(total=10, done_before=0)
    serial.done = 1
    assert math.isclose(serial.seconds_left(100.0), 900.0)
    progress.done = 10  # the last round: nothing in flight, nothing left
    assert progress.seconds_left(1000.0) == 0.0
    # A resumed run's rates count the rounds committed before it.
    before = [{"successes": 3, "attempts": 4, "removed": 3, "objects": 5}]
    resumed = Progress(total=2, done_before=1, before=before)
    assert resumed.rates() == (0.75, 0.6) and resumed.bar.n == 1 and resumed.bar.total == 3
    # Per method: the slow method's rounds count at its own mean, an unseen one at the slowest.
    by_method = Progress(total=4, parallel=2, methods=["nerf", "nerf", "depth", "new"])
    by_method.round({"method": "depth", "successes": 1, "attempts": 1, "removed": 1,
                     "objects": 4, "wall_s": 2.0, "scene": "pile", "materials": "mixed",
                     "trajectory": "approach", "seed": 0, "end": "cleared"})  # fmt: skip
    assert by_method.seconds_left(2.0) == (2.0 + 2.0 + 2.0) / 2  # nothing slower seen yet
    by_method.round({"method": "nerf", "successes": 0, "attempts": 2, "removed": 0,
                     "objects": 4, "wall_s": 60.0, "scene": "pile", "materials": "mixed",
                     "trajectory": "approach", "seed": 0, "end": "failures"})  # fmt: skip
    assert by_method.seconds_left(62.0) == (60.0 + 60.0) / 2  # one nerf, one unseen left
    # An unseen method whose attempts have ended counts at its attempts' seconds times the
    # finished rounds' mean attempts (1.5 here), not at the slowest method's round.
    capsys.readouterr()
    by_method.attempt({"method": "new", "timing": {"reconstruct_s": 150.0, "grasp_s": 10.0}})
    assert capsys.readouterr().out == "[2/4] new: its first attempt took 160 s | ~150 s left\n"
    by_method.attempt(
        {"method": "new", "timing": {"reconstruct_s": 190.0, "grasp_s": 10.0, "reused": 1.0}}
    )
    by_method.attempt({"method": "nerf", "timing": {"reconstruct_s": 1000.0}})  # has rounds
    assert capsys.readouterr().out == ""  # a line for a method's first attempt alone
    assert math.isclose(by_method.seconds_left(62.0), (60.0 + 180.0 * 1.5) / 2)
    for p in (progress, serial, resumed, by_method):
        p.close()


def test_command_line_builds_the_config_and_guards_resume(capsys, tmp_path: Path):
    config, args = parse_args(
        ["--methods", "gt-depth", "--image-size", "48", "64", "--rounds", "2"]
    )
    assert config.policy_names == ("gt-depth",) and config.image_size == (48, 64)
    assert config.rounds == 2 and config.scenes == ProtocolConfig().scenes
    assert config.policies[0].options == {"method": "gt-depth"}
    assert args.workers == 1
    config, _ = parse_args(
        ["--methods", "rgbgrasp-no-rank", "rgbd-fused", "--nerf-steps", "7"]
        + ["--reconstructor-option", "trainer.lr=0.01", "--detector-option", "top_k=4"]
        + ["--detector", "antipodal", "--policy", "mine=rgbgrasp_agent.policy:make_agent"]
    )
    nerf, rgbd = config.policies[:2]
    assert nerf.options["reconstructor_options"] == {"trainer.lr": 0.01, "steps": 7}
    assert rgbd.options["reconstructor_options"] == {"trainer.lr": 0.01}
    assert rgbd.options["detector"] == "antipodal" and rgbd.labels["detector"] == "antipodal"
    assert rgbd.options["detector_options"] == {"top_k": 4}
    mine = config.policy("mine")
    assert (mine.factory, mine.labels) == (
        "rgbgrasp_agent.policy:make_agent",
        {"policy": mine.factory},
    )
    with pytest.raises(SystemExit, match="cannot import"):
        parse_args(["--policy", "no_such_module:make"])
    options = {"select": "best", "reconstructor_options": {"voxel_size": 0.004, "a": 1}}
    (tmp_path / "p.json").write_text(json.dumps(options))
    config, _ = parse_args(
        ["--methods", "rgbd-fused", "--policy-config", str(tmp_path / "p.json")]
        + ["--reconstructor-option", "a=2"]
    )
    assert config.policies[0].options == {
        "select": "best",
        "method": "rgbd-fused",
        "reconstructor_options": {"voxel_size": 0.004, "a": 2},  # the command line wins
    }
    with pytest.raises(SystemExit, match="no method"):
        parse_args(["--methods", "no-such-method"])
    with pytest.raises(SystemExit):
        parse_args(["--resume", "runs/x", "--rounds", "3"])
    assert "takes the run's own config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--help"])
    shown = capsys.readouterr().out
    assert "--rounds N" in shown and "rounds per cell (20)" in shown  # ProtocolConfig's default


def test_ray_backend_gives_the_serial_records(reference_run: Path, tmp_path: Path):
    import ray  # in the test extra, so this test always runs

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run_dir = tmp_path / "ray"
        assert run_benchmark(TINY, run_dir, workers=2, backend="ray") == 0
    finally:
        ray.shutdown()
    for name in ("attempts", "rounds"):
        assert _records(run_dir, name) == _records(reference_run, name)


def test_smoke_run_of_the_nerf_methods(tmp_path: Path):
    methods = ("rgbgrasp", "rgbgrasp-no-rank", "instant-ngp")
    fields = {k: getattr(TINY, k) for k in ("scenes", "materials", "rounds", "seed")}
    fields.update(num_objects=2, num_views=3, image_size=(48, 64), robot="flying")
    config = benchmark_config(methods, nerf_steps=2, **fields)
    assert run_benchmark(config, tmp_path) == 0
    rounds = read_jsonl(tmp_path / "rounds.jsonl")
    assert sorted(r["method"] for r in rounds) == sorted(methods)
    attempts = read_jsonl(tmp_path / "attempts.jsonl")
    assert {a["method"] for a in attempts} == set(methods)
    assert all(a["depth_rmse_m"] is not None and a["depth_rmse_m"] > 0 for a in attempts)
    stored = json.loads((tmp_path / "config.json").read_text())["policies"]
    assert all(p["options"]["reconstructor_options"] == {"steps": 2} for p in stored)


def test_sigterm_stops_on_a_committed_round_with_a_summary_and_resumes(tmp_path: Path):
    import os
    import signal
    import subprocess
    import sys
    import time

    run_dir = tmp_path / "terminated"
    flags = ["--methods", *TINY.policy_names, "--scenes", "pile", "--materials", "mixed"]
    flags += ["--rounds", "2", "--seed", "1", "--num-objects", "2", "--num-views", "3"]
    flags += ["--image-size", "48", "64", "--robot", "flying", "--out", str(run_dir)]
    cmd = [sys.executable, "-m", "benchmarks.clutter_removal"]
    proc = subprocess.Popen(cmd + flags, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    rounds = run_dir / "rounds.jsonl"
    deadline = time.time() + 300
    while not (rounds.exists() and rounds.read_text().count("\n") >= 1):
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read().decode()
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    assert "continue with --resume" in err.decode()
    done = len(read_jsonl(rounds))
    assert 1 <= done < 6, "the run finished before the signal: nothing was tested"
    summary = json.loads((run_dir / "summary.json").read_text())
    assert sum(row["rounds"] for row in summary["rows"]) == done
    config = dataclasses.replace(TINY, rounds=2)
    assert run_benchmark(config, run_dir) == 0
    keys = [(r["method"], r["round"]) for r in read_jsonl(rounds)]
    assert len(keys) == len(set(keys)) == 6


def test_a_report_over_rounds_from_two_machines_names_both(reference_run: Path, tmp_path: Path):
    rounds, attempts = load_runs([reference_run])
    elsewhere = [{**r, "machine": "Other CPU, 2 cores, Linux"} for r in rounds[:1]]
    mixed = elsewhere + rounds[1:]
    assert machines_of(mixed) == (
        f"{machine_description()} ({len(rounds) - 1} rounds); Other CPU, 2 cores, Linux (1 round)"
    )
    assert machines_of(rounds) == machine_description()
    legacy = [{k: v for k, v in r.items() if k != "machine"} for r in rounds]
    assert machines_of(legacy) == "machine not recorded"
    path, _ = write_report(mixed, attempts, tmp_path)
    assert json.loads(path.read_text())["machine"] == machines_of(mixed)
    assert (
        f"Machine: {machines_of(mixed)}" in (tmp_path / "clutter_removal_outcomes.md").read_text()
    )
    by_machine = json.loads((tmp_path / "clutter_removal_seconds_by_machine.json").read_text())
    assert by_machine["rows"] == seconds_by_machine(mixed, attempts)
    write_report(rounds, attempts, tmp_path / "one_machine")
    assert not (tmp_path / "one_machine" / "clutter_removal_seconds_by_machine.json").exists()


def test_seconds_by_machine_keep_each_machines_times_apart(reference_run: Path):
    rounds, attempts = load_runs([reference_run])
    moved = round_key(rounds[0])
    elsewhere = [
        {**r, "machine": "Other CPU, 2 cores, Linux"} if round_key(r) == moved else r
        for r in rounds
    ]
    rows = seconds_by_machine(elsewhere, attempts)
    for row in rows:
        mine = [
            a["timing"].get("reconstruct_s", 0.0) + a["timing"].get("cloud_s", 0.0)
            for a in attempts
            if a["method"] == row["method"]
            and (round_key(a) == moved) == (row["machine"] == "Other CPU, 2 cores, Linux")
        ]
        assert row["decisions"] == len(mine)
        assert row["reconstruct_s"] == pytest.approx(sum(mine) / len(mine), abs=1e-4)
    assert sum(row["rounds"] for row in rows) == len(rounds)
    assert {row["machine"] for row in rows} == {machine_description(), "Other CPU, 2 cores, Linux"}


def test_a_run_in_the_old_config_format_resumes_from_the_command_line(
    reference_run: Path, tmp_path: Path
):
    """A run directory written before policies were specs (config.json with `methods`)."""
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    new = json.loads((reference_run / "config.json").read_text())
    old = {k: v for k, v in new.items() if k not in ("policies", "trajectory_files")}
    old = {"methods": list(TINY.policy_names), **old, "nerf_steps": None}
    old["nerf_warm_start_steps"] = None
    (run_dir / "config.json").write_text(json.dumps(old, indent=2) + "\n")
    handler = signal.getsignal(signal.SIGTERM)
    try:
        main(["--resume", str(run_dir), "--max-rounds", "1"])
        main(["--resume", str(run_dir)])  # not "another config"
    finally:
        signal.signal(signal.SIGTERM, handler)
    assert json.loads((run_dir / "config.json").read_text()) == old  # left as it was
    for name in ("attempts", "rounds"):
        assert _records(run_dir, name) == _records(reference_run, name)
