"""The README holds up as written: every fenced Python block compiles and the runnable ones run;
its two set-up commands are the ones `.ci/run` runs; every command it names exists (a console
script of pyproject.toml, or a module with a command line), its benchmark commands parse, and
those with the user's module or poses run on tiny settings (appended flags win over the
README's); its results tables copy their numbers from the files they link.

The test needs no installed scripts: a console script's `--help` is its entry point's `main`
run in this process, and its commands run as `python -m <module>` of that entry point (the same
`main`).
"""

from __future__ import annotations

import importlib
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.test_docs import python_blocks, run_block, runnable

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
BLOCKS = python_blocks(README)
TINY = ["--rounds", "1", "--scenes", "pile", "--materials", "mixed", "--num-objects", "2"]
TINY += ["--num-views", "3", "--image-size", "48", "64", "--robot", "flying"]
USER_SCRIPTS = {
    "rgbgrasp-benchmark",
    "rgbgrasp-report",
    "rgbgrasp-compare",
    "rgbgrasp-demo",
    "rgbgrasp-diagnose",
    "rgbgrasp-decisions",
}


def console_scripts() -> dict[str, str]:
    """pyproject.toml's [project.scripts]: script name -> "module:attr"."""
    text = (ROOT / "pyproject.toml").read_text()
    section = re.search(r"^\[project\.scripts\]\n(.*?)(?=^\[|\Z)", text, flags=re.S | re.M)
    assert section, "pyproject.toml has no [project.scripts]"
    return dict(re.findall(r'^([\w-]+)\s*=\s*"([\w.]+:\w+)"', section.group(1), flags=re.M))


COMMAND_START = re.compile(r"^(?:[A-Z_]+=\S* )*(?:rgbgrasp-[a-z]+|python3? |apt-get )")


def shell_commands() -> list[list[str]]:
    """The README's indented shell command lines (continued lines joined), split into words."""
    text = README.replace("\\\n", " ")
    lines = re.findall(r"^    (\S.*)$", text, flags=re.M)
    return [shlex.split(line) for line in lines if COMMAND_START.match(line)]


def benchmark_commands() -> list[tuple[dict[str, str], list[str]]]:
    """(environment, arguments) of each indented `rgbgrasp-benchmark` line that starts with it
    (after `VAR=value` words), the set-up command's excluded."""
    found = []
    for words in shell_commands():
        env = {}
        while words and re.match(r"^[A-Z_]+=", words[0]):
            key, value = words.pop(0).split("=", 1)
            env[key] = value
        if words and words[0] == "rgbgrasp-benchmark":
            found.append((env, words[1:]))
    return found


def setup_commands() -> list[str]:
    """The README's set-up lines (each a whole `apt-get ... && ...` chain)."""
    return re.findall(r"^    (apt-get update .*)$", README, flags=re.M)


def python_m(script: str) -> list[str]:
    """The `python -m` words that run a console script's entry point."""
    module, attr = console_scripts()[script].split(":")
    assert attr == "main", (script, attr)
    return ["-m", module]


def _run(args: list[str], cwd: Path, env: dict[str, str] | None = None):
    paths = [str(cwd), str(ROOT)]
    full = {**os.environ, **(env or {}), "PYTHONPATH": os.pathsep.join(paths)}
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=full, capture_output=True, text=True, timeout=900
    )


def test_every_python_block_compiles():
    assert len(BLOCKS) >= 3
    for i, (info, body) in enumerate(BLOCKS):
        runnable(info)
        compile(body, f"README.md[{i}]", "exec")


@pytest.mark.parametrize(
    "index", [i for i, (info, _) in enumerate(BLOCKS) if runnable(info)], ids=lambda i: f"[{i}]"
)
def test_the_python_blocks_run(index: int, tmp_path: Path):
    done = run_block(BLOCKS[index][1], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]


def test_the_two_setup_commands_are_kept_true():
    main_job, tests = setup_commands()
    ci = (ROOT / ".ci" / "run").read_text()
    packages = re.search(r"apt-get install -y -qq --no-install-recommends ([^>\n]+?) >", ci)
    assert packages, "no apt-get install line in .ci/run"
    for line in (main_job, tests):
        assert f"--no-install-recommends {packages.group(1)} && " in line, line
    # The test command is what .ci/run runs, from the venv on.
    ci_line = re.search(r"^(python3 -m venv .*)$", ci, flags=re.M).group(1)
    assert tests.endswith("&& " + ci_line), (tests, ci_line)
    # The main job installs as the tests do, without the test extra, and runs the benchmark.
    install, _, run = main_job.rpartition(" && rgbgrasp-benchmark ")
    assert install.endswith("pip install -c constraints.txt torch==2.13.0 -e ."), install
    assert run == "--materials mixed --rounds 2 --workers 2 --out runs/main"
    from benchmarks.clutter_removal import parse_args

    config, _ = parse_args(shlex.split(run))
    assert config.materials == ("mixed",) and config.rounds == 2


