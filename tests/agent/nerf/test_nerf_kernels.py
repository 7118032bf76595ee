"""The kernels' build directory: a build killed half-way must not make later loads wait forever."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from torch.utils import cpp_extension

from rgbgrasp_agent.nerf import kernels

pytestmark = pytest.mark.skipif(kernels.fcntl is None, reason="no flock on this platform")


def _holder(build_dir: Path, torch_lock: bool) -> subprocess.Popen:
    """A process that takes `build_dir`'s build lock the way a build does (and, as torch does
    while it builds, a ``lock`` file beside it), says so, then sleeps until it is killed."""
    script = textwrap.dedent(
        f"""
        import sys, time
        from pathlib import Path
        from rgbgrasp_agent.nerf import kernels
        build_dir = Path({str(build_dir)!r})
        with kernels.exclusive_build_dir(build_dir):
            if {torch_lock!r}:
                (build_dir / "lock").touch()
            print("held", flush=True)
            time.sleep(600)
        """
    )
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "held"
    return child


def test_a_lock_file_left_by_a_dead_build_is_removed(tmp_path):
    (tmp_path / "lock").touch()
    with pytest.warns(RuntimeWarning, match="did not finish"):
        with kernels.exclusive_build_dir(tmp_path):
            assert not (tmp_path / "lock").exists()


def test_a_live_build_is_waited_for_then_named_on_timeout(tmp_path):
    child = _holder(tmp_path, torch_lock=True)
    try:
        with pytest.raises(TimeoutError, match="build.flock"):
            with kernels.exclusive_build_dir(tmp_path, wait_s=0.5):
                pass
        assert (tmp_path / "lock").exists(), "a live build's lock file must be left alone"
    finally:
        child.kill()
        child.wait()


def test_a_load_after_a_killed_build_does_not_hang(tmp_path, monkeypatch):
    """The defect as it happened: a builder killed while torch's ``lock`` file exists; the next
    load must go through (here torch's loader is replaced by one that would wait on that file)."""
    source = tmp_path / "tiny.cpp"
    source.write_text("// a kernel source\n")
    monkeypatch.setenv("RGBGRASP_EXTENSION_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("RGBGRASP_NO_CPP", raising=False)
    build_dir = kernels.cache_dir(source)
    child = _holder(build_dir, torch_lock=True)
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert (build_dir / "lock").exists()

    loaded = object()

    def load(name, sources, build_directory, **_):
        assert not (Path(build_directory) / "lock").exists(), "torch would wait on it forever"
        return loaded

    monkeypatch.setattr(cpp_extension, "load", load)
    with pytest.warns(RuntimeWarning, match="did not finish"):
        assert kernels.build_kernel(source, "tiny kernel", "nothing") is loaded


def test_a_stuck_build_falls_back_with_a_warning(tmp_path, monkeypatch):
    source = tmp_path / "tiny.cpp"
    source.write_text("// a kernel source\n")
    monkeypatch.setenv("RGBGRASP_EXTENSION_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("RGBGRASP_NO_CPP", raising=False)
    monkeypatch.setattr(kernels, "BUILD_WAIT_S", 0.5)
    monkeypatch.setattr(cpp_extension, "load", lambda **_: pytest.fail("loaded while locked"))
    child = _holder(kernels.cache_dir(source), torch_lock=False)
    try:
        with pytest.warns(RuntimeWarning, match="TimeoutError.*falling back to nothing"):
            assert kernels.build_kernel(source, "tiny kernel", "nothing") is None
    finally:
        child.kill()
        child.wait()
