"""Rendering across processes: `AsyncVectorEnv` (fork) after the parent process has rendered.

Each scenario runs in its own interpreter with a timeout, since the failure it guards against is
a hang (workers forked after EGL was initialised block forever making their GL context).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

TIMEOUT_S = 120

COMMON = """
import gymnasium as gym
import numpy as np
import rgbgrasp_env  # first: it selects headless EGL

KW = dict(image_size=(24, 32), num_views=1, num_objects=1, robot="flying")
"""


def _run(script: str) -> subprocess.CompletedProcess:
    """Run `script` in a new session, killing the whole process group (workers too) if it
    outlives the timeout."""
    process = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(COMMON) + textwrap.dedent(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = process.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail(f"hung: no result within {TIMEOUT_S} s")
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)


def test_async_vector_env_after_the_parent_rendered():
    result = _run(
        """
        env = gym.make("RGBGrasp/Packed-v1", **KW)
        obs, _ = env.reset(seed=0)  # renders here: the parent now holds an EGL display
        envs = gym.make_vec(
            "RGBGrasp/Packed-v1", num_envs=2, vectorization_mode="async",
            vector_kwargs={"context": "fork"}, **KW,
        )
        vector_obs, _ = envs.reset(seed=[0, 1])
        assert np.array_equal(vector_obs["rgb"][0], obs["rgb"]), "a worker renders the same"
        envs.close()
        again, _ = env.reset(seed=0)  # the parent renders again, with a new context
        assert np.array_equal(again["rgb"], obs["rgb"])
        env.close()
        print("OK")
        """
    )
    assert result.returncode == 0 and "OK" in result.stdout, result.stderr[-3000:]


def test_a_foreign_renderer_open_at_the_fork_gives_an_error_not_a_hang():
    result = _run(
        """
        import mujoco
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        foreign = mujoco.Renderer(model, 16, 16)  # not the env's: it stays open at the fork
        envs = gym.make_vec(
            "RGBGrasp/Packed-v1", num_envs=2, vectorization_mode="async",
            vector_kwargs={"context": "fork"}, **KW,
        )
        try:
            envs.reset(seed=0)
        except Exception as error:
            print("ERROR", type(error).__name__, error)
        else:
            print("NO ERROR")
        envs.close(terminate=True)
        foreign.render()  # the parent's own renderer still works
        print("PARENT OK")
        """
    )
    assert "ERROR ForkedGLContextError" in result.stdout, (result.stdout, result.stderr[-3000:])
    assert "'spawn'" in result.stdout and "PARENT OK" in result.stdout
