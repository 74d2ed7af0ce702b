"""Running episodes: one agent on one env for one seed (:func:`run_episode`), and a table's
contenders on its seeds, in worker processes or as Ray tasks, into a results folder
(:func:`run_all`), whose stored episodes :func:`load_metrics` scores.

Every agent is scored the same way, the analytic controllers and learned policies, by one episode
runner and one set of metrics (:mod:`dualarm_gym.evaluation.metrics`).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from dualarm_gym.agents.agent_files import AgentSnapshot
from dualarm_gym.errors import CorruptFile
from dualarm_gym.evaluation import ray_tasks
from dualarm_gym.evaluation.metrics import (
    LOG_COLUMNS,
    LOG_HZ,
    SETTLE_SECONDS,
    episode_metrics,
    insertion_metrics,
)
from dualarm_gym.evaluation.store import (
    LOCK_FILE,
    StaleEpisode,
    atomic_savez,
    check_seeds,
    episode_path,
    fingerprint,
    is_done,
    read_episode,
    results_folder,
    scene_settings,
)
from dualarm_gym.evaluation.workers import worker_pool
from dualarm_gym.storage import claim_results_folder, remove_stale_temporaries

# -- one episode -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Episode:
    """What one episode leaves behind.

    Attributes:
        log: ``(n, 8)`` time series sampled at :data:`LOG_HZ`, columns :data:`LOG_COLUMNS`: time [s],
            normal force, desired force, MuJoCo's contact normal force [N], in contact (0/1),
            relative position error x, y, z [m]. The step that diverged is not logged.
        episode_return: undiscounted sum of the rewards of every step [-].
        steps: env steps taken.
        diverged: the episode ended because the simulation diverged.
        friction: the contact friction the reset drew [-].
        success: the episode reached the task's success (``info["is_success"]`` at its last
            step; False for a task without one).
        end_time: the time after its last step [s] (for a success, the time it took).
    """

    log: np.ndarray
    episode_return: float
    steps: int
    diverged: bool
    friction: float
    success: bool = False
    end_time: float = 0.0


def run_episode(agent, env, seed: int, log_hz: float = LOG_HZ, video: Path | None = None) -> Episode:
    """One full episode of ``agent`` (deterministic actions) on ``env`` reset with ``seed``.

    Args:
        agent: anything with SB3's ``predict(obs, state, episode_start, deterministic)``; a saved
            policy of another robot than ``env``'s is refused
            (:class:`~dualarm_gym.agents.AgentMismatch`).
        env: a dual-arm env (``gym.make(...)`` or ``DualArmEnv(...)``), made with
            ``render_mode="rgb_array"`` when ``video`` is given.
        seed: the reset seed.
        log_hz: rate of the logged time series [Hz]; every ``round(control_hz / log_hz)``-th step.
        video: an MP4 path to render the episode into.
    """
    from dualarm_gym.agents import check_env

    check_env(agent, env)  # a policy of another robot: its observations may have the same shape
    obs, reset_info = env.reset(seed=int(seed))
    state, start = None, np.ones(1, dtype=bool)
    rows, frames, rewards = [], [], []
    diverged = False
    info: dict = {}
    log_every = frame_every = 1
    for k in itertools.count():
        action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        if k == 0:  # the first step's time is the control period
            log_every = max(1, int(round(1.0 / (log_hz * info["time"]))))
            frame_every = max(1, int(round(1.0 / (env.metadata["render_fps"] * info["time"]))))
        if info["diverged"]:  # its info carries no measurement
            diverged = True
            break
        if k % log_every == 0:
            rows.append(
                [
                    info["time"],
                    info["normal_force"],
                    info["desired_force"],
                    info["contact_normal_force"],
                    float(info["in_contact"]),
                    *info["rel_pos_error"],
                ]
            )
        if video is not None and k % frame_every == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    if video is not None and frames:
        import imageio.v2 as imageio

        imageio.mimwrite(video, frames, fps=env.metadata["render_fps"])
    return Episode(
        log=np.array(rows, dtype=float).reshape(-1, len(LOG_COLUMNS)),
        episode_return=float(sum(rewards)),
        steps=len(rewards),
        diverged=diverged,
        friction=float(reset_info["friction"]),
        success=bool(info.get("is_success", False)),
        end_time=float(info.get("time", 0.0)),
    )


# -- what an episode runs ----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Contender:
    """One row of a table: an agent on an env, one episode per seed.

    Attributes:
        name: file-safe name of its episode files (``episodes/<name>_s<seed>.npz``).
        label: its name in the tables.
        kind: ``"analytic"`` (the zero residual) or ``"residual"`` (a saved policy).
        env_id, env_kwargs: the env, ``gym.make(env_id, **env_kwargs)``.
        agent_path: the saved policy (a folder or ``model.zip``); ``None`` for the analytic agent.
        agent: its files as read once (:func:`dualarm_gym.agents.read_agent`), which every episode
            of it runs and its fingerprint hashes; ``None``: read by :func:`run_all` when it starts.
    """

    name: str
    label: str
    kind: str
    env_id: str
    env_kwargs: dict[str, Any] = dataclasses.field(hash=False)
    agent_path: str | None = None
    agent: AgentSnapshot | None = dataclasses.field(default=None, hash=False, compare=False, repr=False)

    @property
    def jacobian(self) -> str:
        return self.env_kwargs.get("jacobian", "JR")


def with_agent_read(c: Contender) -> Contender:
    """``c`` with its agent's files read (:attr:`Contender.agent`), once: its episodes and its
    fingerprint are then of that content, whatever happens to the files afterwards."""
    if c.agent_path is None or c.agent is not None:
        return c
    from dualarm_gym.agents import read_agent

    return dataclasses.replace(c, agent=read_agent(c.agent_path))


def contender_settings(c: Contender) -> str:
    """What an episode of ``c`` depends on beside the package's code: the env, the model files its
    scene loads that are not the package's (:func:`~dualarm_gym.evaluation.store.scene_settings`)
    and the content of its agent's files (not their names or folder)."""
    text = json.dumps({"env_id": c.env_id, "env_kwargs": c.env_kwargs}, sort_keys=True, default=repr)
    scene = scene_settings(c.env_id, c.env_kwargs)
    if scene:
        text += f" scene {scene}"
    if c.agent_path is not None:
        from dualarm_gym.agents.agent_files import CONSTANT_FILE

        snap = with_agent_read(c).agent
        assert snap is not None
        if CONSTANT_FILE in snap.files:
            text += f" constant {snap.sha256}"
        else:
            import stable_baselines3
            import torch

            text += f" agent {snap.sha256} sb3 {stable_baselines3.__version__} torch {torch.__version__}"
    return text


