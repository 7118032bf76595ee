"""The clutter-removal benchmark at tiny settings: a smoke run of the non-NeRF methods, resume
after a kill mid-round gives the records of an uninterrupted run, and the reader's SR / DR / CI95
equal a hand computation on a fixture log."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import pytest

from benchmarks.clutter_removal import (
    TIMING_KEYS,
    BenchmarkConfig,
    Progress,
    parse_args,
    run_benchmark,
)
from benchmarks.clutter_removal_report import (
    load_runs,
    machines_of,
    outcomes,
    paired_comparisons,
    paired_ratio_difference,
    paper_form_tables,
    ratio_ci95,
    read_jsonl,
    round_key,
    seconds_by_machine,
    summarize,
    write_plots,
    write_report,
)
from benchmarks.results_file import machine_description

TINY = BenchmarkConfig(
    methods=("rgbd-single", "rgbd-fused", "gt-depth"),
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
    assert sorted(r["method"] for r in rounds) == sorted(TINY.methods)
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
    assert {row["method"] for row in rows} == set(TINY.methods)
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
    next_method = TINY.methods[1]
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
        run_benchmark(BenchmarkConfig(rounds=1), run_dir)


def _write_jsonl(path: Path, records: list[dict]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def _round(method: str, index: int, objects: int, removed: int, attempts: int, successes: int):
    return {
        "method": method,
        "scene": "pile",
        "materials": "mixed",
        "trajectory": "approach",
        "round": index,
        "seed": index,
        "objects": objects,
        "removed": removed,
        "attempts": attempts,
        "successes": successes,
    }


def _decision(method: str, index: int, outcome: str, rmse: float, detect_s: float) -> dict:
    return {
        **_round(method, index, 0, 0, 0, 0),
        "outcome": outcome,
        "depth_rmse_m": rmse,
        "timing": {"reconstruct_s": 1.0, "cloud_s": 0.5, "detect_s": detect_s},
    }


T975_ONE_DOF = 12.7062
"""97.5 % quantile of Student's t with one degree of freedom (two rounds), from the tables."""


def test_reader_matches_a_hand_computation(tmp_path: Path):
    first, second = tmp_path / "a", tmp_path / "b"
    first.mkdir()
    second.mkdir()
    rounds = [_round("m", 0, 5, 4, 5, 4), _round("m", 1, 5, 2, 3, 2)]
    attempts = [
        _decision("m", 0, "success", 0.010, 0.2),
        {
            **_decision("m", 0, "failure", 0.030, 0.4),
            "attempt": 1,
            "failure_reason": "nothing_grasped",
        },
        _decision("m", 1, "no_grasp", 0.020, 0.3),
        _decision("m", 2, "success", 9.0, 9.0),  # round 2 never committed: ignored
    ]
    _write_jsonl(first / "rounds.jsonl", rounds)
    _write_jsonl(first / "attempts.jsonl", attempts)
    with open(first / "attempts.jsonl", "a") as f:
        f.write('{"method": "m", "torn')
    # A second run directory repeating round 1 (counted once) and adding round 2.
    _write_jsonl(second / "rounds.jsonl", [rounds[1], _round("m", 2, 4, 4, 4, 4)])
    _write_jsonl(second / "attempts.jsonl", [_decision("m", 2, "success", 0.0, 0.1)])

    (row,) = summarize(*load_runs([first]))
    # SR = (4 + 2) / (5 + 3); DR = (4 + 2) / (5 + 5).
    assert row["rounds"] == 2 and row["attempts"] == 8
    assert row["success_rate"] == 0.75 and row["declutter_rate"] == 0.6
    # Ratio-estimator CI over rounds: residuals 4 - 0.75 * 5 and 2 - 0.75 * 3 = +-0.25,
    # se = sqrt(0.125 / (2 * 1)) / 4 = 0.0625, CI95 = t(0.975, 1 degree of freedom) * se.
    assert row["success_rate_ci95"] == pytest.approx(T975_ONE_DOF * 0.0625, abs=1e-4)
    assert row["depth_rmse_m"] == pytest.approx(0.02)
    assert row["reconstruct_s"] == pytest.approx(1.5) and row["detect_s"] == pytest.approx(0.3)

    first_of_round, later = outcomes(load_runs([first])[1])
    assert (first_of_round["decisions"], first_of_round["count"]) == ("first", 2)
    assert first_of_round["success"] == 0.5 and first_of_round["no_grasp"] == 0.5
    assert (later["decisions"], later["count"]) == ("later", 1)
    assert later["nothing_grasped"] == 1.0 and later["success"] == 0.0

    (pooled,) = summarize(*load_runs([first, second]))
    assert pooled["rounds"] == 3 and pooled["attempts"] == 12
    assert pooled["success_rate"] == pytest.approx(10 / 12, abs=1e-4)
    assert pooled["declutter_rate"] == pytest.approx(10 / 14, abs=1e-4)
    assert ratio_ci95([1.0], [2.0]) is None
    circular = [
        {**pooled, "trajectory": f"circular-{d}", "depth_rmse_m": d / 1e5} for d in (90, 360)
    ]
    approach, view_ranges = paper_form_tables([pooled, *circular]).split("\n\n###")
    assert "each cell mixed" in approach
    # The pooled cell: 3 rounds, SR 10/12, DR 10/14, RMSE the mean of 10, 30, 20 and 0 mm.
    assert "| m | approach | 3 | 83.3 | 71.4 | 15.0 |" in approach
    assert "| m | circular-90 | 3 | 83.3 | 71.4 | 0.9 |" in view_ranges
    assert view_ranges.index("circular-90 |") < view_ranges.index("circular-360 |")
    plots = write_plots([pooled, *circular], tmp_path / "plots")
    assert [p.name for p in plots] == [
        "clutter_removal_sr_dr.png",
        "clutter_removal_rmse_view_range.png",
    ]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in plots)
    assert math.isclose(ratio_ci95([1.0, 1.0], [2.0, 2.0]), 0.0)


