"""Model selection over training seeds (``python -m dualarm_gym.experiments.select``), on three
tiny real runs: the shipped folder is the seed whose ``best/`` scored highest on the common
validation episodes, loadable by ``agents.load``, and every seed is reported."""

import json

import numpy as np
import pytest
from conftest import _hyperparams_file

pytest.importorskip("stable_baselines3")

from dualarm_gym import agents  # noqa: E402
from dualarm_gym.agents import training  # noqa: E402
from dualarm_gym.errors import DualArmError  # noqa: E402
from dualarm_gym.experiments import select  # noqa: E402

TINY = dict(n_steps=64, batch_size=64, n_epochs=2, checkpoint_every=256, keep_checkpoints=2,
            eval_every=128, n_eval_episodes=2, n_envs=2, zero_init=True, fixed_eval_seeds=True,
            log_std_init=-1.0, learning_rate=3e-3)  # fmt: skip


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("select")
    hyper = _hyperparams_file(folder, "select.yml", 0.4, **TINY)
    out = []
    for seed in (0, 1, 2):
        config = training.make_config("DualArmTable-v0", timesteps=384, hyperparams=hyper, seed=seed)
        training.train(config, folder / f"s{seed}", progress=False)
        out.append(folder / f"s{seed}")
    return out


def test_the_seed_with_the_best_validation_is_shipped(runs, tmp_path):
    record = select.select(runs, tmp_path / "shipped")
    bests = {json.loads((r / "config.json").read_text())["seed"]: select.run_record(r)["best"] for r in runs}
    assert record["selected_seed"] == max(bests, key=bests.get)
    # every run validated on the same episodes: the zero action scores the same in each
    zeros = [r["zero_action"] for r in record["runs"]]
    assert zeros == [zeros[0]] * 3
    # each best/ is at least the zero action (it is a candidate)
    assert all(r["best"] >= r["zero_action"] for r in record["runs"])
    shipped = tmp_path / "shipped"
    chosen = runs[
        [json.loads((r / "config.json").read_text())["seed"] for r in runs].index(record["selected_seed"])
    ]
    assert (shipped / "model.zip").read_bytes() == (chosen / "best" / "model.zip").read_bytes()
    assert json.loads((shipped / "selection.json").read_text()) == json.loads(json.dumps(record))
    agent = agents.load(shipped)
    obs = np.zeros(50, np.float32)
    assert agent.predict(obs, deterministic=True)[0].shape == (6,)
    # a second selection replaces the folder whole
    select.select(runs, shipped)
    assert sorted(p.name for p in shipped.iterdir()) == sorted(
        ["model.zip", "vecnormalize.pkl", "agent.json", "config.json", "selection.json"]
    )


def test_selection_refuses_what_it_cannot_compare(runs, tmp_path):
    with pytest.raises(DualArmError, match="at least 3 training seeds"):
        select.select(runs[:2], tmp_path / "x")
    with pytest.raises(DualArmError, match="repeat a training seed"):
        select.select([runs[0], runs[0], runs[1]], tmp_path / "x")
    other = tmp_path / "other"
    hyper = _hyperparams_file(tmp_path, "other.yml", 0.4, **{**TINY, "zero_init": False})
    config = training.make_config("DualArmTable-v0", timesteps=128, hyperparams=hyper, seed=5)
    training.train(config, other, progress=False)
    with pytest.raises(DualArmError, match="zero_init and fixed_eval_seeds"):
        select.select([*runs[:2], other], tmp_path / "x")
    assert not (tmp_path / "x").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.md").write_text("my own")
    with pytest.raises(DualArmError, match="not an earlier selection"):
        select.select(runs, mine)
    assert (mine / "notes.md").read_text() == "my own"


@pytest.fixture(scope="module")
def searches(tmp_path_factory):
    """Three tiny policy searches of one setting, seeds 0-2 (1.6 s episodes, 2 generations)."""
    pytest.importorskip("cma")
    from dualarm_gym.experiments import policy_search

    folder = tmp_path_factory.mktemp("searches")
    small = dict(popsize=4, episodes_per_generation=2, validation_episodes=2, progress=False)
    files = []
    for seed in (0, 1, 2):
        path = folder / f"s{seed}.json"
        policy_search.search(
            "DualArmTable-v0", {"episode_seconds": 1.6}, path, 2 * 4 * 2 * 200, seed=seed, **small
        )
        files.append(path)
    return files


def test_the_search_seed_with_the_best_validated_choice_is_shipped(searches, tmp_path):
    """Each record's own choice, read off its validation returns, against the selection's; the
    shipped file is the chosen record plus the selection, and acts as that record's schedule."""
    from dualarm_gym.agents.schedule import load_schedule

    docs = [json.loads(p.read_text()) for p in searches]
    chosen = [d["search"]["validation"]["returns"][d["search"]["selected_index"]] for d in docs]
    zeros = [d["search"]["validation"]["returns"][0] for d in docs]
    assert zeros == [zeros[0]] * 3  # the same validation episodes for every seed
    out = tmp_path / "shipped.json"
    assert select.main([*map(str, searches), "--out", str(out)]) == 0
    shipped = json.loads(out.read_text())
    record = shipped.pop("selection")
    best = int(np.argmax(chosen))
    assert record["selected_seed"] == best and shipped == docs[best]
    assert [r["best"] for r in record["runs"]] == chosen
    import hashlib

    assert [r["sha256"] for r in record["runs"]] == [
        hashlib.sha256(p.read_bytes()).hexdigest() for p in searches
    ]
    np.testing.assert_array_equal(load_schedule(out).params, load_schedule(searches[best]).params)
    select.select_search(searches, out)  # an earlier selection is replaced


