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

from dualarm_gym.errors import CorruptFile, DualArmError
from dualarm_gym.evaluation import ray_tasks
from dualarm_gym.evaluation.metrics import LOG_COLUMNS, LOG_HZ, SETTLE_SECONDS, episode_metrics
from dualarm_gym.evaluation.store import (
    LOCK_FILE,
    StaleEpisode,
    atomic_savez,
    episode_path,
    fingerprint,
    is_done,
    read_episode,
    results_folder,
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
    """

    log: np.ndarray
    episode_return: float
    steps: int
    diverged: bool
    friction: float


def run_episode(agent, env, seed: int, log_hz: float = LOG_HZ, video: Path | None = None) -> Episode:
    """One full episode of ``agent`` (deterministic actions) on ``env`` reset with ``seed``.

    Args:
        agent: anything with SB3's ``predict(obs, state, episode_start, deterministic)``.
        env: a dual-arm env (``gym.make(...)`` or ``DualArmEnv(...)``), made with
            ``render_mode="rgb_array"`` when ``video`` is given.
        seed: the reset seed.
        log_hz: rate of the logged time series [Hz]; every ``round(control_hz / log_hz)``-th step.
        video: an MP4 path to render the episode into.
    """
    obs, reset_info = env.reset(seed=int(seed))
    state, start = None, np.ones(1, dtype=bool)
    rows, frames, rewards = [], [], []
    diverged = False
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
    """

    name: str
    label: str
    kind: str
    env_id: str
    env_kwargs: dict[str, Any] = dataclasses.field(hash=False)
    agent_path: str | None = None

    @property
    def jacobian(self) -> str:
        return self.env_kwargs.get("jacobian", "JR")


def contender_settings(c: Contender) -> str:
    from dualarm_gym.agents.constant import is_constant

    text = json.dumps({"env_id": c.env_id, "env_kwargs": c.env_kwargs}, sort_keys=True)
    if c.agent_path is not None and is_constant(c.agent_path):
        text += " constant " + Path(c.agent_path).read_text()
    elif c.agent_path is not None:
        import stable_baselines3
        import torch

        from dualarm_gym.agents.policies import agent_files

        h = hashlib.sha256()
        for f in agent_files(c.agent_path):
            h.update(f.read_bytes())
        text += f" agent {h.hexdigest()} sb3 {stable_baselines3.__version__} torch {torch.__version__}"
    return text


# -- saved agents (SB3 and torch are optional: dualarm_gym.agents is imported where one is loaded) --


def agent_settings(path: str | Path) -> tuple[str, dict[str, Any]]:
    """The env id and env kwargs a saved policy was trained on (from its ``agent.json``; no torch)."""
    from dualarm_gym.agents.constant import is_constant, load_constant
    from dualarm_gym.agents.policies import agent_files

    if is_constant(path):
        _, env_id, env_kwargs = load_constant(path)
        return env_id, dict(env_kwargs)

    _, _, meta_path = agent_files(path)
    try:
        meta = json.loads(meta_path.read_text())
        return str(meta["env_id"]), dict(meta["env_kwargs"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DualArmError(f"cannot read agent metadata {str(meta_path)!r}: {e!r}") from e


def load_agent(path: str):
    """The agent saved at ``path`` (a constant's JSON, or a policy's folder or ``model.zip``),
    cached by the content of its files: a policy retrained into the same folder is loaded anew."""
    from dualarm_gym.agents.constant import is_constant
    from dualarm_gym.agents.policies import agent_files

    files = [Path(path)] if is_constant(path) else list(agent_files(path))
    digest = hashlib.sha256()
    for f in files:
        try:
            data = f.read_bytes()
        except OSError as e:
            raise DualArmError(f"cannot read {str(f)!r} of the agent {path!r}: {e}") from e
        digest.update(f"{f.name}\0{len(data)}\0".encode())
        digest.update(data)
    return _load_agent_of(path, digest.hexdigest())


@functools.lru_cache(maxsize=8)
def _load_agent_of(path: str, digest: str):
    """The agent at ``path`` whose files have the sha256 ``digest`` (the key of the cache)."""
    from dualarm_gym.agents import load
    from dualarm_gym.agents.constant import is_constant, load_constant

    if is_constant(path):
        return load_constant(path)[0]
    import torch

    # The evaluation runs its episodes in parallel processes; a policy's own torch threads there
    # only contend with them (an LSTM policy's step took 35 ms on two threads beside other jobs,
    # 1.3 ms on one: measured on this project's 2-core machine).
    torch.set_num_threads(1)
    return load(path)


def make_env(c: Contender, render_mode: str | None = None):
    kwargs: dict[str, Any] = dict(c.env_kwargs)
    if render_mode:
        kwargs["render_mode"] = render_mode
    return gym.make(c.env_id, **kwargs)


def run_contender(c: Contender, seed: int, video: Path | None = None) -> Episode:
    from dualarm_gym.agents import AnalyticAgent

    env = make_env(c, "rgb_array" if video is not None else None)
    try:
        agent = AnalyticAgent(env.action_space.shape[0]) if c.agent_path is None else load_agent(c.agent_path)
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
    """
    with results_folder(out_dir, kind) as out:
        return _run_all(out, contenders, seeds, workers, progress, ray_address, kind)


def _run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind) -> dict[str, str]:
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
                for _ in pool.map(_work, todo):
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
    return {"seed": int(seed), **m, "steps": ep["steps"], "friction": ep["friction"]}
