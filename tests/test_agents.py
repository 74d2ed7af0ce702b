"""Agents (analytic and residual PPO), loading, evaluation metrics and statistics."""

from __future__ import annotations

import json
import math
import shutil

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.cli import evaluate as cli  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation import stats  # noqa: E402

PRETRAINED = agents.PRETRAINED_DIR
NAMES = ("table_JR", "table_JR_prime")


class _RecordActions(gym.Wrapper):
    def __init__(self, env):
        super().__init__(env)
        self.actions = []

    def step(self, action):
        self.actions.append(np.array(action))
        return self.env.step(action)


def _vec_env(seed: int, **kwargs):
    recorder = _RecordActions(gym.make("DualArmTable-v0", **kwargs))
    venv = DummyVecEnv([lambda: Monitor(recorder)])
    venv.seed(seed)
    return venv, recorder


# -- analytic agent --------------------------------------------------------------------------


def test_analytic_agent_predicts_zeros_for_one_obs_and_batches():
    agent = agents.AnalyticAgent()
    action, state = agent.predict(np.ones(50, dtype=np.float32))
    assert action.shape == (6,) and action.dtype == np.float32 and not action.any() and state is None
    batch, _ = agent.predict(np.ones((3, 50)), state="s", episode_start=np.ones(3, bool))
    assert batch.shape == (3, 6) and not batch.any()
    with pytest.raises(DualArmError, match=r"shape"):
        agent.predict(np.ones((2, 2, 2)))
    with pytest.raises(DualArmError, match="action_dim"):
        agents.AnalyticAgent(0)


def test_analytic_agent_under_evaluate_policy_is_the_zero_residual():
    venv, recorder = _vec_env(7, episode_seconds=0.4)
    rewards, lengths = evaluate_policy(
        agents.AnalyticAgent(), venv, n_eval_episodes=1, return_episode_rewards=True
    )
    venv.close()
    assert lengths == [50] and len(recorder.actions) >= 50
    assert not np.any(recorder.actions[:50]), "evaluate_policy must pass the zero residual to the env"

    env = gym.make("DualArmTable-v0", episode_seconds=0.4)
    env.reset(seed=7)
    manual = sum(env.step(np.zeros(6, np.float32))[1] for _ in range(50))
    assert rewards[0] == pytest.approx(manual, rel=1e-6)


# -- residual PPO agent ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def pretrained():
    return {name: agents.load(PRETRAINED / name) for name in NAMES}


def test_pretrained_policies_record_their_env(pretrained):
    for name, agent in pretrained.items():
        assert isinstance(agent, agents.ResidualPPOAgent)
        assert agent.env_id == "DualArmTable-v0"
        jac = name.removeprefix("table_")
        assert agent.env_kwargs == {
            "jacobian": jac,
            "gains": "paper",
            "control_hz": 125,
            "episode_seconds": 10,
            "reward_weights": {"force": 1.0, "motion": 4.0, "action": 0.01},
        }
        size = sum(p.stat().st_size for p in (PRETRAINED / name).iterdir())
        assert size < 3e6, f"{name} is {size / 1e6:.1f} MB"


def test_residual_agent_normalises_inside_predict(pretrained):
    agent = pretrained["table_JR_prime"]
    env = gym.make(agent.env_id, **agent.env_kwargs)
    obs = np.stack([env.reset(seed=s)[0] for s in (1, 2)] + [env.step(np.zeros(6))[0]])
    expected, _ = agent.model.predict(agent.vec_normalize.normalize_obs(obs), deterministic=True)
    raw, _ = agent.model.predict(obs, deterministic=True)
    batch, _ = agent.predict(obs)
    np.testing.assert_array_equal(batch, expected)
    assert not np.allclose(batch, raw), "normalisation must change what the policy sees"
    for single_obs, row in zip(obs, batch, strict=True):
        single, _ = agent.predict(single_obs)
        assert single.shape == (6,)
        np.testing.assert_allclose(single, row, atol=1e-6)
    assert np.all(np.abs(batch) <= 1)


def test_residual_agent_under_evaluate_policy(pretrained):
    venv, recorder = _vec_env(11, jacobian="JR_prime", episode_seconds=0.4)
    mean, _ = evaluate_policy(pretrained["table_JR_prime"], venv, n_eval_episodes=1)
    venv.close()
    assert math.isfinite(mean) and np.any(recorder.actions), "the residual policy should act"


# -- loading errors --------------------------------------------------------------------------


def test_load_missing_path(tmp_path):
    with pytest.raises(DualArmError, match="does not exist"):
        agents.load(tmp_path / "nope")


def test_load_folder_without_model(tmp_path):
    with pytest.raises(DualArmError, match="holds no model.zip"):
        agents.load(tmp_path)
    shutil.copytree(PRETRAINED / "table_JR", tmp_path / "best")
    with pytest.raises(DualArmError, match=r"folders below it that hold one: \['best'\]"):
        agents.load(tmp_path)


