"""The batched vector env (``gym.make_vec``): each of its envs is a ``gym.make`` env, its outputs are
``SyncVectorEnv``'s, and its SB3 adapter is a ``DummyVecEnv``."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.controller import Gains
from dualarm_gym.envs import ENV_IDS, DualArmVectorEnv, vector
from dualarm_gym.errors import DualArmError, InvalidAction, StateError

ABSURD = Gains(kp=(1e7,) * 6, kd=(0.0,) * 6, kf=50.0)  # diverges once the torque limits are lifted


def _actions(rng, n, steps, dim=6):
    """Random residual actions, some entries outside the Box (clipped by the envs)."""
    return rng.uniform(-1.3, 1.3, (steps, n, dim)).astype(np.float32)


def _single_episodes(env_id, kwargs, seed, actions, lift_limits=False):
    """What one ``gym.make`` env gives for ``actions`` under NEXT_STEP autoreset: after a done
    step the next action is ignored and the env is reset (no seed: its generator goes on)."""
    env = gym.make(env_id, **kwargs)
    if lift_limits:
        env.unwrapped.model.actuator_ctrllimited[:] = 0
    obs, info = env.reset(seed=seed)
    out, done = [], False
    for action in actions:
        if done:
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info))
        else:
            obs, reward, terminated, truncated, info = env.step(action)
            out.append((obs, reward, terminated, truncated, info))
        done = out[-1][2] or out[-1][3]
    env.close()
    return out


def _assert_env_i(vec_step, i, single_step, where):
    obs, rewards, terminated, truncated, infos = vec_step
    s_obs, s_reward, s_term, s_trunc, s_info = single_step
    np.testing.assert_array_equal(obs[i], s_obs, err_msg=where)
    assert rewards[i] == s_reward and terminated[i] == s_term and truncated[i] == s_trunc, where
    keys = {k for k in infos if not k.startswith("_") and infos[f"_{k}"][i]}
    assert keys == set(s_info), (where, keys ^ set(s_info))
    for key, value in s_info.items():
        np.testing.assert_array_equal(infos[key][i], value, err_msg=f"{where} {key}")
        assert np.asarray(infos[key][i]).dtype == np.asarray(value).dtype, (where, key)


@pytest.mark.parametrize("env_id, mode", [*((e, "gains") for e in ENV_IDS), ("DualArmTable-v0", "impedance")])
def test_each_env_of_the_batch_is_a_gym_make_env(env_id, mode):
    """N = 3 on two threads, random actions, 0.1 s episodes (12 steps): every env's observations,
    rewards, flags and info values, across two autoresets, are a single env's with its seed (also
    with the 19-entry VICES-style action)."""
    kwargs = {"episode_seconds": 0.1, "action_mode": mode}
    n, steps, seed = 3, 30, 11
    dim = 19 if mode == "impedance" else 6
    actions = _actions(np.random.default_rng(0), n, steps, dim)
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", n_threads=2, **kwargs)
    assert isinstance(vec, DualArmVectorEnv) and vec.backend == "native" and vec.n_threads == 2
    obs, infos = vec.reset(seed=seed)
    got = [vec.step(a) for a in actions]
    vec.close()
    assert sum(t[3].sum() for t in got) == 2 * n  # two episode ends per env
    for i in range(n):
        single = _single_episodes(env_id, kwargs, seed + i, actions[:, i])
        for k, (v, s) in enumerate(zip(got, single, strict=True)):
            _assert_env_i(v, i, s, f"env {i} step {k}")


def test_noise_refill_divergence_and_long_episodes_per_env():
    """At 1 kHz past the first 1024 sensor-noise readings (each env refills its own block), to
    the time limit and an autoreset; one env of three diverges (its torque limits lifted) and is
    truncated and reset alone, as a single env with the same change."""
    env_id, kwargs = "DualArmTable-v0", {"control_hz": 1000, "episode_seconds": 1.05, "gains": ABSURD}
    n, steps, seed = 3, 1100, 5
    actions = np.zeros((steps, n, 6), np.float32)
    actions[:, :, 0] = 1.0
    vec = DualArmVectorEnv(n, n_threads=2, task="table", **kwargs)
    vec.envs[1].model.actuator_ctrllimited[:] = 0
    vec.reset(seed=seed)
    got = [vec.step(a) for a in actions]
    vec.close()
    diverged = [k for k, t in enumerate(got) if t[4].get("diverged", np.zeros(n))[1]]
    assert diverged and not any(t[4].get("diverged", np.zeros(n))[[0, 2]].any() for t in got)
    assert got[1049][3].tolist() == [True, False, True]  # 1050 steps, then the time limit
    for i in range(n):
        single = _single_episodes(env_id, kwargs, seed + i, actions[:, i], lift_limits=i == 1)
        for k, (v, s) in enumerate(zip(got, single, strict=True)):
            _assert_env_i(v, i, s, f"env {i} step {k}")


def test_the_batch_built_infos_follow_an_env_reset_alone():
    """After ``reset_env(i)`` without a step, env ``i``'s batch-built ``info`` has its time: 0."""
    vec = DualArmVectorEnv(2, n_threads=1, task="table")
    vec.reset(seed=0)
    for _ in range(3):
        vec.step_batch(np.zeros((2, 6)))
    vec.reset_env(1)
    batch = vec.env_infos()
    assert [info["time"] for info in batch] == [vec.env_info(0)["time"], 0.0] == [vec.envs[0].time, 0.0]
    assert batch[0]["time"] > 0
    vec.close()