# -- saved agents (SB3 and torch are optional: dualarm_gym.agents is imported where one is loaded) --


def agent_settings(path: str | Path | AgentSnapshot) -> tuple[str, dict[str, Any]]:
    """The env id and env kwargs a saved policy was trained on (from its ``agent.json``; no torch)."""
    from dualarm_gym.agents import read_agent
    from dualarm_gym.agents.agent_files import CONSTANT_FILE, read_meta
    from dualarm_gym.agents.constant import load_constant

    snap = path if isinstance(path, AgentSnapshot) else read_agent(path)
    if CONSTANT_FILE in snap.files:
        _, env_id, env_kwargs = load_constant(snap.source)
        return env_id, dict(env_kwargs)
    meta = read_meta(snap)
    return str(meta["env_id"]), dict(meta["env_kwargs"])


_READ: dict[str, AgentSnapshot] = {}  # source -> the files _load_agent_of loads (read once, by load_agent)


def load_agent(path: str | AgentSnapshot):
    """The agent saved at ``path`` (a constant's JSON, or a policy's folder or ``model.zip``), or
    in its files as read once; cached by their content: a policy retrained into the same folder
    is loaded anew, and what is loaded is the content read here, never a later one.

    Raises:
        DamagedAgent: a file of it is damaged (the message names it and what is wrong).
        AgentChanged: a constant residual's file changed between its reading and its loading.
    """
    from dualarm_gym.agents import read_agent

    snap = path if isinstance(path, AgentSnapshot) else read_agent(path)
    path = snap.source
    digest = hashlib.sha256(snap.sha256.encode())
    _READ[path] = snap
    try:
        return _load_agent_of(path, digest.hexdigest())
    finally:
        _READ.pop(path, None)