def test_load_corrupt_files(tmp_path):
    folder = tmp_path / "agent"
    shutil.copytree(PRETRAINED / "table_JR", folder)
    (folder / "model.zip").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(DualArmError, match="cannot read model .*corrupt"):
        agents.load(folder / "model.zip")
    (folder / "vecnormalize.pkl").write_bytes(b"junk")
    with pytest.raises(DualArmError, match="cannot read VecNormalize statistics"):
        agents.load(folder)
    (folder / "vecnormalize.pkl").unlink()
    with pytest.raises(DualArmError, match="has no vecnormalize.pkl next to it"):
        agents.load(folder)
    (folder / "notes.txt").write_text("x")
    with pytest.raises(DualArmError, match="expected a run folder or a model .zip"):
        agents.load(folder / "notes.txt")


# -- evaluation: dualarm-eval --agent --------------------------------------------------------


def _agent_eval_argv(out, *extra):
    return ["--agent", str(PRETRAINED / NAMES[0]), "--agent", str(PRETRAINED / NAMES[1]), "--seeds", "2",
            "--seed-start", "1000", "--episode-seconds", "1.6", "--out", str(out), *extra]  # fmt: skip


def test_agent_cli_prints_one_table_of_analytic_and_learned_rows_on_the_same_seeds(tmp_path, capsys):
    assert cli.main([*_agent_eval_argv(tmp_path / "a"), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    table = [line for line in out.splitlines() if line.startswith("|")]
    assert sum(line.startswith("| agent ") for line in table) == 1, out
    labels = [line.split("|")[1].strip() for line in table[2:]]
    assert labels == ["analytic JR", "analytic JR_prime", "residual JR (table_JR)",
                      "residual JR_prime (table_JR_prime)"]  # fmt: skip
    assert "force RMSE reduction" in out and "of the JR_prime-vs-JR force-RMSE gap" in out

    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["seeds"] == [1000, 1001]
    for a in report["agents"]:
        assert [e["seed"] for e in a["episodes"]] == [1000, 1001]
        assert a["env_kwargs"]["episode_seconds"] == 1.6 and a["env_kwargs"]["gains"] == "paper"
        assert all(e["steps"] == 200 for e in a["episodes"])  # 1.6 s at the agents' 125 Hz
    by_label = {a["label"]: a for a in report["agents"]}
    analytic, learned = by_label["analytic JR_prime"], by_label["residual JR_prime (table_JR_prime)"]
    # the same seeds draw the same friction for every agent; the policy changes the outcome
    assert [e["friction"] for e in analytic["episodes"]] == [e["friction"] for e in learned["episodes"]]
    assert analytic["summary"]["force_rmse"]["mean"] != learned["summary"]["force_rmse"]["mean"]
    assert {c["baseline"] for c in report["comparisons"]} == {"analytic JR", "analytic JR_prime"}
    assert (tmp_path / "a" / "metrics.png").read_bytes()[:4] == b"\x89PNG"

    # resumable: a rerun reuses every episode file; a process pool gives the same report
    stamp = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "a" / "episodes").glob("*.npz")}
    assert len(stamp) == 8
    cli.main([*_agent_eval_argv(tmp_path / "a"), "--workers", "1"])
    assert stamp == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "a" / "episodes").glob("*.npz")}
    cli.main([*_agent_eval_argv(tmp_path / "b"), "--workers", "2"])
    again = json.loads((tmp_path / "b" / "report.json").read_text())
    assert again["agents"] == report["agents"] and again["comparisons"] == report["comparisons"]
    assert capsys.readouterr().out.count("| agent ") == 2


def test_train_evaluate_is_an_alias_of_the_agent_cli(tmp_path, capsys):
    from dualarm_gym.train import evaluate as alias

    cli.main([*_agent_eval_argv(tmp_path / "new"), "--workers", "1"])
    new = capsys.readouterr().out
    alias.main([str(PRETRAINED / n) for n in NAMES] + ["--seeds", "2", "--seed-start", "1000",
               "--episode-seconds", "1.6", "--out", str(tmp_path / "old"), "--workers", "1"])  # fmt: skip
    old = capsys.readouterr().out
    assert old.replace(str(tmp_path / "old"), "OUT") == new.replace(str(tmp_path / "new"), "OUT")


def test_agent_cli_argument_errors(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main([*_agent_eval_argv(tmp_path), "--tasks", "cabinet"])
    assert "apply to the J_R/J'_R comparison" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--agent", str(tmp_path / "nope"), "--out", str(tmp_path)])
    assert "does not exist" in capsys.readouterr().err


# -- statistics ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("df", "t"), [(1, 12.706), (9, 2.262), (30, 2.042), (60, 2.000), (120, 1.980), (10**6, 1.960)]
)
def test_t_critical_values(df, t):
    assert stats.t_critical_95(df) == pytest.approx(t, abs=1.5e-3)


def test_mean_ci_and_bootstrap():
    mean, lo, hi = stats.mean_ci([1.0, 2.0, 3.0, 4.0])
    half = 3.182 * np.std([1, 2, 3, 4], ddof=1) / 2
    assert (mean, lo, hi) == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    rng = np.random.default_rng(1)
    a, b = rng.normal(10, 1, 30), rng.normal(8, 1, 30)

    def reduction(x, y):
        return 1 - np.mean(y) / np.mean(x)

    first = stats.bootstrap_ci(reduction, [a, b], n_resamples=500, seed=0)
    assert first == stats.bootstrap_ci(reduction, [a, b], n_resamples=500, seed=0)
    assert first[1] < first[0] < first[2] and first[1] > 0
