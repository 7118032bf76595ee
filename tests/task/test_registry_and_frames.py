"""The one registry type, option parsing and nested overrides, the workspace, and the frames."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from rgbgrasp_task.frames import (
    backproject,
    cv_from_gl,
    gl_from_cv,
    look_at,
    project,
    strided_intrinsics,
)
from rgbgrasp_task.options import parse_option, replace_nested
from rgbgrasp_task.registry import Registry, resolve_entry_point
from rgbgrasp_task.workspace import Workspace


def test_registry_names_lazy_entries_and_errors():
    registry = Registry("widget", {"lazy": "fractions:Fraction"})
    registry.register("half", lambda: 0.5)
    assert registry.names() == ["half", "lazy"] and "half" in registry
    assert registry.make("lazy", numerator=1, denominator=3) == resolve_entry_point(
        "fractions:Fraction"
    )(1, 3)
    assert registry.make("fractions:Fraction", numerator=2) == 2  # an unregistered entry point
    with pytest.raises(ValueError, match="already registered"):
        registry.register("half", lambda: 1.0)
    with pytest.raises(KeyError, match="half, lazy"):
        registry.get("missing")
    with pytest.raises(TypeError, match="callable"):
        registry.register("bad", 42)
    with pytest.raises(ValueError, match="has no 'Nope'"):
        resolve_entry_point("fractions:Nope")
    with pytest.raises(ValueError, match="cannot import"):
        resolve_entry_point("no_such_module_here:thing")
    records = Registry("record", {"a": 42}, factories=False)
    assert records.get("a") == 42


def test_an_entry_point_is_found_in_the_working_directory_as_python_m_finds_it(tmp_path):
    """A console script's sys.path lacks the working directory; a user's `my_mod:make` there
    still resolves, in a fresh interpreter started with the script's path (no "" entry)."""
    (tmp_path / "rgbgrasp_user_module_here.py").write_text("def make():\n    return 42\n")
    code = (
        "import sys; sys.path = [p for p in sys.path if p not in ('', '.')]; "
        "from rgbgrasp_task.registry import resolve_entry_point; "
        "print(resolve_entry_point('rgbgrasp_user_module_here:make')())"
    )
    done = subprocess.run(
        [sys.executable, "-P", "-c", code], cwd=tmp_path, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "42"
    with pytest.raises(ValueError, match="cannot import"):
        resolve_entry_point("rgbgrasp_user_module_here:make")  # not in this test's directory


@dataclasses.dataclass(frozen=True)
class _Inner:
    steps: int = 1
    sizes: tuple[int, ...] = (1,)


@dataclasses.dataclass(frozen=True)
class _Outer:
    name: str = "x"
    inner: _Inner = _Inner()


def test_options_and_nested_overrides():
    assert parse_option("top_k=16") == ("top_k", 16)
    assert parse_option("config=rgbgrasp") == ("config", "rgbgrasp")
    assert parse_option("sizes=[1, 2]") == ("sizes", [1, 2])
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_option("nokey")
    out = replace_nested(_Outer(), {"inner.steps": 5, "inner.sizes": [2, 3], "name": "y"})
    assert out == _Outer("y", _Inner(5, (2, 3)))
    with pytest.raises(ValueError, match="no field 'stepz'"):
        replace_nested(_Outer(), {"inner.stepz": 1})


def test_workspace_accepts_pairs_and_objects_and_refuses_bad_boxes():
    ws = Workspace()
    np.testing.assert_allclose(ws.upper, [0.6, 0.15, 0.3])
    assert Workspace.coerce((ws.lower, ws.upper)) == ws
    box = Workspace.from_corners([0, 0, 0], [0.2, 0.3, 0.1])
    np.testing.assert_allclose(box.edges, [0.2, 0.3, 0.1])
    with pytest.raises(ValueError, match="upper > lower"):
        Workspace.from_corners([0, 0, 0], [0.2, -0.3, 0.1])
    with pytest.raises(TypeError, match="workspace must be"):
        Workspace.coerce(0.3)


def test_a_known_point_projects_to_its_pixel_and_back():
    K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
    T = look_at([0.45, -0.3, 0.4], [0.45, 0.0, 0.05])
    point = np.array([[0.47, 0.02, 0.03]])
    u, v, z = project(point, T, K)[0]
    depth = np.zeros((120, 160))
    depth[int(round(v)), int(round(u))] = z
    back = backproject(depth, T, K)
    assert np.linalg.norm(back[0] - point[0]) < 0.003  # within the pixel's rounding
    strided = strided_intrinsics(K, 2)
    depth2 = depth[::2, ::2]
    assert strided[0, 0] == 100.0 and strided[0, 2] == 79.5 / 2 and depth2.shape == (60, 80)


def test_gl_cv_flip_is_its_own_inverse_and_look_at_refuses_parallel_up():
    T = look_at([0.3, 0.1, 0.5], [0.45, 0.0, 0.0])
    np.testing.assert_allclose(cv_from_gl(gl_from_cv(T)), T)
    assert np.allclose(gl_from_cv(T)[:3, 2], -T[:3, 2])  # OpenGL looks down -z
    with pytest.raises(ValueError, match="parallel"):
        look_at([0.45, 0.0, 0.5], [0.45, 0.0, 0.0])
    look_at([0.45, 0.0, 0.5], [0.45, 0.0, 0.0], up=(1.0, 0.0, 0.0))


def test_the_task_module_needs_neither_mujoco_nor_torch():
    code = (
        "import sys, rgbgrasp_task.grasp, rgbgrasp_task.frames, rgbgrasp_task.point_cloud, "
        "rgbgrasp_task.depth_metrics, rgbgrasp_task.policy, rgbgrasp_task.registry, "
        "rgbgrasp_task.hand, rgbgrasp_task.workspace, rgbgrasp_task.options, "
        "rgbgrasp_task.rotations; "
        "print(sorted(m for m in ('mujoco', 'torch', 'gymnasium') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_listing_the_agent_registries_imports_no_torch():
    code = (
        "import sys; from rgbgrasp_agent.reconstruction import available_reconstructors; "
        "from rgbgrasp_agent.grasping import available_detectors; "
        "from rgbgrasp_agent.policy import METHODS; "
        "available_reconstructors(); available_detectors(); METHODS.names(); "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