@pytest.mark.parametrize("env_id", ["DualArmTable-v0", "DualArmInsertion-v0"])
def test_the_batch_built_infos_are_each_envs_own(env_id):
    """``env_infos()`` (what the SB3 adapter hands on at every step) is ``env_info(i)`` env by env:
    the same keys in the same order, the same values and Python types, a diverged env's without its
    reward terms, ``is_success`` where the task has a success."""
    vec = DualArmVectorEnv(3, n_threads=2, task=ENV_IDS[env_id], control_hz=1000, gains=ABSURD)
    vec.envs[1].model.actuator_ctrllimited[:] = 0
    vec.reset(seed=3)
    actions = np.zeros((3, 6))
    actions[:, 0] = 1.0
    seen_divergence = False
    for _ in range(400):
        vec.step_batch(actions)
        batch, single = vec.env_infos(), [vec.env_info(i) for i in range(3)]
        for i, (a, b) in enumerate(zip(batch, single, strict=True)):
            assert list(a) == list(b), (i, list(a), list(b))
            for key, value in b.items():
                assert type(a[key]) is type(value), (i, key, type(a[key]), type(value))
                np.testing.assert_array_equal(a[key], value, err_msg=f"env {i} {key}")
        if vec.diverged[1]:
            seen_divergence = True
            assert "reward_force" not in batch[1] and "reward_force" in batch[0]
            break
    vec.close()
    assert seen_divergence
    assert ("is_success" in batch[0]) == (env_id == "DualArmInsertion-v0")


def _assert_same_infos(a, b, where):
    assert set(a) == set(b), (where, set(a) ^ set(b))
    for key, x in a.items():
        y = b[key]
        if isinstance(x, dict):
            _assert_same_infos(x, y, f"{where}/{key}")
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, (where, key, x.dtype, y.dtype)
        if x.dtype == object:
            for p, q in zip(x, y, strict=True):
                assert (p is None and q is None) or np.array_equal(p, q), (where, key)
        else:
            np.testing.assert_array_equal(x, y, err_msg=f"{where} {key}")


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_outputs_equal_sync_vector_env(mode):
    """Observations, rewards, flags and the info dicts (keys, ``_key`` masks, dtypes, zeros where
    masked, ``final_obs`` / ``final_info`` in SAME_STEP) equal Gymnasium's SyncVectorEnv over
    ``gym.make`` envs, in each autoreset mode."""
    env_id, kwargs, n = "DualArmCabinet-v0", {"episode_seconds": 0.06}, 3
    ours = gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs)
    sync = gym.make_vec(
        env_id, n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kwargs
    )
    assert ours.metadata["autoreset_mode"] is mode
    rng = np.random.default_rng(1)
    for vec in (ours, sync):
        vec.reset(seed=[3, 4, 7])
    results, done = [], np.zeros(n, dtype=bool)
    for k, actions in enumerate(_actions(rng, n, 20)):
        if mode is AutoresetMode.DISABLED and done.any():
            resets = [vec.reset(options={"reset_mask": done.copy()}) for vec in (ours, sync)]
            np.testing.assert_array_equal(resets[0][0], resets[1][0])
            _assert_same_infos(resets[0][1], resets[1][1], f"reset before step {k}")
        outs = [vec.step(actions) for vec in (ours, sync)]
        for x, y in zip(outs[0][:4], outs[1][:4], strict=True):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y, err_msg=f"step {k}")
        _assert_same_infos(outs[0][4], outs[1][4], f"step {k}")
        results.append(outs[1])
        done = outs[1][2] | outs[1][3]
    assert any(r[3].any() for r in results)  # episodes ended on the way
    ours.close()
    sync.close()


