"""RMA: a teacher that is told the drawn conditions, and a student that infers them from its
history (dualarm_gym.agents.adaptation), trained, resumed, loaded and evaluated by the user's path."""

import json
import shutil

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import adaptation, training  # noqa: E402
from dualarm_gym.envs import DualArmEnv  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.evaluation.runner import run_episode  # noqa: E402
from dualarm_gym.experiments.heldout import HELDOUT_ENV  # noqa: E402

# the held-out table's episodes, 1.5 s long (contact from 0.5 s on), on the training split
ENV_KWARGS = {**HELDOUT_ENV, "jacobian": "JR", "split": "train", "episode_seconds": 1.5}
STEPS = 188  # per episode at 125 Hz
TINY = dict(n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=256, keep_checkpoints=2,
            eval_every=128, n_eval_episodes=1, n_envs=2, privileged="teacher")  # fmt: skip


@pytest.fixture(scope="module")
def teacher_and_student(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rma")
    hyper = _hyperparams_file(folder, "teacher.yml", 1.5, env_kwargs=ENV_KWARGS, **TINY)
    config = training.make_config("DualArmTable-v0", timesteps=256, hyperparams=hyper)
    training.train(config, folder / "teacher", progress=False)
    adaptation.train_student(folder / "teacher", folder / "student", iterations=2, n_envs=2, epochs=2,
                             progress=False)  # fmt: skip
    return folder / "teacher", folder / "student"


def test_the_teacher_acts_on_the_conditions_and_is_not_a_robot_s_policy(teacher_and_student):
    from stable_baselines3 import PPO

    teacher, _ = teacher_and_student
    model = PPO.load(teacher / "model.zip")
    n = model.policy.n_private
    obs = torch.zeros((4, model.observation_space.shape[0]))
    other = obs.clone()
    other[:, -n:] = 1.0
    with torch.no_grad():
        a, _, _ = model.policy.forward(obs, deterministic=True)
        b, _, _ = model.policy.forward(other, deterministic=True)
    assert not torch.allclose(a, b)  # its policy reads them, through its encoder
    with pytest.raises(DualArmError, match="is an RMA teacher"):
        agents.load(teacher)


def test_the_student_acts_as_its_teacher_given_the_teacher_s_z(teacher_and_student):
    """With phi replaced by the true encoding, the student's action is SB3's own deterministic
    action of the teacher on the observation that carries the conditions."""
    teacher, student_dir = teacher_and_student
    student = agents.load(student_dir)
    assert isinstance(student, adaptation.StudentAgent)
    env = DualArmEnv(task="table", **ENV_KWARGS)
    obs, info = env.reset(seed=5)
    from dualarm_gym.conditions import Conditions

    full = np.concatenate([obs, Conditions.parse("all").features(info["conditions"])]).astype(np.float32)
    z = student.true_z(student.normalize(full[None]))

    class Told(torch.nn.Module):  # phi that knows the answer
        def forward(self, window):
            return torch.as_tensor(z).expand(window.shape[0], -1)

    student.module = Told()
    action, _ = student.predict(obs)
    expected, _ = student.model.predict(student.vec_normalize.normalize_obs(full), deterministic=True)
    np.testing.assert_allclose(action, expected, rtol=1e-6, atol=1e-7)
    env.close()


def test_the_student_tells_apart_two_pasts_that_end_in_the_same_observation(teacher_and_student):
    student = agents.load(teacher_and_student[1])
    env = DualArmEnv(task="table", **{**ENV_KWARGS, "split": "heldout"})
    pasts = []
    for seed in (1, 2):  # two conditions, two histories
        obs, _ = env.reset(seed=seed)
        seen = [obs]
        for _ in range(10):
            obs, *_ = env.step(np.zeros(6, np.float32))
            seen.append(obs)
        pasts.append(seen)
    last = pasts[0][-1]
    actions = []
    for seen in pasts:
        state, start = None, np.ones(1, bool)
        for obs in seen[:-1] + [last]:  # the same final observation
            action, state = student.predict(obs, state=state, episode_start=start)
            start = np.zeros(1, bool)
        actions.append(action)
    assert not np.allclose(actions[0], actions[1])  # a memoryless policy gives one action here
    fresh, _ = student.predict(last, state=state, episode_start=np.ones(1, bool))
    again, _ = student.predict(last)
    np.testing.assert_array_equal(fresh, again)  # an episode start forgets the past
    a, b = run_episode(student, env, seed=3), run_episode(student, env, seed=3)
    np.testing.assert_array_equal(a.log, b.log)
    env.close()


def test_the_window_holds_the_last_observations_and_the_actions_taken_before_them(teacher_and_student):
    student = agents.load(teacher_and_student[1])
    env = DualArmEnv(task="table", **ENV_KWARGS)
    obs, _ = env.reset(seed=6)
    state, start, seen, actions = None, np.ones(1, bool), [], [np.zeros(6, np.float32)]
    for _ in range(5):
        action, state = student.predict(obs, state=state, episode_start=start)
        start = np.zeros(1, bool)
        seen.append(obs)
        actions.append(action)
        obs, *_ = env.step(action)
    stats = student.vec_normalize.obs_rms  # the teacher's normaliser, by hand: clipped z-scores
    n = student.n_obs
    for k in range(1, 6):  # the newest last; row -k: observation 5 - k and the action before it
        x = np.clip((seen[-k] - stats.mean[:n]) / np.sqrt(stats.var[:n] + 1e-8), -10, 10)
        np.testing.assert_allclose(state.window[0, -k, :n], x, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(state.window[0, -k, n:], actions[-k - 1])
    assert not state.window[0, : adaptation.HISTORY - 5].any()  # zeros before the episode's start
    env.close()


def test_the_module_fit_recovers_a_known_map():
    rng = np.random.default_rng(0)
    module = adaptation.AdaptationModule(5, 2, 3, history=32, width=16)
    windows = rng.normal(size=(4000, 32, 7)).astype(np.float32)
    w = rng.normal(size=(7, 3)) * 0.5
    # z from the window's mean over its last 16 steps, a map the convolutions can express
    targets = np.tanh(windows[:, -16:].mean(axis=1) @ w * 4).astype(np.float32)
    before = float(np.mean(targets**2))
    loss, held_out = adaptation._fit(module, windows, targets, epochs=60, seed=0, n_envs=10)
    assert loss < 0.05 * before and held_out < 0.05 * before


def test_the_fit_stops_where_its_held_out_episodes_say():
    """z unrelated to the windows: fitting learns only noise, so the weights kept are those of the
    epoch that does best on the held-out episodes, which is no worse than the best epoch seen."""
    rng = np.random.default_rng(1)
    windows = rng.normal(size=(2000, 32, 7)).astype(np.float32)
    targets = rng.uniform(-1, 1, size=(2000, 3)).astype(np.float32)
    held = np.arange(2000) % 10 >= 8
    errors = []
    for epochs in range(1, 6):  # the same start and the same first epochs, then more of them
        torch.manual_seed(0)
        module = adaptation.AdaptationModule(5, 2, 3, history=32, width=16)
        _, held_out = adaptation._fit(module, windows, targets, epochs=epochs, seed=0, n_envs=10)
        assert held_out == pytest.approx(adaptation._error(module, windows[held], targets[held]), rel=1e-6)
        errors.append(held_out)
    assert errors == sorted(errors, reverse=True)  # more epochs: as good or better on them


def test_an_interrupted_student_resumes_to_the_same_module(teacher_and_student, tmp_path):
    teacher, student_dir = teacher_and_student
    adaptation.train_student(teacher, tmp_path / "s", iterations=1, n_envs=2, epochs=2, progress=False)
    adaptation.train_student(teacher, tmp_path / "s", iterations=2, n_envs=2, epochs=2, progress=False)
    ours = torch.load(tmp_path / "s" / adaptation.MODULE_FILE, weights_only=True)["state_dict"]
    whole = torch.load(student_dir / adaptation.MODULE_FILE, weights_only=True)["state_dict"]
    for key in whole:
        torch.testing.assert_close(ours[key], whole[key], rtol=0, atol=0)
    record = json.loads((tmp_path / "s" / "config.json").read_text())
    assert [r["acted_with"] for r in record["rollouts"]] == ["true z", "estimated z"]
    meta = json.loads((student_dir / "agent.json").read_text())
    assert meta["algo"] == "RMA" and meta["student_env_steps"] == 2 * 2 * STEPS
    with pytest.raises(DualArmError, match="holds a student of other settings"):
        adaptation.train_student(teacher, tmp_path / "s", iterations=2, n_envs=2, epochs=3, progress=False)
    shutil.rmtree(tmp_path / "s")
    with pytest.raises(DualArmError, match="is not an RMA teacher"):
        adaptation.train_student(_plain_run(tmp_path), tmp_path / "t", iterations=1, n_envs=2, progress=False)


def _plain_run(tmp_path):
    hyper = _hyperparams_file(
        tmp_path, "plain.yml", 1.5, env_kwargs=ENV_KWARGS, **{**TINY, "privileged": "none"}
    )
    config = training.make_config("DualArmTable-v0", timesteps=128, hyperparams=hyper)
    training.train(config, tmp_path / "plain", progress=False)
    return tmp_path / "plain"


def test_the_student_is_a_heldout_row_with_its_card(teacher_and_student, tmp_path):
    from dualarm_gym.evaluation.metrics import episode_metrics
    from dualarm_gym.experiments import heldout

    folder = tmp_path / "rows" / "table_JR_best_rma"
    shutil.copytree(teacher_and_student[1], folder)
    env = {**HELDOUT_ENV, "episode_seconds": 1.5}
    report = heldout.heldout(tmp_path / "out", tmp_path / "rows", [1000, 1001], ["table"], workers=1,
                             n_resamples=200, env=env)  # fmt: skip
    case = report["cases"]["table JR"]
    meta = json.loads((folder / "agent.json").read_text())
    assert case["budgets"]["rma_best"]["env_steps"] == meta["num_timesteps"] == 256 + 2 * 2 * STEPS
    assert case["budgets"]["rma_best"]["wall_seconds"] == meta["wall_seconds"] > 0
    student = agents.load(folder)
    e = DualArmEnv(task="table", **{**ENV_KWARGS, "split": "heldout"})
    for got in case["per_seed"]["rma_best"]:  # the evaluation ran the student on the held-out episodes
        ep = run_episode(student, e, got["seed"])
        assert got["force_rmse"] == pytest.approx(
            episode_metrics(ep.log, ep.diverged, ep.episode_return)["force_rmse"], rel=1e-12
        )
    (card,) = heldout.write_model_cards(report)
    text = card.read_text()
    assert card == folder / "README.md" and "RMA student" in text and "Held-out evaluation (2 seeds" in text
    assert "python -m dualarm_gym.agents.adaptation --teacher runs/teacher" in text
