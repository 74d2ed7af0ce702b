"""The compiled step (``dualarm_gym/native``) against the numpy reference it mirrors."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
from helpers import random_config

from dualarm_gym import controller as C
from dualarm_gym import layout, native
from dualarm_gym.envs import DualArmEnv
from dualarm_gym.errors import DualArmError
from dualarm_gym.kinematics import relative_state

TASKS = ("table", "cabinet", "mobile_table")


def test_builds_and_loads_here():
    ok, where = native.available()
    assert ok, where
    lib = native.load()
    # the ctypes mirror is built from the library's own field table; spot-check its size
    assert native.ctypes.sizeof(lib.Context) == lib.dag_sizeof()


def _env_at_random_state(task, jacobian, gains, seed):
    env = DualArmEnv(task=task, jacobian=jacobian, gains=gains, force_noise=0.0, backend="native")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    m, d = env.model, env.data
    rand = random_config(m, rng, mobile_bases=task == "mobile_table")
    d.qpos[:] = rand.qpos
    d.qvel[:] = rng.normal(0.0, 0.3, m.nv)
    mujoco.mj_forward(m, d)
    return env, rng


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_controller_update_equals_the_numpy_reference(task, jacobian, gains):
    """Relative state, tool wrench, eq. 14's torque and the force integrator, on random states
    with random action effects (every gain factor and target shift), agree with controller.py to
    rounding."""
    for seed in range(3):
        env, rng = _env_at_random_state(task, jacobian, gains, seed)
        m, d, cols, nat = env.model, env.data, env.cols, env.native
        effect = np.concatenate(
            [
                rng.uniform(-2, 2, layout.EFFECT["pose_offset"].start),
                rng.uniform(-0.03, 0.03, 6),
                [rng.uniform(-5, 5)],
            ]
        )
        step = int(rng.integers(0, 600))
        t = step * env.dt
        controller = C.RelativeController(m, cols, env.gains, env.mode, env.dt)
        for _ in range(2):  # twice: the integrators carry over
            tau_native = nat.update(step, effect)
            target = env.task.target(env.task_state, t)
            wrench = C.tool_wrench(m, d, cols)
            tau = controller.torque(d, target, wrench, C.Residual.from_effects(effect))
            full, p_rel, r_rel = nat.relative
            ref = relative_state(m, d, cols, env.mode.wrench_transform)
            np.testing.assert_allclose(nat.wrench, wrench, rtol=1e-12, atol=1e-10)
            np.testing.assert_allclose(full, ref.jac_full, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(p_rel, ref.p_rel, atol=1e-14)
            np.testing.assert_allclose(r_rel, ref.r_rel, atol=1e-14)
            np.testing.assert_allclose(tau_native, tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())
            assert nat.integral == pytest.approx(controller.integral, rel=1e-12, abs=1e-12)
        env.close()


def _rollout(backend, task, jacobian, gains, steps, seed=3, **kwargs):
    """The steps of one episode per seed (``seed``: an int or a tuple), one env for all."""
    env = DualArmEnv(task=task, jacobian=jacobian, gains=gains, backend=backend, **kwargs)
    assert env.backend == backend
    out = []
    for s in (seed,) if isinstance(seed, int) else seed:
        obs0, info0 = env.reset(seed=s)
        rng = np.random.default_rng(s)
        out.append((obs0, 0.0, False, False, info0))
        n = env.action_space.shape[0]
        for k in range(steps):
            action = rng.uniform(-1.3, 1.3, n).astype(np.float32) if k % 2 else np.zeros(n, np.float32)
            out.append(env.step(action))
    env.close()
    return out


def _assert_same_info(ia, ib, where):
    assert ia.keys() == ib.keys(), where
    for key, va in ia.items():
        vb = ib[key]
        if isinstance(va, dict):
            _assert_same_info(va, vb, f"{where} {key}")
        elif isinstance(va, (bool, np.bool_)):
            assert va == vb, (where, key)
        else:
            np.testing.assert_allclose(va, vb, rtol=1e-7, atol=1e-8, err_msg=f"{key} at step {where}")


def _assert_same_rollout(a, b):
    for k, ((oa, ra, ta, tra, ia), (ob, rb, tb, trb, ib)) in enumerate(zip(a, b, strict=True)):
        np.testing.assert_allclose(oa, ob, rtol=1e-5, atol=1e-6, err_msg=f"obs at step {k}")
        assert ra == pytest.approx(rb, rel=1e-7, abs=1e-9), k
        assert (ta, tra) == (tb, trb), k
        _assert_same_info(ia, ib, k)


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
def test_episode_equals_the_numpy_reference(task, jacobian):
    """Observations, rewards, flags and every info value over 250 steps of random residual actions
    (some outside the Box) agree between the two backends."""
    _assert_same_rollout(
        _rollout("numpy", task, jacobian, "tuned", 250), _rollout("native", task, jacobian, "tuned", 250)
    )


@pytest.mark.parametrize("mode", ["impedance", "delta_pose"])
@pytest.mark.parametrize("task", TASKS)
def test_every_action_mode_episode_equals_the_numpy_reference(task, mode):
    """The VICES-style and delta-pose actions (random, some outside the Box) on the FRI robot with
    randomised conditions, in both backends."""
    kwargs = {"action_mode": mode, "robot": "fri", "conditions": "all", "split": "train"}
    _assert_same_rollout(
        _rollout("numpy", task, "JR", "tuned", 150, **kwargs),
        _rollout("native", task, "JR", "tuned", 150, **kwargs),
    )


@pytest.mark.parametrize("robot", ["fri", {"delay_cycles": 2, "jitter_ms": 3, "ft_drift": 0.5}])
@pytest.mark.parametrize("task", TASKS)
def test_fri_robot_episode_equals_the_numpy_reference(task, robot):
    """The FRI robot side (every effect; a longer delay with jitter) in both backends."""
    _assert_same_rollout(
        _rollout("numpy", task, "JR", "paper", 150, robot=robot),
        _rollout("native", task, "JR", "paper", 150, robot=robot),
    )


@pytest.mark.parametrize("split", ["train", "heldout"])
@pytest.mark.parametrize("task", TASKS)
def test_randomised_conditions_episode_equals_the_numpy_reference(task, split):
    """Every randomised condition at once (docs/conditions.md), over two episodes (the second
    starts from what the first left in the models), in both backends."""
    kwargs = {"seed": (3, 4), "conditions": "all", "split": split}
    _assert_same_rollout(
        _rollout("numpy", task, "JR", "tuned", 120, **kwargs),
        _rollout("native", task, "JR", "tuned", 120, **kwargs),
    )


@pytest.mark.parametrize("task", TASKS)
def test_static_null_space_episode_equals_the_numpy_reference(task):
    """Eq. (14)'s printed projector (``null_space="static"``) in both backends."""
    _assert_same_rollout(
        _rollout("numpy", task, "JR", "paper", 150, null_space="static"),
        _rollout("native", task, "JR", "paper", 150, null_space="static"),
    )


