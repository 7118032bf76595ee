"""The user commands as an installed package runs them: pyproject's `[project.scripts]` entry
points load `main` functions of this tree, each command's `--help` works from a directory that
is not the repository (data resolved through the package, not the working directory) and fits a
screen, and the decision benchmark refuses the flags that chose its modes before subcommands."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

from benchmarks import decision_benchmark
from benchmarks.decision.run_dir import STATES_FILE

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = {
    "rgbgrasp-benchmark": "benchmarks.clutter_removal:main",
    "rgbgrasp-report": "benchmarks.clutter_removal_report:main",
    "rgbgrasp-compare": "benchmarks.compare_runs:main",
    "rgbgrasp-demo": "benchmarks.demo_round:main",
    "rgbgrasp-diagnose": "benchmarks.clutter_removal_failures:main",
    "rgbgrasp-decisions": "benchmarks.decision_benchmark:main",
}
SCREEN_LINES, SCREEN_COLUMNS = 50, 100
"""About a screen: 45 lines give or take a few (a help that grows past 50 is no longer one)."""


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _in_tmp(tmp_path: Path, code: str) -> subprocess.CompletedProcess:
    """`python -c code` in `tmp_path`, with this tree (not the venv's editable install) first."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": str(SCREEN_COLUMNS)}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )


def test_pyproject_names_the_six_commands_and_ships_the_package_and_its_pool():
    project = _pyproject()
    assert project["project"]["scripts"] == SCRIPTS
    setuptools = project["tool"]["setuptools"]
    assert "benchmarks*" in setuptools["packages"]["find"]["include"]
    assert STATES_FILE.name in setuptools["package-data"]["benchmarks"]
    assert STATES_FILE.parent == ROOT / "benchmarks" and STATES_FILE.is_file()
    for value in SCRIPTS.values():
        module, attr = value.split(":")
        loaded = importlib.import_module(module)
        assert Path(loaded.__file__).resolve().is_relative_to(ROOT)  # this tree's module
        assert callable(getattr(loaded, attr))


@pytest.mark.parametrize(
    "name, argv",
    [(name, ["--help"]) for name in SCRIPTS]
    + [("rgbgrasp-decisions", [sub, "--help"]) for sub in decision_benchmark.SUBCOMMANDS],
)
def test_each_commands_help_works_from_another_directory_and_fits_a_screen(tmp_path, name, argv):
    """Loaded as the console-script wrapper loads it (its entry point), run in an empty folder."""
    code = (
        "import sys; from importlib.metadata import EntryPoint; "
        f"sys.argv = [{name!r}, *{argv!r}]; "
        f"EntryPoint({name!r}, {SCRIPTS[name]!r}, 'console_scripts').load()()"
    )
    done = _in_tmp(tmp_path, code)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith(f"usage: {name}")
    assert len(lines) <= SCREEN_LINES, f"{name} {argv}: {len(lines)} lines"
    assert max(map(len, lines)) <= SCREEN_COLUMNS
    assert list(tmp_path.iterdir()) == []  # --help wrote nothing where it ran


def test_the_decision_pool_is_found_from_another_directory(tmp_path):
    done = _in_tmp(
        tmp_path,
        "from benchmarks.decision.run_dir import STATES_FILE; "
        "from rgbgrasp_env.protocol.decision_states import read_states; "
        "print(len(read_states(STATES_FILE)))",
    )
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) > 0


@pytest.mark.parametrize(
    "argv, subcommand",
    [
        (["--report-only"], "report"),
        (["--states", "s.jsonl", "--verify", "gt-depth"], "verify"),
        (["--build-states", "--from-runs", "x"], "build-states"),
        (["--methods", "gt-depth"], "run"),
    ],
)
def test_a_decision_mode_chosen_by_a_flag_is_refused_naming_the_subcommand(argv, subcommand):
    with pytest.raises(SystemExit) as refused:
        decision_benchmark.main(argv)
    message = str(refused.value.code)
    assert f"rgbgrasp-decisions {subcommand} " in message and "\n" not in message


def test_the_refusal_is_one_line_and_a_failing_exit(tmp_path):
    done = _in_tmp(
        tmp_path,
        "import sys; from importlib.metadata import EntryPoint; "
        "sys.argv = ['rgbgrasp-decisions', '--report-only']; "
        f"EntryPoint('rgbgrasp-decisions', {SCRIPTS['rgbgrasp-decisions']!r}, 'x').load()()",
    )
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.strip().splitlines() == [
        "rgbgrasp-decisions: --report-only is now a subcommand: use `rgbgrasp-decisions report ...`"
    ]