def test_paired_differences_match_a_hand_computation(tmp_path: Path):
    # rgbgrasp played seeds 0-2, the baseline 0-1: only the shared scenes count.
    rounds = [
        _round("rgbgrasp", 0, 5, 4, 5, 4),
        _round("rgbgrasp", 1, 5, 3, 3, 2),
        _round("rgbgrasp", 2, 5, 5, 5, 5),
        _round("rgbd-fused", 0, 5, 3, 5, 3),
        _round("rgbd-fused", 1, 5, 3, 4, 3),
    ]
    (row,) = paired_comparisons(rounds)
    assert (row["a_method"], row["b_method"], row["paired_rounds"]) == ("rgbgrasp", "rgbd-fused", 2)
    # SR 6/8 - 6/9; contributions (4 - 0.75 * 5) / 4 - (3 - 6/9 * 5) / 4.5 = 0.13657 and its
    # negative, so se = sqrt(2 * 0.13657^2 / 2) = 0.13657.
    assert row["success_rate_diff"] == pytest.approx(0.75 - 6 / 9, abs=1e-4)
    assert row["success_rate_diff_ci95"] == pytest.approx(T975_ONE_DOF * 0.136574, abs=1e-4)
    # DR 7/10 - 6/10; contributions (4 - 3.5) / 5 - (3 - 3) / 5 = 0.1 and -0.1.
    assert row["declutter_rate_diff"] == pytest.approx(0.1, abs=1e-4)
    assert row["declutter_rate_diff_ci95"] == pytest.approx(T975_ONE_DOF * 0.1, abs=1e-4)
    # The same scenes played equally well: no difference, no spread.
    assert paired_ratio_difference([(1, 2), (3, 4)], [(1, 2), (3, 4)]) == (0.0, 0.0)
    assert paired_ratio_difference([(1, 2)], [(0, 2)]) == (0.5, None)
    assert paired_ratio_difference([], []) == (None, None)
    with pytest.raises(ValueError, match="differ in number"):
        paired_ratio_difference([(1, 2)], [])

    # View ranges: every circular range of a method against its widest one.
    circular = [
        {**_round("instant-ngp", i, 5, 5 - i, 5, 5 - i), "trajectory": f"circular-{d}"}
        for d in (90, 180, 360)
        for i in range(2)
    ]
    rows = paired_comparisons(circular, reference="rgbgrasp")
    assert [(r["a_trajectory"], r["b_trajectory"]) for r in rows] == [
        ("circular-90", "circular-360"),
        ("circular-180", "circular-360"),
    ]
    assert all(r["success_rate_diff"] == 0.0 and r["paired_rounds"] == 2 for r in rows)
    summary = summarize(circular, [])
    (plot,) = [p for p in write_plots(summary, tmp_path, paired=rows) if "paired" in p.name]
    assert plot.name == "clutter_removal_paired.png" and plot.read_bytes()[:4] == b"\x89PNG"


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


def test_time_left_counts_the_rounds_in_flight():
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


def test_command_line_builds_the_config_and_guards_resume(capsys):
    config, args = parse_args(
        ["--methods", "gt-depth", "--image-size", "48", "64", "--rounds", "2"]
    )
    assert config.methods == ("gt-depth",) and config.image_size == (48, 64)
    assert config.rounds == 2 and config.scenes == BenchmarkConfig().scenes
    assert args.workers == 1
    with pytest.raises(SystemExit):
        parse_args(["--resume", "runs/x", "--rounds", "3"])
    assert "takes the run's own config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--help"])
    assert "Clutter-removal rounds per cell." in capsys.readouterr().out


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


def test_smoke_run_of_the_nerf_methods_with_warm_start(tmp_path: Path):
    config = dataclasses.replace(
        TINY,
        methods=("rgbgrasp", "rgbgrasp-no-rank", "instant-ngp"),
        nerf_steps=2,
        nerf_warm_start_steps=1,
    )
    assert run_benchmark(config, tmp_path) == 0
    rounds = read_jsonl(tmp_path / "rounds.jsonl")
    assert sorted(r["method"] for r in rounds) == sorted(config.methods)
    attempts = read_jsonl(tmp_path / "attempts.jsonl")
    assert {a["method"] for a in attempts} == set(config.methods)
    assert all(a["depth_rmse_m"] is not None and a["depth_rmse_m"] > 0 for a in attempts)
    assert json.loads((tmp_path / "config.json").read_text())["nerf_warm_start_steps"] == 1


def test_sigterm_stops_on_a_committed_round_with_a_summary_and_resumes(tmp_path: Path):
    import os
    import signal
    import subprocess
    import sys
    import time

    run_dir = tmp_path / "terminated"
    flags = ["--methods", *TINY.methods, "--scenes", "pile", "--materials", "mixed"]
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
