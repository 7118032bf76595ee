"""The README's examples run as written: its Python blocks, and its benchmark commands on tiny
settings (appended flags win over the README's), with the user module it shows."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
TINY = ["--rounds", "1", "--scenes", "pile", "--materials", "mixed", "--num-objects", "2"]
TINY += ["--num-views", "3", "--image-size", "48", "64", "--robot", "flying"]


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README, flags=re.S)


def commands(module: str) -> list[list[str]]:
    """The README's indented `python -m <module>` commands (continued lines joined)."""
    text = README.replace("\\\n", " ")
    found = re.findall(rf"^    python -m {re.escape(module)} (.*)$", text, flags=re.M)
    return [shlex.split(args) for args in found]


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(cwd), str(ROOT)])}
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=900
    )


@pytest.mark.parametrize("index", range(2))
def test_the_python_blocks_run(index: int, tmp_path: Path):
    script = [b for b in python_blocks() if not b.startswith("# my_policies.py")][index]
    (tmp_path / "block.py").write_text(script)
    done = _run(["block.py"], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]


def test_the_users_policy_and_trajectory_commands_run(tmp_path: Path):
    module = next(b for b in python_blocks() if b.startswith("# my_policies.py"))
    (tmp_path / "my_policies.py").write_text(module)
    from rgbgrasp_env.trajectories import TrajectoryConfig, circular_trajectory
    from rgbgrasp_task.workspace import Workspace

    poses = circular_trajectory(Workspace(), 90.0, 3, TrajectoryConfig()).T_world_cam
    np.save(tmp_path / "my_views.npy", poses)
    runs = [c for c in commands("benchmarks.clutter_removal") if "vgn" not in c]
    assert len(runs) == 2
    for i, args in enumerate(runs):
        out = ["--out", str(tmp_path / f"run{i}")]
        done = _run(["-m", "benchmarks.clutter_removal", *args, *TINY, *out], tmp_path)
        assert done.returncode == 0, done.stderr[-3000:]
        assert (tmp_path / f"run{i}" / "summary.md").is_file()


def test_the_vgn_command_parses_and_names_its_variant():
    from benchmarks.clutter_removal import parse_args

    (args,) = [c for c in commands("benchmarks.clutter_removal") if "vgn" in c]
    config, _ = parse_args(args)
    assert config.policy_names == ("gt-depth+vgn", "rgbd-fused+vgn")
    assert all(
        p.options["detector_options"] == {"checkpoint": "vgn_conv.pth"} for p in config.policies
    )


def test_every_module_the_readme_names_has_a_command_line():
    modules = set(re.findall(r"python -m ((?:benchmarks|rgbgrasp_agent)[\w.]*)", README))
    assert {
        "benchmarks.clutter_removal",
        "benchmarks.demo_round",
        "rgbgrasp_agent.from_images",
    } <= modules
    for module in sorted(modules):
        done = _run(["-m", module, "--help"], ROOT)
        assert done.returncode == 0, (module, done.stderr[-2000:])