def test_thread_counts_and_pool_or_spawn_give_identical_numbers(monkeypatch):
    # four threads on any machine (more threads than usable CPUs are capped otherwise)
    monkeypatch.setattr(vector, "usable_cpus", lambda: 4)
    kwargs = {"episode_seconds": 0.1, "task": "mobile_table"}
    actions = _actions(np.random.default_rng(2), 5, 15)
    runs = []
    for n_threads, threading in ((1, "pool"), (2, "pool"), (2, "spawn"), (4, "pool")):
        vec = DualArmVectorEnv(5, n_threads=n_threads, threading=threading, **kwargs)
        assert vec.n_threads == n_threads
        vec.reset(seed=0)
        runs.append([vec.step(a) for a in actions])
        vec.close()
    for other in runs[1:]:
        for a, b in zip(runs[0], other, strict=True):
            for x, y in zip(a[:4], b[:4], strict=True):
                np.testing.assert_array_equal(x, y)
            _assert_same_infos(a[4], b[4], "")


def test_every_env_id_has_the_vector_entry_point():
    for env_id in ENV_IDS:
        assert gym.spec(env_id).vector_entry_point == "dualarm_gym.envs.vector:DualArmVectorEnv"
        vec = gym.make_vec(env_id, num_envs=2)  # the vector entry point is also the default
        assert isinstance(vec, DualArmVectorEnv) and vec.spec.id == env_id
        assert vec.observation_space.shape == (2, *gym.make(env_id).observation_space.shape)
        vec.close()


def test_results_do_not_share_memory_between_steps():
    vec = DualArmVectorEnv(2, task="table")
    obs0, _ = vec.reset(seed=0)
    obs1, r1, *_, info1 = vec.step(np.zeros((2, 6), np.float32))
    kept = obs1.copy(), r1.copy(), info1["normal_force"].copy()
    vec.step(np.ones((2, 6), np.float32))
    assert not np.shares_memory(obs0, obs1)
    np.testing.assert_array_equal(obs1, kept[0])
    np.testing.assert_array_equal(r1, kept[1])
    np.testing.assert_array_equal(info1["normal_force"], kept[2])
    vec.close()


