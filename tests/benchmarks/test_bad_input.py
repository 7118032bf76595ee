"""A hostile tester's input to the commands: each bad value is refused before anything runs or
is written, in one line that names it (not a traceback per round, not "0 rounds done")."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from benchmarks import clutter_removal, compare_runs, decision_benchmark

RUNS = Path(__file__).parents[2] / "benchmarks/results/runs"
REFACTOR_CHECK = RUNS / "refactor_check/reference_6a9c688"

CLUTTER_REMOVAL_BAD = [
    (["--scenes", "nosuch"], "unknown scene 'nosuch'"),
    (["--rounds", "-1"], "rounds must be a whole number >= 1, got -1"),
    (["--max-rounds", "-1"], "max_rounds must be a whole number >= 0, got -1"),
    (["--workers", "-1"], "workers must be a whole number >= 0, got -1"),
    (["--materials", "diffuse", "glass"], "unknown materials 'glass'"),
    (["--robot", "nosuch"], "unknown robot 'nosuch'"),
    (["--object-set", "/missing"], "mesh folder /missing does not exist"),
    (["--num-objects", "0"], "num_objects must be at least 1, got 0"),
    (["--num-views", "0"], "num_views must be at least 1, got 0"),
    (["--image-size", "0", "0"], "image size must be positive, got width=0, height=0"),
    (["--rmse-stride", "0"], "rmse_stride must be a whole number >= 1, got 0"),
    (["--seed", "-1"], "seed must be a whole number >= 0, got -1"),
]


def _refusal(main, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    message = stop.value.code
    assert isinstance(message, str), f"exit {message!r} without a message"
    assert "\n" not in message, message
    return message


@pytest.mark.parametrize(
    ("flags", "named"), CLUTTER_REMOVAL_BAD, ids=[" ".join(f) for f, _ in CLUTTER_REMOVAL_BAD]
)
def test_clutter_removal_refuses_a_bad_value_in_one_line_before_the_first_round(
    tmp_path, flags, named
):
    run_dir = tmp_path / "run"
    argv = ["--methods", "gt-depth", "--out", str(run_dir), *flags]
    message = _refusal(clutter_removal.main, argv)
    assert message.startswith("rgbgrasp-benchmark: error: ")
    assert named in message
    assert not run_dir.exists()  # no config.json a --resume would fail on again


def test_a_resume_of_a_run_directory_with_a_bad_config_is_refused_in_one_line(tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(REFACTOR_CHECK, run_dir, ignore=shutil.ignore_patterns("*.png", "summary*"))
    stored = json.loads((run_dir / "config.json").read_text())
    (run_dir / "config.json").write_text(json.dumps({**stored, "object_set": "/missing"}))
    before = sorted(p.name for p in run_dir.iterdir())
    message = _refusal(clutter_removal.main, ["--resume", str(run_dir)])
    assert "mesh folder /missing does not exist" in message
    assert sorted(p.name for p in run_dir.iterdir()) == before  # no session was opened


DECISION_BAD = [
    (["--num-views", "0"], "num_views must be at least 1, got 0"),
    (["--image-size", "0", "0"], "image size must be positive, got width=0, height=0"),
    (["--robot", "nosuch"], "unknown robot 'nosuch'"),
    (["--rmse-stride", "0"], "rmse_stride must be a whole number >= 1, got 0"),
    (["--workers", "-1"], "workers must be a whole number >= 0, got -1"),
    (["--max-decisions", "-1"], "max_decisions must be a whole number >= 0, got -1"),
    (["--threads", "0"], "threads must be a whole number >= 1, got 0"),
]


@pytest.mark.parametrize(
    ("flags", "named"), DECISION_BAD, ids=[" ".join(f) for f, _ in DECISION_BAD]
)
def test_the_decision_benchmark_refuses_bad_observation_and_running_options(tmp_path, flags, named):
    out = tmp_path / "run"
    argv = ["run", "--methods", "gt-depth", "--out", str(out), "--results", str(tmp_path), *flags]
    message = _refusal(decision_benchmark.main, argv)
    assert message.startswith("rgbgrasp-decisions run: error: ")
    assert named in message
    assert not out.exists()


def _copy(to: Path) -> Path:
    shutil.copytree(REFACTOR_CHECK, to, ignore=shutil.ignore_patterns("*.png", "summary*"))
    return to


def test_compare_runs_says_when_the_rerun_lacks_rounds_and_exits_non_zero(tmp_path, capsys):
    short = _copy(tmp_path / "short")
    lines = (short / "rounds.jsonl").read_text().splitlines()
    (short / "rounds.jsonl").write_text("\n".join(lines[:-2]) + "\n")
    with pytest.raises(SystemExit) as stop:
        compare_runs.main([str(REFACTOR_CHECK), str(short)])
    assert stop.value.code == 1
    assert "the rerun lacks 2 committed rounds of the reference" in capsys.readouterr().out


def test_compare_runs_says_when_the_configs_differ_and_exits_non_zero(tmp_path, capsys):
    other = _copy(tmp_path / "other")
    stored = json.loads((other / "config.json").read_text())
    (other / "config.json").write_text(json.dumps({**stored, "rounds": 3}))
    with pytest.raises(SystemExit) as stop:
        compare_runs.main([str(REFACTOR_CHECK), str(other)])
    assert stop.value.code == 1
    assert "another config: rounds 2 -> 3" in capsys.readouterr().out


def test_compare_runs_of_an_identical_rerun_exits_zero(tmp_path, capsys):
    compare_runs.main([str(REFACTOR_CHECK), str(_copy(tmp_path / "same"))])
    out = capsys.readouterr().out
    assert "lacks" not in out and "another config" not in out


def test_compare_runs_refuses_a_directory_that_is_not_a_run_in_one_line(tmp_path):
    (tmp_path / "rounds.jsonl").write_text("")
    message = _refusal(compare_runs.main, [str(REFACTOR_CHECK), str(tmp_path)])
    assert "no config.json" in message
