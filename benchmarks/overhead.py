"""Environment overhead: one env step divided by the bare ``mujoco.mj_step`` calls it contains.

The env is rolled out with the zero action while the integration state (``mjSTATE_INTEGRATION``:
time, qpos, qvel, act, warm start, ctrl, applied forces, ...) is recorded before every step and
``ctrl`` after it. The denominator restores each recorded state into a second ``MjData`` of the
same model, sets that step's ``ctrl`` (the robot side's last torque, held) and times exactly as many
``mj_step`` calls as the env step advanced ``data.time`` by. Both sides therefore run the same
states, contacts included. Each env step's bare replay is timed right after it, so that a shared
machine's slow and fast moments fall on numerator and denominator alike.
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

from benchmarks.common import ENV_ID, make_env

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def _rollout(env, step, reset, n_steps: int, warmup: int, seed: int):
    """Times ``n_steps`` zero-action steps after ``warmup`` untimed ones, each followed by the
    timed bare replay of its physics on a second ``MjData``; resets are untimed.

    Returns:
        ``(step_s (n,), bare_s (n,), states (n, k), n_physics (n,) int)``.
    """
    u = env.unwrapped
    m, d = u.model, u.data
    bare = mujoco.MjData(m)
    mj_step = mujoco.mj_step
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    reset(seed=seed)
    for _ in range(warmup):
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            reset()
    states = np.empty((n_steps, mujoco.mj_stateSize(m, STATE_SPEC)))
    step_s = np.empty(n_steps)
    bare_s = np.empty(n_steps)
    n_physics = np.empty(n_steps, dtype=int)
    h = m.opt.timestep
    for i in range(n_steps):
        mujoco.mj_getState(m, d, states[i], STATE_SPEC)
        t_sim = d.time
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = step(action)
        step_s[i] = time.perf_counter() - t0
        k = n_physics[i] = round((d.time - t_sim) / h)
        mujoco.mj_setState(m, bare, states[i], STATE_SPEC)
        bare.ctrl[:] = d.ctrl
        t0 = time.perf_counter()
        for _ in range(k):
            mj_step(m, bare)
        bare_s[i] = time.perf_counter() - t0
        if terminated or truncated:
            reset()
    return step_s, bare_s, states, n_physics


def replay_deviation(model, states, n_physics) -> float:
    """Largest ``|qpos|`` gap [rad or m] between the bare replay of step i and the env's state
    before step i+1: how closely the denominator follows the env's trajectory."""
    data = mujoco.MjData(model)
    nxt = mujoco.MjData(model)
    worst = 0.0
    for i in range(len(states) - 1):
        mujoco.mj_setState(model, nxt, states[i + 1], STATE_SPEC)
        mujoco.mj_setState(model, data, states[i], STATE_SPEC)
        if abs(nxt.time - data.time - n_physics[i] * model.opt.timestep) > 1e-9:
            continue  # a reset lies between the two states
        data.ctrl[:] = nxt.ctrl
        for _ in range(int(n_physics[i])):
            mujoco.mj_step(model, data)
        worst = max(worst, float(np.abs(data.qpos - nxt.qpos).max()))
    return worst


def measure(
    control_hz: float,
    n_steps: int,
    warmup: int,
    repeats: int,
    seed: int = 0,
    robot: str = "ideal",
    robot_model: str = "lwr",
    env_id: str = ENV_ID,
) -> dict:
    """Env step vs its bare physics at ``control_hz``, through ``env.unwrapped`` and ``gym.make``'s
    wrappers; medians over ``repeats`` interleaved repeats. The bare physics is the env's own model
    (with ``robot="fri"`` its joint friction too) replaying the env's trajectory; ``robot_model``:
    the dual-arm (docs/robots.md)."""
    env = make_env(control_hz, robot, robot_model, env_id)
    u = env.unwrapped
    variants = {"unwrapped": (u.step, u.reset), "wrapped": (env.step, env.reset)}
    samples: dict[str, dict[str, list]] = {
        name: {"env_us": [], "bare_us": [], "ratio": []} for name in variants
    }
    physics_per_step = None
    deviation = None
    wrappers = []
    e = env
    while e is not u:
        wrappers.append(type(e).__name__)
        e = e.env
    for _ in range(repeats):
        for name, (step, reset) in variants.items():
            step_s, bare_s, states, n_physics = _rollout(env, step, reset, n_steps, warmup, seed)
            if deviation is None:
                deviation = replay_deviation(u.model, states, n_physics)
            physics_per_step = float(np.mean(n_physics))
            env_us = step_s.mean() * 1e6
            bare_us = bare_s.mean() * 1e6
            samples[name]["env_us"].append(env_us)
            samples[name]["bare_us"].append(bare_us)
            samples[name]["ratio"].append(env_us / bare_us)
    env.close()
    result = {
        "control_hz": control_hz,
        "robot": robot,
        "robot_model": robot_model,
        "env_id": env_id,
        "physics_steps_per_env_step": physics_per_step,
        "n_steps": n_steps,
        "repeats": repeats,
        "wrappers": wrappers,
        "backend": getattr(u, "backend", "numpy"),
        "replay_max_qpos_deviation": deviation,
    }
    for name, s in samples.items():
        env_us = statistics.median(s["env_us"])
        bare_us = statistics.median(s["bare_us"])
        result[name] = {
            "env_step_us": env_us,
            "bare_mj_steps_us": bare_us,
            "mj_step_us": bare_us / physics_per_step,
            "ratio": statistics.median(s["ratio"]),
            "ratios": s["ratio"],
            "env_steps_per_s": 1e6 / env_us,
        }
    return result
