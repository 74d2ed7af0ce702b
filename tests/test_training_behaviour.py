"""Training behaviour: resume restores the normaliser, same-seed runs repeat, resumed runs continue
exactly from their checkpoint; the shipped policies hold the README's headline results; and the
CI guard that turns a missing training extra into a failure."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


@pytest.mark.parametrize("where", ["module", "test"])
@pytest.mark.parametrize("required", ["0", "1"])
def test_missing_extra_fails_when_extras_are_required(tmp_path, where, required):
    """With DUALARM_GYM_REQUIRE_EXTRAS=1 (CI) an ``importorskip`` of a missing module fails, at
    module level or inside a test; without it, it skips. An ordinary skip stays a skip."""
    shutil.copy(HERE / "conftest.py", tmp_path / "conftest.py")
    skip = 'pytest.importorskip("no_such_module_for_dualarm")'
    body = f"{skip}\n\n\ndef test_a():\n    pass\n" if where == "module" else f"def test_a():\n    {skip}\n"
    (tmp_path / "test_extra.py").write_text(f"import pytest\n\n{body}")
    (tmp_path / "test_plain.py").write_text('import pytest\n\n\ndef test_b():\n    pytest.skip("plain")\n')
    env = {**os.environ, "DUALARM_GYM_REQUIRE_EXTRAS": required}
    cmd = [sys.executable, "-m", "pytest", "-qra", "-p", "no:cacheprovider", "test_extra.py", "test_plain.py"]
    run = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    if required == "1":
        assert run.returncode != 0, run.stdout
        assert "a missing extra is an error" in run.stdout
    else:
        assert run.returncode == 0, run.stdout
        assert "2 skipped" in run.stdout
    if not (required == "1" and where == "module"):  # a collection error ends the session early
        assert "SKIPPED [1] test_plain.py" in run.stdout  # an ordinary skip stays a skip


# -- training: tiny runs -------------------------------------------------------------------

TRAIN_STEPS = 256  # two rollouts of 128 steps: seconds per run


@pytest.fixture
def tiny_config(tmp_path):
    """A run config with a 128-step rollout, one epoch, 0.5 s episodes and no evaluation."""
    pytest.importorskip("stable_baselines3")
    import yaml

    from dualarm_gym.agents import training

    table = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())
    entry = table["DualArmTable-v0"]
    entry.update(n_steps=128, batch_size=64, n_epochs=1, checkpoint_every=128, keep_checkpoints=10)
    entry.update(eval_every=10**6, n_eval_episodes=1)
    entry["env_kwargs"]["episode_seconds"] = 0.5
    path = tmp_path / "ppo_tiny.yml"
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))

    def make(seed=0, timesteps=TRAIN_STEPS, **kwargs):
        return training.make_config(
            "DualArmTable-v0", seed=seed, timesteps=timesteps, hyperparams=path, **kwargs
        )

    return make


def _train(config, run_dir):
    from dualarm_gym.agents import training

    return training.train(config, run_dir, progress=False)


def _state(folder):
    """Everything a saved agent's next update depends on: policy and optimizer state, and the
    VecNormalize statistics, as numpy arrays keyed by name."""
    import numpy as np

    from dualarm_gym import agents

    agent = agents.load(folder)
    out = {f"policy.{k}": v.numpy().copy() for k, v in agent.model.policy.state_dict().items()}
    for group, state in agent.model.policy.optimizer.state_dict()["state"].items():
        for k, v in state.items():
            out[f"adam.{group}.{k}"] = np.asarray(v).copy()
    vn = agent.vec_normalize
    for name, rms in (("obs_rms", vn.obs_rms), ("ret_rms", vn.ret_rms)):
        out[f"{name}.mean"], out[f"{name}.var"] = np.array(rms.mean), np.array(rms.var)
        out[f"{name}.count"] = np.array(rms.count)
    out["num_timesteps"] = np.array(agent.num_timesteps)
    return out


def _assert_same(a, b):
    import numpy as np

    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def _differs(a, b, prefix):
    import numpy as np

    return any(not np.array_equal(a[k], b[k]) for k in a if k.startswith(prefix))


def test_same_seed_training_is_reproducible(tmp_path, tiny_config):
    """Two runs with one seed end with identical policies, optimizers and normalisers; another
    seed does not (so the comparison can fail)."""
    runs = [_train(tiny_config(seed), tmp_path / f"run{i}").run_dir for i, seed in enumerate((3, 3, 4))]
    first, again, other = (_state(r) for r in runs)
    _assert_same(first, again)
    assert _differs(first, other, "policy.") and _differs(first, other, "obs_rms.")


def test_batched_envs_train_exactly_as_sb3s_dummy_vec_env(tmp_path, tiny_config):
    """The batched native env (the default) and SB3's DummyVecEnv over gym.make envs give the same
    run, to the last bit: same policy, optimizer and normaliser after two rollouts of 2 envs."""
    runs = {}
    for vec_env in ("batch", "dummy"):
        config = tiny_config(n_envs=2, vec_env=vec_env)
        assert config.vec_env == vec_env
        _train(config, tmp_path / vec_env)
        runs[vec_env] = _state(tmp_path / vec_env)
    _assert_same(runs["batch"], runs["dummy"])


def test_resume_restores_the_normaliser_and_the_model(tmp_path, tiny_config):
    """A resume continues from the checkpoint's own state: resuming to the steps already done
    changes nothing (policy, optimizer and VecNormalize statistics equal the checkpoint's), and
    resuming further adds to the checkpoint's statistics rather than starting new ones."""
    from dualarm_gym.agents import training

    run = _train(tiny_config(), tmp_path / "run").run_dir
    checkpoint = training.latest_checkpoint(run)
    saved = _state(checkpoint)
    assert saved["num_timesteps"] == TRAIN_STEPS and saved["obs_rms.count"] > TRAIN_STEPS

    training.resume(run, TRAIN_STEPS, progress=False)
    _assert_same(_state(run), saved)

    more = 128
    training.resume(run, TRAIN_STEPS + more, progress=False)
    after = _state(run)
    assert after["num_timesteps"] == TRAIN_STEPS + more
    # one observation per env step (and one per reset) joins the running statistics
    assert saved["obs_rms.count"] + more <= after["obs_rms.count"] <= saved["obs_rms.count"] + more + 10


def test_a_session_ends_with_a_checkpoint_of_its_final_model(tmp_path, tiny_config):
    """The newest checkpoint is the session's end, not the periodic one saved during the last
    rollout (before its update): a resume, which starts from it, continues the final model.
    Policy, optimizer and VecNormalize statistics equal the run folder's, at the session's steps."""
    from dualarm_gym.agents import training

    result = _train(tiny_config(), tmp_path / "run")
    checkpoint = training.latest_checkpoint(result.run_dir)
    final = _state(result.run_dir)
    assert result.num_timesteps == TRAIN_STEPS and final["num_timesteps"] == TRAIN_STEPS
    assert checkpoint.name == f"{training.CHECKPOINT_PREFIX}{TRAIN_STEPS:09d}"
    _assert_same(_state(checkpoint), final)


def test_resume_is_deterministic_but_not_an_uninterrupted_run(tmp_path, tiny_config):
    """Interrupt-and-resume cannot equal an uninterrupted run of the same total steps, and this
    test holds the strongest property that is true instead (docs/testing.md says why):

    * two resumes of one checkpoint end identically (a resumed run is reproducible);
    * both differ from the uninterrupted run, because ``training.resume`` starts fresh episodes on
      new seeds (``seed + num_timesteps``) and SB3's ``PPO.load`` re-seeds torch from the run's
      seed instead of restoring the RNG state of the interrupted session.
    """
    from dualarm_gym.agents import training

    total = TRAIN_STEPS + 128
    straight = _train(tiny_config(timesteps=total), tmp_path / "straight").run_dir
    halves = []
    for name in ("a", "b"):
        run = _train(tiny_config(timesteps=TRAIN_STEPS), tmp_path / name).run_dir
        training.resume(run, total, progress=False)
        halves.append(_state(run))
    _assert_same(halves[0], halves[1])
    assert halves[0]["num_timesteps"] == total
    assert _differs(halves[0], _state(straight), "policy.")


# -- the README's headline result ------------------------------------------------------------

PRETRAINED = Path(__file__).resolve().parent.parent / "agents" / "pretrained"
HELD_OUT_SEEDS = range(1000, 1005)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["native", "numpy"])
@pytest.mark.parametrize("jacobian", ["JR", "JR_prime"])
def test_shipped_residuals_beat_their_baseline_by_30_percent(jacobian, backend):
    """The README's headline: each shipped residual lowers the force RMSE of its own analytic
    baseline by >= 30 % (README: -39 % on J_R, -46 % on J'_R) with no worse x or z error, here on
    5 held-out seeds that neither training nor the README's evaluation used."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import numpy as np

    from dualarm_gym import agents
    from dualarm_gym.agents.policies import AnalyticAgent
    from dualarm_gym.evaluation.metrics import episode_metrics
    from dualarm_gym.evaluation.runner import run_episode

    residual = agents.load(PRETRAINED / f"table_{jacobian}")
    assert residual.env_kwargs["jacobian"] == jacobian
    kwargs = {**residual.env_kwargs, "backend": backend}
    seeds = list(HELD_OUT_SEEDS)

    def evaluate(agent):
        env = gym.make(residual.env_id, **kwargs)
        episodes = [run_episode(agent, env, s) for s in seeds]
        env.close()
        assert not any(e.diverged for e in episodes)
        return [episode_metrics(e.log, e.diverged, e.episode_return) for e in episodes]

    base, learned = evaluate(AnalyticAgent(6)), evaluate(residual)

    def mean(episodes, name):
        return float(np.mean([e[name] for e in episodes]))

    reduction = 1.0 - mean(learned, "force_rmse") / mean(base, "force_rmse")
    assert reduction >= 0.30, f"force RMSE reduction {reduction:.1%} on {jacobian}"
    for name in ("err_x", "err_z"):
        assert mean(learned, name) <= mean(base, name), name


def test_torch_threads_count_in_the_updates_only(tmp_path, monkeypatch):
    """``torch_threads: 2``: PPO's updates run on two torch threads, its rollouts' forward passes
    and the evaluations on one (there the env's native threads hold the cores), and the process
    is left on one after the run."""
    import torch
    from conftest import _hyperparams_file
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

    from dualarm_gym.agents import training

    seen: dict[str, set] = {"train": set(), "forward": set(), "predict": set()}
    for name, owner, attr in (("train", PPO, "train"), ("forward", ActorCriticPolicy, "forward"),
                              ("predict", ActorCriticPolicy, "_predict")):  # fmt: skip
        original = getattr(owner, attr)

        def recording(*args, _f=original, _name=name, **kwargs):
            seen[_name].add(torch.get_num_threads())
            return _f(*args, **kwargs)

        monkeypatch.setattr(owner, attr, recording)
    hyper = _hyperparams_file(tmp_path, "threads.yml", 0.2, n_steps=32, batch_size=32, n_epochs=1,
                              n_envs=2, eval_every=64, n_eval_episodes=1, torch_threads=2)  # fmt: skip
    config = training.make_config("DualArmTable-v0", timesteps=128, hyperparams=hyper)
    training.train(config, tmp_path / "run", progress=False)
    assert seen == {"train": {2}, "forward": {1}, "predict": {1}}
    assert torch.get_num_threads() == 1
