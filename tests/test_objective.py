"""The training objective and the test splits (issue: learning that fits its score).

* ``reward="score"``: the return orders rollouts as the evaluation's force RMSE orders them, on
  the user's path (``gym.make``, the evaluation's own ``run_episode`` and ``episode_metrics``);
  the ``"dense"`` default does not, which is why the objective exists.
* Episodes that end: a loss of contact (with ``reward="score"``) and a diverged simulation are
  ``terminated``, never ``truncated``, each paying every missing step at its worst; the batched
  env and SB3's adapter end them the same way, and SB3 is told not to bootstrap them.
* The in-distribution split ``"indist"`` draws inside the training ranges from a stream of its
  own; the extrapolation split outside them.
"""

import gymnasium as gym
import numpy as np
import pytest

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym import layout
from dualarm_gym.conditions import CONDITION_PRESETS, CONDITIONS
from dualarm_gym.errors import ConfigError
from dualarm_gym.evaluation.metrics import SETTLE_SECONDS, episode_metrics
from dualarm_gym.evaluation.runner import run_episode
from dualarm_gym.evaluation.stats import rank_correlation
from dualarm_gym.tasks import OBJECTIVES, TASKS

BACKENDS = ("native", "numpy")
ALL = CONDITION_PRESETS["all"]
# one training condition of the FRI robot under the tuned preset, as the learners train on it
TRAINING = dict(gains="tuned", robot="fri", conditions="all", split="train", episode_seconds=3.0)


class _Policy:
    """A perturbed zero action: a constant residual plus seeded Gaussian noise each step."""

    def __init__(self, mean, sigma, seed):
        self.mean, self.sigma, self.rng = np.asarray(mean, np.float32), sigma, np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        noise = self.rng.normal(0.0, self.sigma, self.mean.shape) if self.sigma else 0.0
        return (self.mean + noise).astype(np.float32), state


def _scores(reward, policies, seed=501):
    """(return, force RMSE) of each policy's episode on one training condition."""
    out = []
    for policy in policies:
        env = gym.make("DualArmTable-v0", reward=reward, reward_force="contact", **TRAINING)
        episode = run_episode(policy, env, seed)
        m = episode_metrics(episode.log, episode.diverged, episode.episode_return)
        out.append((episode.episode_return, m["force_rmse"]))
        env.close()
    return np.array(out)