class AgentChanged(CorruptFile):
    """An agent's files changed while it was evaluated (a retrained ``best/``): its episodes would
    mix two policies under one fingerprint."""


@functools.lru_cache(maxsize=8)
def _load_agent_of(path: str, digest: str):
    """The agent at ``path`` whose files have the sha256 ``digest`` (the key of the cache), from
    the files :func:`load_agent` read."""
    from dualarm_gym.agents import load
    from dualarm_gym.agents.agent_files import CONSTANT_FILE
    from dualarm_gym.agents.constant import load_constant

    snap = _READ[path]
    if CONSTANT_FILE in snap.files:
        agent = load_constant(path)[0]
        if Path(path).read_bytes() != snap.files[CONSTANT_FILE]:  # loaded from the file: the same?
            raise AgentChanged(
                f"the constant residual {path!r} changed while it was evaluated; rerun the evaluation"
            )
        return agent
    import torch

    # The evaluation runs its episodes in parallel processes; a policy's own torch threads there
    # only contend with them (an LSTM policy's step took 35 ms on two threads beside other jobs,
    # 1.3 ms on one: measured on this project's 2-core machine).
    torch.set_num_threads(1)
    return load(snap)


def check_contenders(contenders: Sequence[Contender], seeds: Sequence[int]) -> None:
    """Load every agent of ``contenders`` now, before any episode: a damaged file
    (:class:`~dualarm_gym.agents.DamagedAgent`), a policy of another robot than its env's
    (:class:`~dualarm_gym.agents.AgentMismatch`) or a per-seed oracle without one of ``seeds``
    is an error here, not after the other episodes ran."""
    from dualarm_gym.agents import check_robot

    for c in contenders:
        if c.agent_path is None:
            continue
        agent = load_agent(with_agent_read(c).agent or c.agent_path)
        robot = c.env_kwargs.get("robot_model", "lwr")
        check_robot(agent, str(getattr(robot, "name", robot)))
        if hasattr(agent, "for_seed"):
            for seed in seeds:
                agent.for_seed(seed)


def make_env(c: Contender, render_mode: str | None = None):
    kwargs: dict[str, Any] = dict(c.env_kwargs)
    if render_mode:
        kwargs["render_mode"] = render_mode
    return gym.make(c.env_id, **kwargs)


def run_contender(c: Contender, seed: int, video: Path | None = None) -> Episode:
    from dualarm_gym.agents import AnalyticAgent

    env = make_env(c, "rgb_array" if video is not None else None)
    try:
        agent = (
            AnalyticAgent(env.action_space.shape[0])
            if c.agent_path is None
            else load_agent(with_agent_read(c).agent or c.agent_path)
        )
        if hasattr(agent, "for_seed"):  # the per-condition oracle: an action of its own per seed
            agent = agent.for_seed(seed)
        return run_episode(agent, env, seed, video=video)
    finally:
        env.close()


def episode_arrays(c: Contender, seed: int, key: str) -> dict[str, np.ndarray]:
    """One episode as the arrays of its file (``episodes/<name>_s<seed>.npz``, which records its
    seed and contender: a file copied over another is told apart)."""
    ep = run_contender(c, seed)
    return {
        "log": ep.log,
        "diverged": np.array(ep.diverged),
        "friction": np.array(ep.friction),
        "episode_return": np.array(ep.episode_return),
        "steps": np.array(ep.steps),
        "success": np.array(ep.success),
        "end_time": np.array(ep.end_time),
        "fingerprint": np.array(key),
        "seed": np.array(int(seed)),
        "contender": np.array(c.name),
    }


def _work(job) -> str:
    c, seed, out, key = job
    path = episode_path(out, c.name, seed)
    atomic_savez(path, **episode_arrays(c, seed, key))
    return str(path)


# -- a table's episodes ------------------------------------------------------------------------


