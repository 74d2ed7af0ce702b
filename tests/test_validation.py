"""Silently wrong inputs are errors where they enter: the training YAML's values, the run's
arguments and the agents' observations. Each message names the value and what is allowed; numpy
scalars are accepted wherever a Python number is."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402


def _yaml(tmp_path, **changes):
    """The shipped Table entry with ``changes`` (a value ``...`` removes the key)."""
    table = yaml.safe_load(training.DEFAULT_HYPERPARAMS.read_text())
    entry = table["DualArmTable-v0"]
    for key, value in changes.items():
        if value is ...:
            del entry[key]
        else:
            entry[key] = value
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))
    return path


# -- the training YAML ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("norm_obs", "false", r"norm_obs must be true or false.*got 'false' \(a string"),
        ("norm_reward", 1, r"norm_reward must be true or false.*got 1"),
        ("learning_rate", -3e-4, r"learning_rate must be > 0, got -0.0003"),
        ("learning_rate", 0.0, r"learning_rate must be > 0, got 0.0"),
        ("learning_rate", "3e-4", r"learning_rate must be a finite number, got '3e-4'.*3\.0e-4"),
        ("clip_range", -0.2, r"clip_range must be > 0, got -0.2"),
        ("max_grad_norm", 0.0, r"max_grad_norm must be > 0"),
        ("vf_coef", -0.5, r"vf_coef must be > 0"),
        ("ent_coef", -0.01, r"ent_coef must be >= 0"),
        ("clip_obs", -10.0, r"clip_obs must be > 0"),
        ("batch_size", 1, r"batch_size must be an int >= 2, got 1"),
        ("n_steps", 64.0, r"n_steps must be a positive int, got 64.0"),
        ("net_arch", 64, r"net_arch must be a list of positive ints, got 64"),
        ("net_arch", [64, 0], r"net_arch must be a list of positive ints, got \[64, 0\]"),
        ("activation", "Tanh", r"unknown activation 'Tanh'; valid choices: \['relu', 'tanh'\]"),
    ],
)
def test_bad_hyperparameter_values_name_the_value_and_what_is_allowed(tmp_path, key, value, message):
    with pytest.raises(DualArmError, match=message):
        training.make_config("DualArmTable-v0", hyperparams=_yaml(tmp_path, **{key: value}))


def test_unknown_and_missing_keys_and_entries_that_are_no_mapping(tmp_path):
    with pytest.raises(DualArmError, match=r"unknown hyperparameter\(s\) \['clip_rnage'\]"):
        training.make_config("DualArmTable-v0", hyperparams=_yaml(tmp_path, clip_rnage=0.2))
    with pytest.raises(DualArmError, match=r"missing hyperparameter\(s\) \['clip_range'\]"):
        training.make_config("DualArmTable-v0", hyperparams=_yaml(tmp_path, clip_range=...))
    with pytest.raises(DualArmError, match=r"jacobain"):
        training.make_config("DualArmTable-v0", hyperparams=_yaml(tmp_path, env_kwargs={"jacobain": "JR"}))
    bad = tmp_path / "list.yml"
    bad.write_text("DualArmTable-v0: [1, 2]\n")
    with pytest.raises(DualArmError, match=r"list.yml.*DualArmTable-v0 must be a mapping of hyperparameters"):
        training.make_config("DualArmTable-v0", hyperparams=bad)


def test_numpy_scalars_are_accepted_and_recorded_as_plain_numbers(tmp_path):
    config = training.make_config(
        "DualArmTable-v0",
        control_hz=np.int64(250),
        episode_seconds=np.float32(2.0),
        seed=np.int64(3),
        timesteps=np.int64(4096),
        n_envs=np.int64(2),
    )
    assert config.seed == 3 and config.total_timesteps == 4096 and config.n_envs == 2
    data = json.loads(json.dumps(config.to_dict()))  # config.json must be writable
    assert data["env_kwargs"]["control_hz"] == 250 and data["env_kwargs"]["episode_seconds"] == 2.0
    ppo = config.ppo.to_dict()
    ppo.update(n_steps=np.int64(64), learning_rate=np.float32(1e-3), norm_obs=np.bool_(False),
               net_arch=[np.int64(32), np.int64(32)])  # fmt: skip
    settings = training.PPOSettings.from_dict(ppo)
    assert settings.n_steps == 64 and type(settings.n_steps) is int
    assert settings.norm_obs is False and settings.net_arch == (32, 32)
    assert type(settings.learning_rate) is float
    json.dumps(settings.to_dict())
    assert agents.AnalyticAgent(np.int64(6)).action_dim == 6


@pytest.mark.parametrize("bad", [np.float64(3.5), True, "3"])
def test_non_integer_run_arguments_are_errors(bad):
    with pytest.raises(DualArmError, match=re.escape(f"timesteps must be a positive int, got {bad!r}")):
        training.make_config("DualArmTable-v0", timesteps=bad)


# -- predict ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def residual():
    return agents.load(agents.PRETRAINED_DIR / "table_JR")


BAD_OBS = {
    "one number": (np.ones(1), r"shape \(1,\)"),
    "a column": (np.ones((50, 1)), r"shape \(50, 1\)"),
    "a 3-d batch": (np.ones((2, 2, 50)), r"shape \(2, 2, 50\)"),
    "nan": (np.r_[np.ones(10), np.nan, np.ones(39)], r"non-finite.*index 10"),
    "inf in a batch": (np.where(np.arange(100).reshape(2, 50) == 57, np.inf, 1.0), r"non-finite.*\(1, 7\)"),
    "text": (["a"] * 50, r"numbers"),
}


@pytest.mark.parametrize("name", list(BAD_OBS))
@pytest.mark.parametrize("which", ["analytic", "residual"])
def test_predict_rejects_observations_that_no_env_gives(residual, which, name):
    agent = agents.AnalyticAgent() if which == "analytic" else residual
    obs, message = BAD_OBS[name]
    with pytest.raises(DualArmError, match=message):
        agent.predict(obs)


@pytest.mark.parametrize("which", ["analytic", "residual"])
def test_predict_accepts_what_the_envs_give(residual, which):
    agent = agents.AnalyticAgent() if which == "analytic" else residual
    one, _ = agent.predict(np.zeros(50, np.float32))
    batch, _ = agent.predict([[0.0] * 50] * 3)
    assert one.shape == (6,) and batch.shape == (3, 6)
    if which == "analytic":  # the mobile-base envs' observation, and a declared size
        assert agent.predict(np.zeros(62))[0].shape == (6,)
        assert agents.AnalyticAgent(obs_dim=4).predict(np.zeros(4))[0].shape == (6,)
        with pytest.raises(DualArmError, match=r"obs_dim 4"):
            agents.AnalyticAgent(obs_dim=4).predict(np.zeros(50))
    else:
        with pytest.raises(DualArmError, match=r"obs_dim 50"):
            agent.predict(np.zeros(62))


def test_the_evaluation_takes_numpy_numbers(tmp_path):
    from dualarm_gym.experiments import agents as agent_comparison
    from dualarm_gym.experiments import comparison

    summary = comparison.evaluate(
        tmp_path, tasks=("table",), jacobians=("JR",), rates=(np.int64(250),), gains=("paper",),
        seeds=np.arange(1), duration=np.float32(1.5), settle_seconds=np.float64(1.0), workers=1,
        progress=False,
    )  # fmt: skip
    assert summary["cases"]["table_paper_JR_250hz"]["seeds"] == 1
    contenders = agent_comparison.agent_contenders(
        [agents.PRETRAINED_DIR / "table_JR"], episode_seconds=np.float32(2)
    )
    assert {type(c.env_kwargs["episode_seconds"]) for g in contenders for c in g} == {float}