def test_the_search_selection_refuses_what_it_cannot_compare(searches, tmp_path):
    from dualarm_gym.experiments import policy_search

    with pytest.raises(DualArmError, match="at least 3 training seeds"):
        select.select_search(searches[:2], tmp_path / "x.json")
    with pytest.raises(DualArmError, match="repeat a training seed"):
        select.select_search([searches[0], searches[0], searches[1]], tmp_path / "x.json")
    other = tmp_path / "other.json"
    small = dict(popsize=3, episodes_per_generation=2, validation_episodes=2, seed=5, progress=False)
    policy_search.search("DualArmTable-v0", {"episode_seconds": 1.6}, other, 3 * 2 * 2 * 200, **small)
    with pytest.raises(DualArmError, match=r"searched otherwise .*'budget_steps', 'popsize'"):
        select.select_search([*searches[:2], other], tmp_path / "x.json")
    fallback = tmp_path / "fb.json"
    fallback.write_text(json.dumps({**json.loads(searches[2].read_text()), "fallback": {}}))
    with pytest.raises(DualArmError, match="has a fallback already"):
        select.select_search([*searches[:2], fallback], tmp_path / "x.json")
    mine = tmp_path / "mine.json"
    mine.write_text("{}")
    with pytest.raises(DualArmError, match="not an earlier selection"):
        select.select_search(searches, mine)
    assert mine.read_text() == "{}" and not (tmp_path / "x.json").exists()
    with pytest.raises(SystemExit):
        select.main([str(searches[0]), str(tmp_path), str(searches[1]), "--out", str(tmp_path / "y")])


def _episode_return(agent, env_id, env_kwargs, seed):
    """One episode of ``agent`` in ``gym.make``, its summed reward (the user's path)."""
    import gymnasium as gym

    env = gym.make(env_id, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action, _ = agent.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total, done = total + float(reward), terminated or truncated
    env.close()
    return total


def test_the_paired_choice_ships_the_seed_that_loses_least_to_the_zero_action(searches, tmp_path, capsys):
    """A seed whose own validation return is the best but whose schedule loses to the zero action
    is shipped by the default rule and not by ``--paired-episodes``; the paired numbers recorded
    are those of the schedules run in ``gym.make`` on the fresh validation seeds."""
    from dualarm_gym.agents.residual_setup import VALIDATION_SEED
    from dualarm_gym.agents.schedule import load_schedule
    from dualarm_gym.experiments.policy_search import cvar

    docs = [json.loads(p.read_text()) for p in searches]
    shape = np.shape(docs[0]["schedule"]["params"])
    harmful = np.zeros(shape)
    harmful[:, -1] = [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]  # gains x4 but z's /4: the force tracks poorly
    rec = docs[0]["search"]
    rec["validation"]["returns"][rec["selected_index"]] = 0.0  # its own validation: the best there is
    docs[0]["schedule"]["params"] = harmful.tolist()
    docs[1]["schedule"]["params"] = np.zeros(shape).tolist()  # the zero action: no gain, no loss
    files = []
    for i, doc in enumerate(docs):
        files.append(tmp_path / f"m{i}.json")
        files[-1].write_text(json.dumps(doc))
    assert select.select_search(files, tmp_path / "own.json")["selected_seed"] == 0
    out = tmp_path / "paired.json"
    assert select.main([*map(str, files), "--paired-episodes", "4", "--alpha", "0.5", "--out", str(out)]) == 0
    record = json.loads(out.read_text())["selection"]
    paired = record["paired_validation"]
    episodes = 2  # each search chose on 2 validation episodes; the paired ones come after them
    assert paired["seed"] == VALIDATION_SEED + episodes and paired["episodes"] == 4
    seeds = range(paired["seed"], paired["seed"] + 4)
    env_id, kwargs = docs[0]["env_id"], docs[0]["env_kwargs"]
    zero = np.array([_episode_return(load_schedule(files[1]), env_id, kwargs, s) for s in seeds])
    assert paired["zero_action_mean"] == pytest.approx(zero.mean(), rel=1e-9)
    for f, r in zip(files, record["runs"], strict=True):
        gain = np.array([_episode_return(load_schedule(f), env_id, kwargs, s) for s in seeds]) - zero
        assert r["paired"]["mean"] == pytest.approx(gain.mean(), rel=1e-9, abs=1e-9)
        assert r["paired"]["worst"] == pytest.approx(gain.min(), rel=1e-9, abs=1e-9)
        assert r["paired"]["cvar"] == pytest.approx(float(cvar(gain, 0.5)), rel=1e-9, abs=1e-9)
    cvars = [r["paired"]["cvar"] for r in record["runs"]]
    assert cvars[0] < 0 and cvars[1] == 0.0  # the harmful schedule loses; the zero action is level
    assert record["selected_seed"] == int(np.argmax(cvars)) != 0
    with pytest.raises(DualArmError, match="alpha"):
        select.select_search(files, tmp_path / "x.json", paired_episodes=4, alpha=0.0)
    with pytest.raises(DualArmError, match="paired-episodes"):
        select.select_search(files, tmp_path / "x.json", paired_episodes=-1)
    with pytest.raises(SystemExit):  # --alpha alone would be ignored: refused, naming --paired-episodes
        select.main([*map(str, files), "--alpha", "0.5", "--out", str(tmp_path / "y.json")])
    assert "give --paired-episodes N" in capsys.readouterr().err