@pytest.mark.slow
def test_the_score_objective_ranks_rollouts_as_the_force_rmse_does():
    """Over 14 perturbed zero actions (constant residuals on the stiff axes, Gaussian noise of
    the sizes PPO explores with), the return of ``reward="score"`` ranks the episodes as minus
    their force RMSE (Spearman >= 0.95, the issue's bar); the dense default ranks them worse."""

    def policies():
        rng = np.random.default_rng(0)
        out = [_Policy(np.zeros(6), s, k) for k, s in enumerate((0.0, 0.05, 0.15, 0.37))]
        return out + [
            _Policy(rng.uniform(-0.4, 0.4, 6), s, 10 + k) for k, s in enumerate([0.0] * 6 + [0.1] * 4)
        ]

    score = _scores("score", policies())
    rho_score = rank_correlation(score[:, 0], -score[:, 1])
    assert rho_score >= 0.95, score
    dense = _scores("dense", policies())
    np.testing.assert_allclose(dense[:, 1], score[:, 1])  # the objective does not change the episode
    rho_dense = rank_correlation(dense[:, 0], -dense[:, 1])
    assert rho_dense < rho_score, (rho_dense, rho_score)
    print(f"Spearman of return and -force RMSE: score {rho_score:.3f}, dense {rho_dense:.3f}")


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_score_return_is_minus_the_sum_of_squared_force_errors_in_the_window(backend):
    """Each step's reward is ``-(F_des - F_contact)²`` [N²] at t > the force ramp and 0 before,
    with no other term: the return is ``-N MSE`` of exactly the samples the metrics keep."""
    env = gym.make("DualArmTable-v0", reward="score", reward_force="contact", backend=backend, **TRAINING)
    env.reset(seed=3)
    errors, rewards, times = [], [], []
    for _ in range(env.unwrapped.max_steps):
        _, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        rewards.append(reward)
        times.append(info["time"])
        errors.append(info["desired_force"] - info["contact_normal_force"])
        assert info["reward_motion"] == 0.0 and info["reward_action"] == 0.0
        assert not terminated
    assert truncated
    times, errors, rewards = np.array(times), np.array(errors), np.array(rewards)
    window = times > SETTLE_SECONDS
    assert TASKS["table"].force_ramp == SETTLE_SECONDS  # the objective's window is the metrics'
    np.testing.assert_array_equal(rewards[~window], 0.0)
    np.testing.assert_allclose(rewards[window], -(errors[window] ** 2), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_lost_contact_terminates_with_every_missing_step_at_its_worst(backend):
    """With no force gain the stylus never reaches the table: 0.25 s into the window the episode
    ends, terminated (not truncated), ``contact_lost`` set, and the step pays the penalty of the
    steps left; the dense objective lets the same episode run to its time limit."""
    kwargs = dict(gains={"kf": 0.0, "kf_i": 0.0}, episode_seconds=3.0, backend=backend)
    env = gym.make("DualArmTable-v0", reward="score", **kwargs)
    env.reset(seed=0)
    u = env.unwrapped
    k = 0
    for k in range(1, u.max_steps + 1):  # noqa: B007  (k is the step that ended the episode)
        _, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        if terminated or truncated:
            break
    assert terminated and not truncated and info["contact_lost"] and not info["diverged"]
    loss_steps = round(0.25 / u.dt)
    assert k == round(SETTLE_SECONDS / u.dt) + loss_steps
    worst = -(1.0 * 4.0 * 20.0**2)  # the force term capped at twice |F_des| = 40 N, in N²
    assert u.step_spec.end_penalty == pytest.approx(worst)
    assert info["reward_end"] == pytest.approx(worst * (u.max_steps - k))
    assert reward == pytest.approx(info["reward_force"] + info["reward_end"])

    dense = gym.make("DualArmTable-v0", **kwargs)
    dense.reset(seed=0)
    for _ in range(dense.unwrapped.max_steps):
        _, _, terminated, truncated, info = dense.step(np.zeros(6, np.float32))
        assert not terminated and not info["contact_lost"]
    assert truncated


def test_the_batched_env_and_sb3s_adapter_end_a_lost_contact_as_terminated():
    """The batched env's terminations are the single env's; SB3's adapter reports the episode
    done without ``TimeLimit.truncated`` (so PPO does not bootstrap its value)."""
    from dualarm_gym.agents.vec_env import BatchedVecEnv

    kwargs = dict(gains={"kf": 0.0, "kf_i": 0.0}, episode_seconds=3.0, reward="score")
    venv = gym.make_vec("DualArmTable-v0", num_envs=2, **kwargs)
    venv.reset(seed=0)
    steps = round((SETTLE_SECONDS + 0.25) / 0.008)
    for _ in range(steps - 1):
        _, _, terminated, truncated, _ = venv.step(np.zeros((2, 6)))
        assert not terminated.any() and not truncated.any()
    _, rewards, terminated, truncated, _ = venv.step(np.zeros((2, 6)))
    assert terminated.all() and not truncated.any()
    single = gym.make("DualArmTable-v0", **kwargs)
    single.reset(seed=0)
    for _ in range(steps):
        _, reward, *_ = single.step(np.zeros(6, np.float32))
    assert rewards[0] == reward
    venv.close()

    sb3 = BatchedVecEnv("DualArmTable-v0", 2, kwargs)
    sb3.seed(0)
    sb3.reset()
    for _ in range(steps):
        _, _, dones, infos = sb3.step(np.zeros((2, 6), np.float32))
    assert dones.all() and not any(info["TimeLimit.truncated"] for info in infos)
    sb3.close()


def test_objectives_and_weights_are_checked():
    with pytest.raises(ConfigError, match="reward.*'dense'.*'score'"):
        gym.make("DualArmTable-v0", reward="metric")
    with pytest.raises(ConfigError, match="reward_weights.force must be a finite number in"):
        gym.make("DualArmTable-v0", reward_weights={"force": 1e308})
    # the objective's own weights are the defaults; given ones replace them by name
    env = gym.make("DualArmTable-v0", reward="score", reward_weights={"motion": 0.5})
    assert env.unwrapped.reward_weights == OBJECTIVES["score"].weights.__class__(1.0, 0.5, 0.0)


@pytest.mark.parametrize("cond", CONDITIONS, ids=lambda c: c.name)
def test_the_in_distribution_split_draws_the_training_part_from_a_stream_of_its_own(cond):
    """``"indist"`` draws inside the training part of every range (never the held-out part), and
    its draws for a seed are not the training split's for that seed."""
    preset = ALL if cond.name in ALL.enabled else CONDITION_PRESETS["insertion"]  # a held part's
    value, fraction = cond.documented, preset.heldout_fraction
    train = cond.parts(value, "train", fraction)
    draws = {}
    for split in ("train", "indist"):
        values = []
        for seed in range(200):
            drawn = preset.draw(split, np.random.default_rng(seed))
            values.append(np.ravel(drawn[cond.name]))
        draws[split] = np.array(values)
    if cond.scale == "integer":
        assert set(draws["indist"].ravel()) <= set(train)
    else:
        ((a, b),) = train
        assert np.all((draws["indist"] >= a) & (draws["indist"] < b))
    if len(train) > 1 or cond.scale != "integer":  # a single training value cannot differ
        assert not np.array_equal(draws["indist"], draws["train"])


def test_the_in_distribution_split_reaches_the_env_and_differs_from_training():
    """``gym.make(..., split="indist")`` reports conditions inside the training part and not the
    ones the same seed gives on ``"train"``; ``"heldout"`` reports them outside it."""
    got = {}
    for split in ("train", "indist", "heldout"):
        env = gym.make("DualArmTable-v0", conditions="all", split=split, robot="fri")
        got[split] = env.reset(seed=7)[1]["conditions"]
        env.close()
    scalars = [c for c in CONDITIONS if c.name in ALL.enabled and c.scale != "integer" and c.size == 1]
    assert len(scalars) >= 5  # the preset's continuous scalar conditions, the clearance not among them
    for cond in scalars:
        ((a, b),) = cond.parts(cond.documented, "train", ALL.heldout_fraction)
        assert a <= got["indist"][cond.name] < b
        assert not a <= got["heldout"][cond.name] < b
        assert got["indist"][cond.name] != got["train"][cond.name]


def test_the_step_outputs_carry_the_ending():
    assert layout.OUT["contact_lost"].stop - layout.OUT["contact_lost"].start == 1
    assert "DAG_IN_CONTACT_FORCE" in layout.c_header()


def test_the_rank_correlation_is_spearmans():
    """Worked by hand: ranks with a tie averaged, Pearson's correlation of the ranks."""
    assert rank_correlation([1, 2, 3], [10, 20, 30]) == pytest.approx(1.0)
    assert rank_correlation([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    # ranks (1, 2.5, 2.5, 4) and (1, 3, 2, 4): 4.5 / sqrt(4.5 * 5)
    assert rank_correlation([1, 2, 2, 3], [1, 3, 2, 4]) == pytest.approx(4.5 / np.sqrt(22.5))