def help_of(entry_point: str, capsys) -> str:
    """What the command line `module:attr` prints for `--help`, run in this process (it must
    exit 0)."""
    module, attr = entry_point.split(":")
    main = getattr(importlib.import_module(module), attr)
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code in (0, None), (entry_point, capsys.readouterr().err[-2000:])
    return capsys.readouterr().out


def test_the_user_commands_are_console_scripts(capsys):
    scripts = console_scripts()
    assert USER_SCRIPTS <= set(scripts), sorted(USER_SCRIPTS - set(scripts))
    named = set(re.findall(r"\brgbgrasp-[a-z]+\b", README)) & {s for s in scripts}
    assert USER_SCRIPTS <= named, sorted(USER_SCRIPTS - named)
    for script in sorted(USER_SCRIPTS):
        assert "usage:" in help_of(scripts[script], capsys), script


@pytest.fixture
def user_files(tmp_path: Path) -> Path:
    """A folder with the README's user module (`my_policies.py`) and poses (`my_views.npy`)."""
    (module,) = [b for _, b in BLOCKS if b.startswith("# my_policies.py")]
    (tmp_path / "my_policies.py").write_text(module)
    from rgbgrasp_env.trajectories import TrajectoryConfig, circular_trajectory
    from rgbgrasp_task.workspace import Workspace

    poses = circular_trajectory(Workspace(), 90.0, 3, TrajectoryConfig()).T_world_cam
    np.save(tmp_path / "my_views.npy", poses)
    return tmp_path


def test_every_benchmark_command_parses(user_files: Path, monkeypatch: pytest.MonkeyPatch):
    from benchmarks.clutter_removal import parse_args

    monkeypatch.chdir(user_files)
    monkeypatch.syspath_prepend(str(user_files))
    commands = benchmark_commands()
    assert len(commands) >= 4
    for _, args in commands:
        parse_args(args)


def test_the_users_policy_and_trajectory_commands_run(user_files: Path):
    runs = [
        (env, args)
        for env, args in benchmark_commands()
        if any(a.startswith("my_policies:") or a == "my_views.npy" for a in args)
    ]
    assert len(runs) == 2
    for i, (env, args) in enumerate(runs):
        out = ["--out", str(user_files / f"run{i}")]
        done = _run([*python_m("rgbgrasp-benchmark"), *args, *TINY, *out], user_files, env)
        assert done.returncode == 0, done.stderr[-3000:]
        assert (user_files / f"run{i}" / "summary.md").is_file()


def test_the_vgn_command_parses_and_names_its_variant():
    from benchmarks.clutter_removal import parse_args

    (args,) = [args for _, args in benchmark_commands() if "vgn" in args]
    config, _ = parse_args(args)
    assert config.policy_names == ("gt-depth+vgn", "rgbd-fused+vgn")
    assert all(
        p.options["detector_options"] == {"checkpoint": "vgn_conv.pth"} for p in config.policies
    )


def test_every_module_the_readme_names_has_a_command_line(monkeypatch: pytest.MonkeyPatch, capsys):
    modules = set(re.findall(r"python -m ((?:benchmarks|rgbgrasp_agent)[\w.]*)", README))
    assert "rgbgrasp_agent.from_images" in modules
    for module in sorted(modules - {"benchmarks."}):
        assert "usage:" in help_of(f"{module}:main", capsys), module


def results_section() -> str:
    return README.split("\n## Results\n", 1)[1].split("\n## ", 1)[0]


def test_the_results_copy_the_files_they_link():
    section = results_section()
    linked = re.findall(r"\]\((benchmarks/results/[\w.]+\.md)\)", section)
    linked = [p for p in linked if not p.endswith(("/README.md", "/findings.md"))]
    assert len(linked) >= 4
    sources = "\n".join((ROOT / path).read_text() for path in linked)
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    numbers = {n for row in rows for n in re.findall(r"(?<![\w.])\d+\.\d+(?![\w.])", row)}
    assert len(numbers) >= 40
    missing = sorted(
        n for n in numbers if not re.search(rf"(?<![\d.]){re.escape(n)}(?!\d)", sources)
    )
    assert not missing, missing
