"""Rendering faults are Python errors that say what to do, never a dead interpreter.

The headless cases run in a subprocess with no display: GLFW's failure ends a process (exit 1,
"ERROR: could not initialize GLFW"), which shows here as a non-zero exit code.
"""

import ctypes.util
import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.errors import DualArmError, RenderError

HEADLESS_ONLY = pytest.mark.skipif(
    sys.platform in ("darwin", "win32"), reason="a display-less X11/Wayland session is a Linux case"
)


def _run_headless(code: str, mujoco_gl: str | None = "egl") -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    if mujoco_gl is not None:
        env["MUJOCO_GL"] = mujoco_gl
    prelude = (
        "import gymnasium as gym, numpy as np, dualarm_gym\nfrom dualarm_gym.errors import RenderError\n"
    )
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


@HEADLESS_ONLY
@pytest.mark.parametrize("mujoco_gl", ["egl", None])
def test_human_rendering_without_a_display_is_a_render_error(mujoco_gl):
    result = _run_headless(
        """
        try:
            env = gym.make("DualArmTable-v0", render_mode="human", episode_seconds=0.2)
            env.reset(seed=0)
            env.step(np.zeros(6, np.float32))
        except RenderError as exc:
            print("RenderError:", exc)
        """,
        mujoco_gl,
    )
    assert result.returncode == 0, result.stderr
    assert "could not initialize GLFW" not in result.stderr
    assert "RenderError:" in result.stdout
    assert "DISPLAY" in result.stdout and 'render_mode="rgb_array"' in result.stdout
    assert "MUJOCO_GL=egl" in result.stdout


@HEADLESS_ONLY
def test_gymnasium_checker_with_its_default_render_check_does_not_end_the_process():
    result = _run_headless(
        """
        from gymnasium.utils.env_checker import check_env
        env = gym.make("DualArmTable-v0", episode_seconds=0.2)
        try:
            check_env(env.unwrapped)
            print("passed")
        except RenderError as exc:
            print("RenderError:", exc)
        """
    )
    assert result.returncode == 0, result.stderr
    assert "passed" in result.stdout or "skip_render_check=True" in result.stdout


# a child's script: one render of a small rgb_array env, printing "rendered" or the RenderError
_RENDER_ONCE = """
        env = gym.make("DualArmTable-v0", render_mode="rgb_array", width=64, height=48{backend})
        env.reset(seed=0)
        try:
            env.render()
            print("rendered")
        except RenderError as exc:
            print("RenderError:", exc)
        """


@HEADLESS_ONLY
def test_offscreen_rendering_without_a_gl_backend_is_a_render_error():
    # MUJOCO_GL unset and no display: MuJoCo picks GLFW, which has nothing to open
    result = _run_headless(_RENDER_ONCE.format(backend=""), None)
    assert result.returncode == 0, result.stderr
    assert "rendered" in result.stdout or "MUJOCO_GL=egl" in result.stdout


def test_render_error_is_a_package_error():
    assert issubclass(RenderError, DualArmError)


def test_images_larger_than_the_models_framebuffer_render():
    env = gym.make("DualArmTable-v0", render_mode="rgb_array", width=800, height=500)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (500, 800, 3) and image.max() > 0
    env.close()


def test_close_twice_and_render_after_close():
    env = gym.make("DualArmTable-v0", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    assert env.render().shape == (48, 64, 3)
    env.close()
    env.close()  # idempotent
    with pytest.raises(DualArmError, match="closed"):
        env.render()


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None, reason="libOSMesa is installed here")
@pytest.mark.skipif(sys.platform in ("darwin", "win32"), reason="MUJOCO_GL=osmesa is a Linux setting")
def test_offscreen_rendering_with_osmesa_but_no_libosmesa_is_a_render_error():
    result = _run_headless(_RENDER_ONCE.format(backend=', backend="numpy"'), "osmesa")
    assert result.returncode == 0, result.stderr
    assert "RenderError:" in result.stdout and "MUJOCO_GL=osmesa" in result.stdout
    assert "'egl', 'glfw', 'osmesa'" in result.stdout