def test_bad_input_and_state_errors():
    with pytest.raises(DualArmError, match="num_envs"):
        DualArmVectorEnv(0)
    with pytest.raises(DualArmError, match="autoreset_mode.*NextStep"):
        DualArmVectorEnv(1, autoreset_mode="Sometimes")
    with pytest.raises(DualArmError, match="human"):
        DualArmVectorEnv(1, render_mode="human")
    with pytest.raises(TypeError):
        DualArmVectorEnv(1, jacobain="JR")  # a typo is an error, as for gym.make
    vec = DualArmVectorEnv(2, task="table")
    with pytest.raises(StateError, match="before reset"):
        vec.step(np.zeros((2, 6), np.float32))
    vec.reset(seed=0)
    t = [env.data.time for env in vec.envs]
    with pytest.raises(InvalidAction, match=r"shape \(2, 6\)"):
        vec.step(np.zeros((3, 6), np.float32))
    bad = np.zeros((2, 6), np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(InvalidAction, match=r"envs \[1\]"):
        vec.step(bad)
    assert [env.data.time for env in vec.envs] == t  # nothing was stepped
    with pytest.raises(DualArmError, match="one seed per env"):
        vec.reset(seed=[1, 2, 3])
    vec.close()
    with pytest.raises(StateError, match="closed"):
        vec.step(np.zeros((2, 6), np.float32))


def test_a_batch_with_one_env_closed_refuses_to_step():
    """Closing one env frees its compiled context: the batch it belongs to then refuses every step
    (a StateError, not a step on freed memory), also after steps that found every env open."""
    vec = DualArmVectorEnv(3, n_threads=1, task="table", episode_seconds=0.1)
    vec.reset(seed=0)
    for _ in range(2):
        vec.step(np.zeros((3, 6), np.float32))
    other = DualArmVectorEnv(1, n_threads=1, task="table", episode_seconds=0.1)
    other.close()  # a close elsewhere: this batch checks its envs again and steps on
    vec.step(np.zeros((3, 6), np.float32))
    vec.envs[1].close()
    with pytest.raises(StateError, match="closed"):
        vec.step(np.zeros((3, 6), np.float32))
    vec.close()


def test_numpy_backend_steps_the_same_episodes():
    """Where no compiler exists the class steps its envs one by one on the numpy path."""
    kwargs = {"episode_seconds": 0.05, "task": "table"}
    actions = _actions(np.random.default_rng(3), 2, 10)
    runs = []
    for backend in ("native", "numpy"):
        vec = DualArmVectorEnv(2, backend=backend, **kwargs)
        assert vec.backend == backend
        vec.reset(seed=0)
        runs.append([vec.step(a) for a in actions])
        vec.close()
    for a, b in zip(*runs, strict=True):
        np.testing.assert_allclose(a[0], b[0], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-7, atol=1e-9)
        assert (a[3] == b[3]).all()


# -- the SB3 adapter --------------------------------------------------------------------------


def test_sb3_adapter_equals_dummy_vec_env():
    """Observations, float32 rewards, dones, ``TimeLimit.truncated``, ``terminal_observation``,
    reset infos and VecMonitor's episode records equal DummyVecEnv over Monitor(gym.make), with
    SB3's seeding (env i gets seed + i at the next reset)."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from dualarm_gym.agents.vec_env import BatchedVecEnv

    env_id, kwargs, n = "DualArmTable-v0", {"episode_seconds": 0.08}, 3
    ours = VecMonitor(BatchedVecEnv(env_id, n, kwargs, n_threads=2))
    dummy = DummyVecEnv([lambda: Monitor(gym.make(env_id, **kwargs)) for _ in range(n)])
    for vec in (ours, dummy):
        vec.seed(21)
    obs = [vec.reset() for vec in (ours, dummy)]
    np.testing.assert_array_equal(*obs)
    assert ours.venv.reset_infos == dummy.reset_infos
    ended = 0
    for k, actions in enumerate(_actions(np.random.default_rng(4), n, 25)):
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step(actions), dummy.step(actions)
        np.testing.assert_array_equal(o1, o2, err_msg=f"step {k}")
        assert r1.dtype == r2.dtype == np.float32 and (r1 == r2).all() and (d1 == d2).all(), k
        for a, b in zip(i1, i2, strict=True):
            assert a.keys() == b.keys(), (k, a.keys() ^ b.keys())
            for key in a:
                if key == "episode":  # VecMonitor sums float32 rewards, Monitor rounds to 1e-6
                    assert a[key]["l"] == b[key]["l"] and a[key]["r"] == pytest.approx(b[key]["r"], abs=1e-5)
                else:
                    np.testing.assert_array_equal(a[key], b[key], err_msg=f"step {k} {key}")
        ended += int(d1.sum())
    assert ended == 2 * n
    assert ours.venv.reset_infos == dummy.reset_infos
    assert ours.get_attr("max_steps") == [10] * n and ours.env_is_wrapped(Monitor) == [False] * n
    ours.set_attr("render_mode", None, indices=[0])
    assert ours.env_method("relative_jacobian", indices=1)[0].shape == (6, 14)
    ours.close()
    dummy.close()


def test_sb3_ppo_trains_on_the_adapter():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from dualarm_gym.agents.vec_env import BatchedVecEnv

    venv = VecNormalize(VecMonitor(BatchedVecEnv("DualArmTable-v0", 4, {"episode_seconds": 0.2})))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps == 256 and len(model.ep_info_buffer) > 0
    venv.close()


def test_sb3_adapter_staggers_its_envs_over_the_episode():
    """With ``stagger``, env i starts i/N of the way into its first episode, where a gym.make env
    with its seed is after that many zero-action steps; its episodes then end at their own times."""
    pytest.importorskip("stable_baselines3")
    from dualarm_gym.agents.vec_env import BatchedVecEnv

    env_id, kwargs, n = "DualArmTable-v0", {"episode_seconds": 0.1}, 4  # 12 steps an episode
    vec = BatchedVecEnv(env_id, n, kwargs, stagger=True)
    vec.seed(7)
    obs = vec.reset()
    assert [env._step_count for env in vec.envs] == [0, 3, 6, 9]
    for i, ahead in enumerate((0, 3, 6, 9)):
        env = gym.make(env_id, **kwargs)
        single, _ = env.reset(seed=7 + i)
        for _ in range(ahead):
            single = env.step(np.zeros(6, np.float32))[0]
        np.testing.assert_array_equal(obs[i], single)
    ends = [np.flatnonzero(vec.step(np.zeros((n, 6), np.float32))[2]).tolist() for _ in range(12)]
    assert [k for k, e in enumerate(ends) if e] == [2, 5, 8, 11]  # one env at a time
    vec.close()