@pytest.mark.slow
def test_noise_blocks_and_truncation_match_the_numpy_reference():
    """Past the first 1024 noise readings (a refill mid-episode) and up to truncation."""
    kwargs = {"episode_seconds": 9.0, "force_noise": 0.5}
    a = _rollout("numpy", "table", "JR", "paper", 1125, **kwargs)
    b = _rollout("native", "table", "JR", "paper", 1125, **kwargs)
    assert a[-1][3] and b[-1][3]  # truncated at 9 s
    _assert_same_rollout(a, b)


def test_native_runs_are_deterministic():
    a = _rollout("native", "cabinet", "JR_prime", "tuned", 150)
    b = _rollout("native", "cabinet", "JR_prime", "tuned", 150)
    for (oa, ra, *_, ia), (ob, rb, *_, ib) in zip(a[1:], b[1:], strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb and ia["contact_normal_force"] == ib["contact_normal_force"]


def test_native_rejects_nan_actions_without_stepping():
    env = DualArmEnv(task="table", backend="native")
    env.reset(seed=0)
    t = env.data.time
    with pytest.raises(DualArmError, match="finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0], np.float32))
    assert env.data.time == t
    env.close()
    with pytest.raises(DualArmError, match="closed"):
        env.step(np.zeros(6, np.float32))


def test_build_is_cached_and_keyed(tmp_path, monkeypatch):
    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(tmp_path))
    path = native.build()
    assert path.parent == tmp_path and path.is_file()
    mtime = path.stat().st_mtime_ns
    assert native.build() == path and path.stat().st_mtime_ns == mtime  # cached, not rebuilt
    assert not list(tmp_path.glob("*.tmp"))  # the atomic build left no temporary file
    monkeypatch.setenv("CC", "gcc")  # another compiler command: another library
    assert native.library_path() != path


def test_without_a_compiler_auto_falls_back_and_native_says_why(tmp_path, monkeypatch):
    import dualarm_gym.envs.dual_arm_env as env_mod

    monkeypatch.setenv("DUALARM_GYM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setattr(env_mod, "_FALLBACK_WARNED", False)
    native.load.cache_clear()
    try:
        with pytest.raises(native.NativeUnavailable, match="no-such-compiler"):
            DualArmEnv(task="table", backend="native")
        with pytest.warns(RuntimeWarning, match="numpy reference"):
            env = DualArmEnv(task="table", backend="auto")
        assert env.backend == "numpy" and env.native is None
        env.reset(seed=0)
        env.step(np.zeros(6, np.float32))
    finally:
        native.load.cache_clear()
    with pytest.raises(DualArmError, match="backend"):
        DualArmEnv(task="table", backend="cuda")


@pytest.mark.parametrize("backend", ["numpy", "native"])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_env_continues_exactly_and_independently(backend, how):
    import copy
    import pickle

    env = DualArmEnv(task="cabinet", gains="tuned", backend=backend)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(60):
        env.step(rng.uniform(-1, 1, 6).astype(np.float32))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.backend == backend and twin.data is not env.data
    if backend == "native":
        assert twin.native is not env.native
    actions = rng.uniform(-1, 1, (40, 6)).astype(np.float32)
    a = [env.step(x) for x in actions]
    b = [twin.step(x) for x in actions]
    for (oa, ra, *_), (ob, rb, *_) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    twin.reset(seed=9)  # the twin's reset leaves the original alone
    assert env.time == pytest.approx(100 * env.dt)
    env.close()
    twin.close()


def test_settings_the_compiled_step_holds_are_read_only():
    env = DualArmEnv(task="table")
    for name in ("gains", "mode", "residual_scale", "reward_weights", "force_noise", "dt", "max_steps"):
        with pytest.raises(AttributeError):
            setattr(env, name, getattr(env, name))


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_info_contact_force_is_mujocos_force_of_the_last_physics_step(backend):
    """``contact_normal_force`` is what mj_forward computes at the state the last physics step
    started from (with the torque it applied), not a stale constraint force."""
    env = DualArmEnv(task="cabinet", gains="tuned", control_hz=1000, force_noise=0.0, backend=backend)
    env.reset(seed=1)
    m, d = env.model, env.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    before = np.empty(mujoco.mj_stateSize(m, spec))
    check = mujoco.MjData(m)
    compared = 0
    for k in range(1500):
        mujoco.mj_getState(m, d, before, spec)
        *_, info = env.step(np.zeros(6, np.float32))
        if k % 100 == 99:
            mujoco.mj_setState(m, check, before, spec)
            check.ctrl[:] = d.ctrl  # the torque the robot side applied in that step
            mujoco.mj_forward(m, check)
            truth = check.site_xmat[env.cols.ref.ee_site].reshape(3, 3)[:, 1] @ env.task.contact_force(
                m, check, env.task_state
            )
            assert info["contact_normal_force"] == pytest.approx(truth, rel=1e-6, abs=1e-6)
            compared += truth < -1.0
    assert compared >= 10  # in contact for most of them


def test_an_unwritable_home_cache_falls_back_to_the_temporary_directory(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.delenv("DUALARM_GYM_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert native.cache_dir() == tmp_path / "dualarm_gym"
    # a cache folder that cannot be written (as for a read-only home; root would write anyway)
    fallback = tmp_path / "dualarm_gym"
    monkeypatch.setattr(native.library.os, "access", lambda path, mode: Path(path) != fallback)
    assert native.cache_dir().parent == Path(tempfile.gettempdir())
