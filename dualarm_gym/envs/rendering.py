"""Rendering of a :class:`~dualarm_gym.envs.DualArmEnv`: its camera, the offscreen renderer, and
why a window cannot open (checked before GLFW, which ends the process where it finds no display)."""

from __future__ import annotations

import os
import sys

import mujoco

from dualarm_gym.errors import RenderError


def make_camera() -> mujoco.MjvCamera:
    """The env's camera: both arms and the work surface, from the front."""
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.0, 0.45, 0.95)
    camera.distance = 2.4
    camera.azimuth = -90.0
    camera.elevation = -25.0
    return camera


_OFFSCREEN_ADVICE = (
    'render offscreen with render_mode="rgb_array" and MUJOCO_GL=egl (MUJOCO_GL=osmesa where there is no GPU)'
)


def human_render_problem() -> str | None:
    """Why ``render_mode="human"`` cannot open MuJoCo's viewer in this process, or ``None``.

    Checked before any call into GLFW, which exits the interpreter where it finds no display.
    """
    gl = os.environ.get("MUJOCO_GL", "").lower()
    if sys.platform not in ("darwin", "win32") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        why = (
            'render_mode="human" needs a display, and this process has none '
            "(DISPLAY and WAYLAND_DISPLAY are unset)"
        )
        fix = "run it in a desktop session (or under xvfb-run, or ssh -X)"
    elif gl in ("egl", "osmesa"):
        why = f'render_mode="human" opens a window through GLFW, but MUJOCO_GL={gl} selects headless OpenGL'
        fix = "unset MUJOCO_GL (or set MUJOCO_GL=glfw)"
    else:
        return None
    return (
        f"{why}. To watch, {fix}; to record, {_OFFSCREEN_ADVICE}. Gymnasium's check_env tries "
        "every render mode: pass it skip_render_check=True on a headless machine."
    )


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen renderer of ``width`` x ``height`` [px]; the model's framebuffer grows to fit."""
    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    try:
        return mujoco.Renderer(model, height, width)
    except _gl_errors() as exc:
        gl = os.environ.get("MUJOCO_GL") or "unset: MuJoCo's default, GLFW, which needs a display"
        raise RenderError(
            f"cannot create an OpenGL context for offscreen rendering (MUJOCO_GL={gl}): "
            f"{type(exc).__name__}: {str(exc).rstrip('.')}. Set MUJOCO_GL=egl (a GPU with EGL drivers), "
            "MUJOCO_GL=osmesa (software, needs libOSMesa) or MUJOCO_GL=glfw (needs a display) "
            f"before importing mujoco; valid choices: {list(GL_BACKENDS)}."
        ) from exc


GL_BACKENDS = ("egl", "glfw", "osmesa")  # MuJoCo's choices for MUJOCO_GL


def _gl_errors() -> tuple[type[BaseException], ...]:
    """What creating MuJoCo's OpenGL context raises where the backend cannot work: MuJoCo's and
    Python's errors, and PyOpenGL's (EGL and OSMesa are reached through PyOpenGL, which raises
    its own ``NullFunctionError`` where their library is missing)."""
    errors: tuple[type[BaseException], ...] = (mujoco.FatalError, RuntimeError, ImportError, OSError)
    gl_error = getattr(sys.modules.get("OpenGL.error"), "Error", None)
    if isinstance(gl_error, type) and issubclass(gl_error, BaseException):
        errors += (gl_error,)
    return errors


def render(env):
    """One frame of ``env`` (a :class:`~dualarm_gym.envs.DualArmEnv`) in its ``render_mode``: an
    RGB array (``"rgb_array"``), or MuJoCo's passive viewer brought up to date (``"human"``)."""
    if env.render_mode == "rgb_array":
        if env._renderer is None:
            env._renderer = make_renderer(env.model, env.config.width, env.config.height)
        env._renderer.update_scene(env.data, camera=env._camera)
        return env._renderer.render()
    if env.render_mode == "human":
        if env._viewer is None:
            # GLFW ends the process (exit 1) where it finds no display: look first
            problem = human_render_problem()
            if problem:
                raise RenderError(problem)
            from mujoco import viewer

            env._viewer = viewer.launch_passive(env.model, env.data)
        env._viewer.sync()
    return None