def run_all(
    out_dir: Path,
    contenders: Sequence[Contender],
    seeds: Sequence[int],
    workers: int | None = None,
    progress: bool = True,
    ray_address: str | None = None,
    *,
    kind: str = "episodes",
) -> dict[str, str]:
    """Run (or resume) one episode per contender and seed into ``out_dir/episodes``; returns each
    contender's fingerprint by name.

    The episodes run in worker processes on this machine (``workers``, default all cores), or,
    with ``ray_address`` (``""``: an embedded local Ray; else a cluster's address), as Ray tasks.
    Either way every episode is the same function of its contender and seed, so the files agree.
    ``out_dir`` is a results folder of ``kind`` (:func:`~dualarm_gym.evaluation.store.results_folder`:
    a folder of other files is refused); the temporary files of writes that a killed run left there
    are removed.

    Each agent's files are read once, when it starts (:func:`with_agent_read`): every episode of
    it runs that content, and its fingerprint is of it, even if the folder is replaced meanwhile
    (as training replaces ``best/``). Every agent is loaded before any episode runs
    (:func:`check_contenders`).
    """
    with results_folder(out_dir, kind) as out:
        return _run_all(out, contenders, seeds, workers, progress, ray_address, kind)


def _run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind) -> dict[str, str]:
    seeds = check_seeds(seeds)
    contenders = [with_agent_read(c) for c in contenders]  # each agent's files read once, here
    check_contenders(contenders, seeds)
    jobs = [(c, int(s)) for c in contenders for s in seeds]
    names = [episode_path(out_dir, c.name, s).relative_to(out_dir).as_posix() for c, s in jobs]
    claim_results_folder(out_dir, kind, names, (LOCK_FILE,))
    remove_stale_temporaries(out_dir, (LOCK_FILE,))
    (out_dir / "episodes").mkdir(parents=True, exist_ok=True)
    keys = {c.name: fingerprint(contender_settings(c)) for c in contenders}
    todo = [
        (c, s, str(out_dir), keys[c.name]) for c, s in jobs if not is_done(out_dir, c.name, s, keys[c.name])
    ]
    if todo:
        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="episodes", disable=not progress)
        n_workers = min(workers or os.cpu_count() or 1, len(todo))
        if ray_address is not None:
            ray_tasks.run_on_ray(todo, ray_address, workers, bar, episode_arrays)
        elif n_workers == 1:
            for job in todo:
                _work(job)
                bar.update()
        else:
            note = f"The finished episodes stay in {out_dir / 'episodes'}; rerun the same command to resume."
            with worker_pool(n_workers, note) as pool:
                for _ in pool.imap_unordered(_work, todo):
                    bar.update()
        bar.close()
    return keys


def load_metrics(
    out_dir: Path,
    c: Contender,
    seed: int,
    settle_seconds: float = SETTLE_SECONDS,
    key: str | None = None,
) -> dict:
    """The metrics of a stored episode (:func:`episode_metrics`), with its seed, steps and friction.

    The file must hold an episode of ``c`` made by this code: fingerprint ``key`` (default: the
    one :func:`run_all` gives ``c`` now). Otherwise :class:`~dualarm_gym.errors.CorruptFile` names
    the file and what is wrong, so that a summary never takes another evaluation's episode.
    """
    path = episode_path(out_dir, c.name, seed)
    key = fingerprint(contender_settings(c)) if key is None else key
    again = "rerun the evaluation (the same command) to compute it again"
    try:
        ep = read_episode(path, key, c.name, seed)
    except FileNotFoundError:
        raise CorruptFile(f"episode file {path} is missing; {again}") from None
    except StaleEpisode as e:
        raise CorruptFile(
            f"episode file {path} {e.why}: another evaluation wrote into this folder; {again}"
        ) from None
    except CorruptFile as e:
        raise CorruptFile(f"{e}; {again}") from None
    m = episode_metrics(ep["log"], ep["diverged"], ep["episode_return"], settle_seconds)
    m.update(insertion_metrics(ep["log"], ep["diverged"], ep["success"], ep["end_time"]))
    return {"seed": int(seed), **m, "steps": ep["steps"], "friction": ep["friction"]}
