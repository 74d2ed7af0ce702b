"""``dualarm-eval``: every agent scored the same way, the analytic controllers and learned policies.

Two tables, one episode runner (:func:`run_episode`), one set of metrics (:data:`METRICS`,
:func:`episode_metrics`), one confidence-interval helper (:func:`dualarm_gym.stats.mean_ci`):

* ``dualarm-eval`` (no ``--agent``): the paper's comparison of ``J_R`` and ``J'_R``. The analytic
  controllers (zero residual) for each task × Jacobian × control rate × gain preset × seed;
* ``dualarm-eval --agent PATH [--agent PATH ...]``: each trained policy on its own ``env_id`` and
  ``env_kwargs``, beside the analytic ``JR`` and ``JR_prime`` controllers at the same settings, all
  on the same seeds (one episode per seed: the seed fixes friction and sensor noise, so results
  are paired across agents). For every policy: its force-RMSE reduction against the analytic
  controller with its Jacobian and, for a policy on ``JR_prime``, the share of the
  JR_prime-vs-JR force-RMSE gap it closes, with paired bootstrap intervals over seeds.

Both run their episodes in parallel worker processes and write, into the results folder,
``episodes/*.npz``: one file per episode (written atomically; a rerun skips finished ones, so an
interrupted evaluation resumes where it stopped). Each file records its seed and contender and a
fingerprint of the code, the model files, the MuJoCo version, the backend, the env settings and,
for a learned agent, its saved files; a rerun recomputes any episode whose fingerprint differs, so
results of other code are never mixed in, and any file that does not hold a whole episode, or
holds another seed's or contender's (it is named in a warning). One evaluation at a time writes a
results folder (:data:`LOCK_FILE`; a second one is refused), and the summaries check every file
again. An evaluation writes only into a new or empty folder, or into a results folder of its own
kind (:data:`RESULT_KINDS`), which it resumes: its manifest (``.dualarm_results.json``) lists the
files that evaluations wrote there, and a folder holding any other file (a training run, a user's
own files, another kind of evaluation's results) is refused untouched, so that an evaluation never
overwrites a file that it did not write. Then the J_R/J'_R comparison writes

* ``summary.csv`` / ``summary.json`` / ``summary.md``: per case, mean and 5-95 % range of the
  normal force, force RMSE, fraction of time out of contact, mean absolute relative position error
  per axis (mean and 95 % confidence interval over seeds);
* ``comparison.csv`` (and in ``summary.json``): per task, rate and preset, the ``J_R - J'_R``
  difference in force RMSE and in relative position error, paired by seed, with a 95 % CI;
* ``fig_force_<task>_<gains>_<hz>hz.png`` and ``fig_error_...png`` in the style of the paper's
  Figs. 3/6 and 4/7 (``J_R`` beside ``J'_R``); with ``--video``, an MP4 of one episode per case;

and the agent comparison writes ``table.md``, ``summary.csv``, ``report.json`` (with per-seed
values) and ``metrics.png``.

Metrics are computed from the time series each episode logs at :data:`LOG_HZ` (every step at
125 Hz, every 8th at 1 kHz), leaving out the first ``settle_seconds`` (the desired force ramps in
over the first second); a diverged episode has nan metrics and is counted apart. The two tables
draw that line one sample apart, each as it always has, so that their published numbers stand:
the J_R/J'_R tables keep the samples at ``time >= settle_seconds`` (the sample at exactly 1 s
included), the agent table those at ``time > settle_seconds`` (:data:`SETTLE_RULES`). One rule for
both would change printed digits of one of them (checked: several force RMSEs move by 0.01 N).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import hashlib
import io
import itertools
import json
import math
import os
import signal
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym import stats
from dualarm_gym.errors import ConfigError, CorruptFile, DualArmError, choice_error
from dualarm_gym.files import (
    atomic_write_bytes,
    check_results_folder,
    claim_results_folder,
    folder_lock,
    json_text,
    remove_stale_temporaries,
)
from dualarm_gym.pool import worker_pool

SETTLE_SECONDS = 1.0  # the desired force ramps in over the first second (tasks.TaskSpec.force_ramp)
LOG_HZ = 125.0  # time series are stored at this rate whatever the control rate
LOG_COLUMNS = (
    "time",
    "normal_force",
    "desired_force",
    "contact_normal_force",
    "in_contact",
    "e_x",
    "e_y",
    "e_z",
)

METRICS = {
    # name: (label, unit, scale for printed tables); definitions in episode_metrics
    "force_mean": ("contact force mean", "N", 1.0),
    "force_p5": ("contact force 5 %", "N", 1.0),
    "force_p95": ("contact force 95 %", "N", 1.0),
    "force_rmse": ("force RMSE", "N", 1.0),
    "reading_rmse": ("F/T reading RMSE", "N", 1.0),
    "out_of_contact": ("contact loss", "%", 100.0),
    "err_x": ("|e_x|", "mm", 1000.0),
    "err_y": ("|e_y|", "mm", 1000.0),
    "err_z": ("|e_z|", "mm", 1000.0),
    "episode_return": ("return", "-", 1.0),
    "sensor_offset": ("F/T reading offset", "N", 1.0),
}
SWEEP_METRICS = tuple(
    m for m in METRICS if m not in ("episode_return", "sensor_offset")
)  # the J_R/J'_R tables' columns
AGENT_METRICS = ("force_rmse", "reading_rmse", "out_of_contact", "err_x", "err_z", "episode_return")
SETTLE_RULES = {"sweep": False, "agents": True}  # strict: keep time > settle_seconds, else >=
JACOBIANS = ("JR", "JR_prime")
TARGET_FORCE_REDUCTION = 0.30
LOCK_FILE = ".dualarm-eval.lock"  # in the results folder, held while an evaluation writes it
# what a results folder holds, as its manifest (dualarm_gym.files.RESULTS_MANIFEST) says: the
# J_R/J'_R comparison (dualarm-eval), the agent table (--agent), the ablation (--ablation), the
# held-out comparison (--heldout), or episodes alone (run_all called by itself)
RESULT_KINDS = ("eval", "agent_eval", "ablation", "heldout", "episodes")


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


def episode_metrics(
    log: np.ndarray,
    diverged: bool,
    episode_return: float = float("nan"),
    settle_seconds: float = SETTLE_SECONDS,
    strict: bool = False,
) -> dict[str, float]:
    """The :data:`METRICS` of one episode from its log (:attr:`Episode.log`).

    Taken over the logged samples at ``time >= settle_seconds`` (``time > settle_seconds`` when
    ``strict``; see :data:`SETTLE_RULES`). Forces are scored on what the surface really feels,
    MuJoCo's contact force along ``y_R`` (``contact_normal_force``), not on the F/T reading the
    controller tracks (filtered, biased and noisy on a real robot): its mean and 5th / 95th
    percentiles [N] and the force RMSE ``sqrt(mean((contact_force - desired_force)²))`` [N]; beside
    them the F/T reading's RMSE against the desired force, ``reading_rmse`` [N]; the fraction of
    samples out of contact [-]; mean ``|rel_pos_error|`` per axis [m]; the episode return; and
    ``sensor_offset``, ``|mean(reading - contact_force)|`` [N], the F/T reading's mean error on
    the contact force (bias, tool-mass error, filter lag): about the force RMSE of a controller
    that tracked the reading perfectly.
    A diverged episode, or one with no sample after ``settle_seconds``, has nan metrics;
    ``diverged`` is 1.0 for a diverged episode (0.0 otherwise).
    """
    keep = log[:, 0] > settle_seconds if strict else log[:, 0] >= settle_seconds
    if diverged or not keep.any():
        return {**dict.fromkeys(METRICS, float("nan")), "diverged": float(diverged)}
    reading, desired, force = log[keep, 1], log[keep, 2], log[keep, 3]
    contact, err = log[keep, 4], log[keep, 5:8]
    return {
        "force_mean": float(force.mean()),
        "force_p5": float(np.percentile(force, 5)),
        "force_p95": float(np.percentile(force, 95)),
        "force_rmse": float(np.sqrt(np.mean((force - desired) ** 2))),
        "reading_rmse": float(np.sqrt(np.mean((reading - desired) ** 2))),
        "out_of_contact": float(1.0 - contact.mean()),
        "err_x": float(np.abs(err[:, 0]).mean()),
        "err_y": float(np.abs(err[:, 1]).mean()),
        "err_z": float(np.abs(err[:, 2]).mean()),
        "episode_return": float(episode_return),
        "sensor_offset": float(abs(np.mean(reading - force))),
        "diverged": 0.0,
    }


# -- what an episode runs, and where its file goes ---------------------------------------------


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


def _code_files() -> list[Path]:
    """The sources an episode's numbers depend on: this package's, its agents' and its models'."""
    from dualarm_gym import agents, envs_assets

    root = Path(__file__).parent
    files = {*root.rglob("*.py"), *root.rglob("*.c"), *Path(agents.__file__).parent.glob("*.py")}
    files |= set(Path(envs_assets.__file__).parent.glob("*.xml"))
    return sorted(files)


def fingerprint(settings: str) -> str:
    """What an episode's numbers depend on: this package's sources and model files, the MuJoCo
    version, the step backend (numpy or compiled) and ``settings`` (the episode's env and agent)."""
    import mujoco

    from dualarm_gym import native

    h = hashlib.sha256()
    for f in _code_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    backend = "native" if native.available()[0] else "numpy"
    h.update(f"mujoco {mujoco.__version__} backend {backend} {settings}".encode())
    return h.hexdigest()[:16]


def _contender_settings(c: Contender) -> str:
    text = json.dumps({"env_id": c.env_id, "env_kwargs": c.env_kwargs}, sort_keys=True)
    if c.agent_path is not None and _is_constant(c.agent_path):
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


def _episode_path(out_dir: Path, c: Contender, seed: int) -> Path:
    return Path(out_dir) / "episodes" / f"{c.name}_s{seed}.npz"


EPISODE_ARRAYS = (
    "log",
    "diverged",
    "friction",
    "episode_return",
    "steps",
    "fingerprint",
    "seed",
    "contender",
)


class _Stale(Exception):
    """An episode file made by other code or settings (another fingerprint), or by code that did
    not record its seed and contender; ``why`` completes "episode file <path> ..."."""

    def __init__(self, why: str):
        super().__init__(why)
        self.why = why


def _episode_problem(raw: dict[str, Any]) -> str | None:
    """What is wrong with the arrays of an episode file, or ``None``."""
    for name, value in raw.items():
        if not isinstance(value, np.ndarray):  # numpy hands back a member that is no .npy as bytes
            return f"{name!r} is not an array"
    log = raw["log"]
    if log.ndim != 2 or log.shape[1] != len(LOG_COLUMNS) or log.dtype.kind != "f":
        return f"'log' is a {log.dtype} array of shape {log.shape}, not (n, {len(LOG_COLUMNS)}) floats"
    if not np.isfinite(log).all():  # the step that diverged is never logged
        return f"'log' has {int((~np.isfinite(log)).sum())} non-finite values"
    if len(log) and not (log[0, 0] > 0 and (np.diff(log[:, 0]) > 0).all()):
        return "'log' times do not increase from above 0"
    kinds = {"diverged": "b", "friction": "f", "episode_return": "f", "steps": "iu", "fingerprint": "U",
             "seed": "iu", "contender": "U"}  # fmt: skip
    for name, kind in kinds.items():
        value = raw[name]
        if value.shape != () or value.dtype.kind not in kind:
            return f"{name!r} is a {value.dtype} array of shape {value.shape}, not a scalar of kind {kind!r}"
    if not np.isfinite(raw["friction"]) or int(raw["steps"]) < len(log):
        return f"friction {raw['friction']} or steps {raw['steps']} impossible for {len(log)} logged samples"
    return None


def _read_episode(
    path: Path, key: str | None = None, contender: str | None = None, seed: int | None = None
) -> dict[str, Any]:
    """The checked contents of an episode file (:data:`EPISODE_ARRAYS`, scalars as Python values).

    Raises:
        FileNotFoundError: there is no such file.
        _Stale: its fingerprint is not ``key``, or it records no seed and contender (when ``key``
            is given).
        CorruptFile: it does not read, or holds something that no episode leaves (wrong shapes
            or kinds, non-finite samples, times that do not increase), or the episode of another
            seed or contender than ``seed`` and ``contender`` (when given: a file copied over
            another); the message names it.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            if key is not None and "fingerprint" in z.files:
                found = z["fingerprint"]
                if isinstance(found, np.ndarray) and found.shape == () and str(found) != key:
                    raise _Stale(f"was made by other code or settings (fingerprint {found}, expected {key})")
            if key is not None and not {"seed", "contender"} <= set(z.files):
                raise _Stale("was made by code that did not record its seed and contender")
            raw = {name: z[name] for name in EPISODE_ARRAYS}
    except (FileNotFoundError, _Stale):
        raise
    except Exception as e:  # zipfile, numpy's format reader and the OS raise many kinds
        raise CorruptFile(f"episode file {path} is damaged: it does not read ({e!r})") from e
    problem = _episode_problem(raw)
    if problem is not None:
        raise CorruptFile(f"episode file {path} is damaged: {problem}")
    found = (str(raw["contender"]), int(raw["seed"]))
    if (contender is not None and found[0] != contender) or (seed is not None and found[1] != int(seed)):
        raise CorruptFile(
            f"episode file {path} holds the episode of seed {found[1]} of {found[0]!r}, not of seed "
            f"{seed} of {contender!r}: a file copied or renamed over it"
        )
    return {
        "log": raw["log"].astype(float),
        "diverged": bool(raw["diverged"]),
        "friction": float(raw["friction"]),
        "episode_return": float(raw["episode_return"]),
        "steps": int(raw["steps"]),
        "fingerprint": str(raw["fingerprint"]),
        "seed": found[1],
        "contender": found[0],
    }


def _is_done(out_dir: Path, c: Contender, seed: int, key: str) -> bool:
    """An episode file of ``c`` and ``seed`` that exists, reads, holds an episode and was made by
    the same code and settings. A damaged one, or one of another seed or contender, is named in a
    warning (it is then computed again)."""
    try:
        _read_episode(_episode_path(out_dir, c, seed), key, c.name, seed)
    except (FileNotFoundError, _Stale):
        return False
    except CorruptFile as e:
        warnings.warn(f"{e}; computing it again", RuntimeWarning, stacklevel=2)
        return False
    return True


# -- the results folder ----------------------------------------------------------------------


@contextmanager
def results_folder(out_dir: str | Path, kind: str) -> Iterator[Path]:
    """Hold ``out_dir`` for an evaluation of ``kind`` (:data:`RESULT_KINDS`) while the block runs.

    A folder that holds files that no evaluation of ``kind`` wrote (a training run, a user's own
    files, another kind of evaluation) is refused before anything is made in it
    (:class:`~dualarm_gym.errors.StateError`, naming the folder and a few of those files); a
    second evaluation of the same folder is refused (:class:`~dualarm_gym.errors.FolderInUse`,
    naming the first one's pid) while this one runs, rather than mixing their episodes and
    summaries (:data:`LOCK_FILE`). Nested use by one thread is allowed.
    """
    if kind not in RESULT_KINDS:
        raise choice_error("results folder kind", kind, RESULT_KINDS)
    out_dir = Path(out_dir)
    check_results_folder(out_dir, kind, (LOCK_FILE,))  # a foreign folder: refused untouched
    with folder_lock(out_dir, LOCK_FILE, "evaluation"):
        claim_results_folder(out_dir, kind, (), (LOCK_FILE,))
        yield out_dir


def write_results(out_dir: str | Path, kind: str, contents: Mapping[str, bytes | str]) -> None:
    """Write ``contents`` (name relative to ``out_dir`` -> bytes, or text as UTF-8) into the
    results folder ``out_dir`` of ``kind``, each file atomically, recording them in its manifest
    first (:func:`results_folder`: a folder of other files is refused)."""
    with results_folder(out_dir, kind) as out:
        claim_results_folder(out, kind, list(contents), (LOCK_FILE,))
        for name, data in contents.items():
            atomic_write_bytes(out / name, data.encode("utf-8") if isinstance(data, str) else data)


def check_settle_seconds(settle_seconds: float, episode_seconds: float) -> float:
    """``settle_seconds`` as a float, or :class:`~dualarm_gym.errors.ConfigError` unless it is
    finite, >= 0 and shorter than an episode of ``episode_seconds`` [s] (so that the metrics have
    samples to take)."""
    settle = float(settle_seconds)
    if not (math.isfinite(settle) and 0.0 <= settle < float(episode_seconds)):
        raise ConfigError(
            f"settle_seconds (--settle-seconds) must be finite, >= 0 and shorter than the episode "
            f"(duration {float(episode_seconds):g} s), got {settle_seconds!r}"
        )
    return settle


def _atomic_savez(path: Path, **arrays) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def _load_agent(path: str):
    """The agent saved at ``path`` (a constant's JSON, or a policy's folder or ``model.zip``),
    cached by the content of its files: a policy retrained into the same folder is loaded anew."""
    if _is_constant(path):
        files = [Path(path)]
    else:
        from dualarm_gym.agents.policies import agent_files

        files = list(agent_files(path))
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
    if _is_constant(path):
        from dualarm_gym.baselines import load_constant

        return load_constant(path)[0]
    from dualarm_gym.agents import load

    return load(path)


def _make_env(c: Contender, render_mode: str | None = None):
    import gymnasium as gym

    import dualarm_gym  # noqa: F401  (registers the env ids, also in worker processes)

    kwargs: dict[str, Any] = dict(c.env_kwargs)
    if render_mode:
        kwargs["render_mode"] = render_mode
    return gym.make(c.env_id, **kwargs)


def _run(c: Contender, seed: int, video: Path | None = None) -> Episode:
    from dualarm_gym.agents import AnalyticAgent

    env = _make_env(c, "rgb_array" if video is not None else None)
    try:
        agent = (
            AnalyticAgent(env.action_space.shape[0]) if c.agent_path is None else _load_agent(c.agent_path)
        )
        if hasattr(agent, "for_seed"):  # the per-condition oracle: an action of its own per seed
            agent = agent.for_seed(seed)
        return run_episode(agent, env, seed, video=video)
    finally:
        env.close()


def _episode_arrays(c: Contender, seed: int, key: str) -> dict[str, np.ndarray]:
    """One episode as the arrays of its file (``episodes/<name>_s<seed>.npz``, which records its
    seed and contender: a file copied over another is told apart)."""
    ep = _run(c, seed)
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
    path = _episode_path(out, c, seed)
    _atomic_savez(path, **_episode_arrays(c, seed, key))
    return str(path)


def _run_on_ray(todo, address: str, workers: int | None, bar) -> None:
    """The episodes as Ray tasks, one CPU each; the driver writes their files, so a cluster's
    workers need no access to the results folder. ``address``: ``""`` starts an embedded local
    Ray (``workers`` CPUs, default all cores) unless one is running already; otherwise a cluster's
    address (``"auto"``, ``"ray://host:10001"``), whose workers must have dualarm_gym installed
    and reach the agents' files."""
    try:
        import ray
    except ImportError as e:
        raise DualArmError(f'--ray needs Ray: pip install "dualarm_gym[ray]" ({e})') from None
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_episode_arrays)
        pending = {remote.remote(c, s, key): (c, s, out) for c, s, out, key in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                c, s, out = pending.pop(ref)
                _atomic_savez(_episode_path(out, c, s), **ray.get(ref))
                bar.update()
    finally:
        if started:
            ray.shutdown()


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
    ``out_dir`` is a results folder of ``kind`` (:func:`results_folder`: a folder of other files
    is refused); the temporary files of writes that a killed run left there are removed.
    """
    with results_folder(out_dir, kind) as out:
        return _run_all(out, contenders, seeds, workers, progress, ray_address, kind)


def _run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind) -> dict[str, str]:
    jobs = [(c, int(s)) for c in contenders for s in seeds]
    names = [_episode_path(out_dir, c, s).relative_to(out_dir).as_posix() for c, s in jobs]
    claim_results_folder(out_dir, kind, names, (LOCK_FILE,))
    remove_stale_temporaries(out_dir, (LOCK_FILE,))
    (out_dir / "episodes").mkdir(parents=True, exist_ok=True)
    keys = {c.name: fingerprint(_contender_settings(c)) for c in contenders}
    todo = [(c, s, str(out_dir), keys[c.name]) for c, s in jobs if not _is_done(out_dir, c, s, keys[c.name])]
    if todo:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="episodes", disable=not progress)
        n_workers = min(workers or os.cpu_count() or 1, len(todo))
        if ray_address is not None:
            _run_on_ray(todo, ray_address, workers, bar)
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
    strict: bool = False,
    key: str | None = None,
) -> dict:
    """The metrics of a stored episode (:func:`episode_metrics`), with its seed, steps and friction.

    The file must hold an episode of ``c`` made by this code: fingerprint ``key`` (default: the
    one :func:`run_all` gives ``c`` now). Otherwise :class:`~dualarm_gym.errors.CorruptFile` names
    the file and what is wrong, so that a summary never takes another evaluation's episode.
    """
    path = _episode_path(out_dir, c, seed)
    key = fingerprint(_contender_settings(c)) if key is None else key
    again = "rerun the evaluation (the same command) to compute it again"
    try:
        ep = _read_episode(path, key, c.name, seed)
    except FileNotFoundError:
        raise CorruptFile(f"episode file {path} is missing; {again}") from None
    except _Stale as e:
        raise CorruptFile(
            f"episode file {path} {e.why}: another evaluation wrote into this folder; {again}"
        ) from None
    except CorruptFile as e:
        raise CorruptFile(f"{e}; {again}") from None
    m = episode_metrics(ep["log"], ep["diverged"], ep["episode_return"], settle_seconds, strict)
    return {"seed": int(seed), **m, "steps": ep["steps"], "friction": ep["friction"]}


# -- the J_R / J'_R comparison of the analytic controllers -------------------------------------


@dataclasses.dataclass(frozen=True)
class Case:
    task: str
    jacobian: str
    control_hz: int
    gains: str

    @property
    def name(self) -> str:
        return f"{self.task}_{self.gains}_{self.jacobian}_{self.control_hz}hz"

    def contender(self, duration: float) -> Contender:
        from dualarm_gym.envs import ENV_IDS

        env_id = next(i for i, task in ENV_IDS.items() if task == self.task)
        kwargs = dict(jacobian=self.jacobian, control_hz=self.control_hz, gains=self.gains)
        return Contender(self.name, self.name, "analytic", env_id, {**kwargs, "episode_seconds": duration})


def evaluate(
    out_dir: Path,
    tasks=("table", "cabinet", "mobile_table"),
    jacobians=("JR", "JR_prime"),
    rates=(125, 1000),
    gains=("paper", "tuned"),
    seeds=(0, 1, 2),
    duration: float = 30.0,
    workers: int | None = None,
    video: bool = False,
    progress: bool = True,
    settle_seconds: float = SETTLE_SECONDS,
    ray_address: str | None = None,
) -> dict:
    """Run (or resume) the J_R/J'_R evaluation and write its tables and plots; returns the summary.

    ``out_dir`` is a results folder of kind ``"eval"`` (:func:`results_folder`: a folder of other
    files is refused). ``ray_address``: run the episodes as Ray tasks (:func:`run_all`); ``None``:
    worker processes.
    """
    from dualarm_gym.control import GAIN_PRESETS, JacobianMode
    from dualarm_gym.tasks import TASKS

    for name, values, allowed in (
        ("task", tasks, TASKS),
        ("jacobian", jacobians, [m.value for m in JacobianMode]),
        ("gains preset", gains, GAIN_PRESETS),
    ):
        for v in values:
            if v not in allowed:
                raise DualArmError(f"unknown {name} {v!r}; valid choices: {sorted(allowed)}")
    duration = _check_duration(duration)
    settle_seconds = check_settle_seconds(settle_seconds, duration)  # numpy's too; JSON needs plain
    cases = [Case(t, j, int(r), g) for t, g, r, j in itertools.product(tasks, gains, rates, jacobians)]
    contenders = [c.contender(duration) for c in cases]
    with results_folder(out_dir, "eval") as out_dir:
        keys = {c.name: fingerprint(_contender_settings(c)) for c in contenders}
        config = {
            "tasks": list(tasks),
            "jacobians": list(jacobians),
            "rates": [int(r) for r in rates],
            "gains": list(gains),
            "seeds": [int(s) for s in seeds],
            "duration": duration,
            "settle_seconds": settle_seconds,
            "fingerprints": keys,
            "command": sys.argv,
        }
        write_results(out_dir, "eval", {"config.json": json.dumps(config, indent=2)})
        run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind="eval")
        summary = summarize(out_dir, cases, seeds, duration, settle_seconds, keys)
        plot(out_dir, cases, seeds[0])
        if video:
            videos = {case.name: f"video_{case.name}.mp4" for case in cases}
            claim_results_folder(out_dir, "eval", list(videos.values()), (LOCK_FILE,))
            for case, c in zip(cases, contenders, strict=True):
                _run(c, seeds[0], video=out_dir / videos[case.name])
    return summary


def _check_duration(duration: float) -> float:
    value = float(duration)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(
            f"duration (--episode-seconds) must be a finite number of seconds > 0, got {duration!r}"
        )
    return value


def summarize(
    out_dir: Path,
    cases,
    seeds,
    duration: float,
    settle_seconds: float = SETTLE_SECONDS,
    keys: Mapping[str, str] | None = None,
) -> dict:
    """Summarise the stored episodes of ``cases`` on ``seeds`` and write the J_R/J'_R tables into
    the results folder ``out_dir`` (kind ``"eval"``); returns the summary. ``keys``: each
    contender's fingerprint by name (default: the one :func:`run_all` gives it now)."""
    per_case = {}
    for case in cases:
        c = case.contender(duration)
        key = None if keys is None else keys.get(c.name)
        eps = []
        for seed in seeds:
            m = load_metrics(out_dir, c, seed, settle_seconds, SETTLE_RULES["sweep"], key)
            eps.append({k: m[k] for k in (*SWEEP_METRICS, "diverged")})
        row = {
            "case": case.name,
            **dataclasses.asdict(case),
            "seeds": len(seeds),
            "diverged": int(sum(e["diverged"] for e in eps)),
        }
        for k in SWEEP_METRICS:
            mean, lo, hi = stats.mean_ci([e[k] for e in eps])
            row[k], row[k + "_ci_lo"], row[k + "_ci_hi"] = mean, lo, hi
        row["per_seed"] = eps
        per_case[case.name] = row

    comparison = []
    for task, gains, hz in sorted({(c.task, c.gains, c.control_hz) for c in cases}):
        a = per_case.get(Case(task, "JR", hz, gains).name)
        b = per_case.get(Case(task, "JR_prime", hz, gains).name)
        if a is None or b is None:
            continue
        row = {"task": task, "gains": gains, "control_hz": hz}
        for k in ("force_rmse", "out_of_contact", "err_x", "err_y", "err_z"):
            diffs = [ea[k] - eb[k] for ea, eb in zip(a["per_seed"], b["per_seed"], strict=True)]
            mean, lo, hi = stats.mean_ci(diffs)
            row[f"d_{k}"], row[f"d_{k}_ci_lo"], row[f"d_{k}_ci_hi"] = mean, lo, hi
        comparison.append(row)

    flat = [{k: v for k, v in r.items() if k != "per_seed"} for r in per_case.values()]
    text = format_tables(flat, comparison)
    tables = {"summary.csv": _csv_text(flat), "comparison.csv": _csv_text(comparison)}
    contents = {name: t for name, t in tables.items() if t is not None}
    contents["summary.json"] = json.dumps(
        {"cases": list(per_case.values()), "comparison": comparison}, indent=2
    )
    contents["summary.md"] = text
    write_results(out_dir, "eval", contents)
    print(text)
    return {"cases": per_case, "comparison": comparison}


def _csv_text(rows) -> str | None:
    """``rows`` (dicts with the same keys) as CSV text with a header; ``None`` for no rows."""
    if not rows:
        return None
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def format_tables(rows, comparison) -> str:
    """Markdown tables of the summary (mean over seeds) and of the J_R − J'_R comparison."""
    lines = [
        "| task | gains | rate | Jacobian | contact force mean [5 %, 95 %] (N) | force RMSE (N) | "
        "F/T reading RMSE (N) | out of contact | mean abs rel. error x / y / z (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['gains']} | {r['control_hz']} Hz | {_jname(r['jacobian'])} | "
            f"{r['force_mean']:.1f} [{r['force_p5']:.1f}, {r['force_p95']:.1f}] | "
            f"{r['force_rmse']:.2f} ± {_half(r, 'force_rmse'):.2f} | {r['reading_rmse']:.2f} | "
            f"{100 * r['out_of_contact']:.1f} % | "
            f"{1e3 * r['err_x']:.1f} / {1e3 * r['err_y']:.1f} / {1e3 * r['err_z']:.1f} |"
            + (f" diverged: {r['diverged']}" if r["diverged"] else "")
        )
    lines += [
        "",
        "| task | gains | rate | Δ force RMSE, J_R − J'_R (N) [95 % CI] | Δ out of contact (pp) | "
        "Δ error x (mm) | Δ error z (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in comparison:
        lines.append(
            f"| {c['task']} | {c['gains']} | {c['control_hz']} Hz | "
            f"{c['d_force_rmse']:+.2f} [{c['d_force_rmse_ci_lo']:+.2f}, {c['d_force_rmse_ci_hi']:+.2f}] | "
            f"{100 * c['d_out_of_contact']:+.1f} | "
            f"{1e3 * c['d_err_x']:+.1f} [{1e3 * c['d_err_x_ci_lo']:+.1f}, {1e3 * c['d_err_x_ci_hi']:+.1f}] | "
            f"{1e3 * c['d_err_z']:+.1f} [{1e3 * c['d_err_z_ci_lo']:+.1f}, {1e3 * c['d_err_z_ci_hi']:+.1f}] |"
        )
    return "\n".join(lines) + "\n"


def _jname(j: str) -> str:
    return "J_R" if j == "JR" else "J'_R"


def _half(r, k) -> float:
    return (r[k + "_ci_hi"] - r[k + "_ci_lo"]) / 2


def plot(out_dir: Path, cases, seed: int) -> None:
    """Figures in the style of the paper's Figs. 3/6 (force) and 4/7 (relative position error)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = sorted({(c.task, c.gains, c.control_hz) for c in cases})
    figures: dict[str, bytes] = {}
    for task, gains, hz in groups:
        pair = [c for c in cases if (c.task, c.gains, c.control_hz) == (task, gains, hz)]
        pair.sort(key=lambda c: c.jacobian)
        logs = {
            c.jacobian: _read_episode(
                Path(out_dir) / "episodes" / f"{c.name}_s{seed}.npz", None, c.name, seed
            )
            for c in pair
        }
        for kind in ("force", "error"):
            fig, axes = plt.subplots(1, len(pair), figsize=(6 * len(pair), 3.6), sharey=True, squeeze=False)
            for ax, c, letter in zip(axes[0], pair, "AB"[: len(pair)], strict=True):
                log = logs[c.jacobian]["log"]
                if kind == "force":
                    ax.plot(log[:, 0], log[:, 1], lw=0.8, label="F/T reading $y_R$")
                    ax.plot(log[:, 0], log[:, 3], lw=0.8, alpha=0.8, label="contact force (MuJoCo)")
                    ax.plot(log[:, 0], log[:, 2], "k--", lw=0.8, label="desired")
                    ax.set_ylabel("force [N]")
                else:
                    for i, axis in enumerate("xyz"):
                        ax.plot(log[:, 0], log[:, 5 + i], lw=0.8, label=f"${axis}_R$")
                    ax.set_ylabel("relative position error [m]")
                ax.set_title(f"{letter}: {_jname(c.jacobian)}  ({task}, {gains} gains, {hz} Hz)")
                ax.set_xlabel("time [s]")
                ax.grid(alpha=0.3)
                ax.legend(loc="best", fontsize=8)
            fig.tight_layout()
            buffer = io.BytesIO()
            fig.savefig(buffer, format="png", dpi=110)
            plt.close(fig)
            figures[f"fig_{kind}_{task}_{gains}_{hz}hz.png"] = buffer.getvalue()
    write_results(out_dir, "eval", figures)


# -- learned agents beside the analytic controllers --------------------------------------------


def _is_constant(path: str | Path) -> bool:
    """Whether ``path`` is a constant residual (:mod:`dualarm_gym.baselines`' result file)."""
    return str(path).endswith(".json") and Path(path).is_file()


def _agent_settings(path: str | Path) -> tuple[str, dict[str, Any]]:
    """The env id and env kwargs a saved policy was trained on (from its ``agent.json``; no torch)."""
    from dualarm_gym.agents.policies import agent_files

    if _is_constant(path):
        from dualarm_gym.baselines import load_constant

        _, env_id, env_kwargs = load_constant(path)
        return env_id, dict(env_kwargs)

    _, _, meta_path = agent_files(path)
    try:
        meta = json.loads(meta_path.read_text())
        return str(meta["env_id"]), dict(meta["env_kwargs"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise DualArmError(f"cannot read agent metadata {str(meta_path)!r}: {e!r}") from e


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:10]


def agent_contenders(
    agent_paths: Sequence[str | Path], episode_seconds: float | None = None
) -> list[list[Contender]]:
    """Contenders for the agent table, grouped by settings.

    Each saved policy runs on its own ``env_id`` and ``env_kwargs`` (``episode_seconds``, if given,
    replaces theirs). Policies whose settings agree apart from the Jacobian share a group, which
    starts with the analytic ``JR`` and ``JR_prime`` controllers at those settings.
    """
    if not agent_paths:
        raise DualArmError("give at least one trained agent (a run folder, agent folder or model .zip)")
    groups: dict[str, list[Contender]] = {}
    for path in agent_paths:
        env_id, kwargs = _agent_settings(path)
        if episode_seconds is not None:
            kwargs["episode_seconds"] = float(episode_seconds)
        common = {k: v for k, v in kwargs.items() if k != "jacobian"}
        group = _digest([env_id, common])
        if group not in groups:
            groups[group] = [
                Contender(
                    f"analytic_{env_id}_{j}_{group}",
                    f"analytic {j}",
                    "analytic",
                    env_id,
                    {**common, "jacobian": j},
                )
                for j in JACOBIANS
            ]
        jac = kwargs.get("jacobian", "JR")
        resolved = str(Path(path).resolve())
        groups[group].append(
            Contender(
                f"agent_{Path(path).name}_{_digest([resolved, env_id, kwargs])}",
                f"residual {jac} ({Path(path).name})",
                "residual",
                env_id,
                kwargs,
                resolved,
            )
        )
    if len(groups) > 1:  # one table: tell the settings apart in the labels
        for members in groups.values():
            c = members[0]
            tag = " ".join(
                [c.env_id, *(f"{k}={v}" for k, v in sorted(c.env_kwargs.items()) if k != "jacobian")]
            )
            members[:] = [dataclasses.replace(m, label=f"{m.label} @ {tag}") for m in members]
    return list(groups.values())


def _summary(episodes: list[dict[str, Any]], metrics: Sequence[str] = AGENT_METRICS) -> dict[str, Any]:
    """Per metric its mean, 95 % t-interval and number of finite values; and the diverged count."""
    out: dict[str, Any] = {}
    for name in metrics:
        values = [e[name] for e in episodes]
        mean, lo, hi = stats.mean_ci(values)
        out[name] = {"mean": mean, "ci95": [lo, hi], "n": int(np.isfinite(values).sum())}
    out["diverged"] = int(sum(e["diverged"] for e in episodes))
    return out


def _reduction(base, new):
    return 1.0 - np.mean(new) / np.mean(base)


def _gap_closed(base_prime, base_jr, res_prime):
    return (np.mean(base_prime) - np.mean(res_prime)) / (np.mean(base_prime) - np.mean(base_jr))


def _comparisons(group: list[Contender], episodes: dict[str, list[dict]], n_resamples: int) -> list[dict]:
    """Each residual policy against the analytic controller of its Jacobian, in one group."""
    baselines = {c.jacobian: c.label for c in group if c.kind == "analytic"}
    by_label = {c.label: episodes[c.name] for c in group}

    def series(label, name):
        return [e[name] for e in by_label[label]]

    out = []
    for c in group:
        if c.kind != "residual" or c.jacobian not in baselines:
            continue
        base = baselines[c.jacobian]
        red = stats.bootstrap_ci(
            _reduction, [series(base, "force_rmse"), series(c.label, "force_rmse")], n_resamples
        )
        entry: dict[str, Any] = {
            "agent": c.label,
            "baseline": base,
            "force_rmse_reduction": {"estimate": red[0], "ci95": [red[1], red[2]]},
        }
        worse = []
        for axis in ("err_x", "err_z"):
            mean, lo, hi = stats.mean_ci(np.subtract(series(c.label, axis), series(base, axis)))
            entry[f"{axis}_change"] = {"mean": mean, "ci95": [lo, hi]}
            if mean > 0:
                worse.append(axis)
        entry["position_error_worse_on"] = worse
        entry["target_met"] = bool(red[0] >= TARGET_FORCE_REDUCTION and not worse)
        if c.jacobian == "JR_prime" and "JR" in baselines:
            jr = baselines["JR"]
            gap = stats.bootstrap_ci(
                _gap_closed,
                [series(base, "force_rmse"), series(jr, "force_rmse"), series(c.label, "force_rmse")],
                n_resamples,
            )
            entry["jr_gap_closed"] = {
                "estimate": gap[0],
                "ci95": [gap[1], gap[2]],
                "gap_N": float(np.mean(series(base, "force_rmse")) - np.mean(series(jr, "force_rmse"))),
            }
        out.append(entry)
    return out


def evaluate_agents(
    out_dir: Path,
    agent_paths: Sequence[str | Path],
    seeds: Sequence[int] = tuple(range(1000, 1020)),
    episode_seconds: float | None = None,
    settle_seconds: float = SETTLE_SECONDS,
    workers: int | None = None,
    n_resamples: int = 10_000,
    progress: bool = True,
    ray_address: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) the saved policies and their analytic baselines on ``seeds``; write and
    return the report.

    Args:
        out_dir: results folder of kind ``"agent_eval"`` (resumable: ``episodes/`` holds one file
            per episode; :func:`results_folder`: a folder of other files is refused).
        agent_paths: saved policies (run folders, agent folders or ``model.zip`` files).
        seeds: evaluation seeds, one episode each, the same for every agent.
        episode_seconds: episode length [s]; default each policy's own.
        settle_seconds: leading part of each episode left out of the metrics [s].
        workers: worker processes (default: all cores).
        n_resamples: bootstrap resamples for the reduction and gap-closure intervals.
        ray_address: run the episodes as Ray tasks (:func:`run_all`); ``None``: worker processes.

    Returns:
        A JSON-ready report: settings, per-agent summaries and per-seed values, comparisons.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise DualArmError("give at least one seed")
    if episode_seconds is not None:
        episode_seconds = _check_duration(episode_seconds)
    groups = agent_contenders(agent_paths, episode_seconds)
    contenders = [c for g in groups for c in g]
    settle_seconds = check_settle_seconds(settle_seconds, min(map(_episode_seconds, contenders)))
    with results_folder(out_dir, "agent_eval") as out_dir:
        keys = run_all(out_dir, contenders, seeds, workers, progress, ray_address, kind="agent_eval")
        strict = SETTLE_RULES["agents"]
        episodes = {
            c.name: [load_metrics(out_dir, c, s, settle_seconds, strict, keys[c.name]) for s in seeds]
            for c in contenders
        }
    report = {
        "settings": [
            {
                "env_id": g[0].env_id,
                "env_kwargs": {k: v for k, v in g[0].env_kwargs.items() if k != "jacobian"},
            }
            for g in groups
        ],
        "seeds": seeds,
        "settle_seconds": settle_seconds,
        "metric_samples": f"logged at {LOG_HZ:g} Hz, time {'>' if strict else '>='} settle_seconds",
        "target": f"force RMSE >= {TARGET_FORCE_REDUCTION:.0%} below the same-Jacobian analytic baseline "
        "with mean |e_x| and |e_z| no larger than the baseline's",
        "agents": [
            {
                "label": c.label,
                "kind": c.kind,
                "jacobian": c.jacobian,
                "env_id": c.env_id,
                "env_kwargs": c.env_kwargs,
                "source": c.agent_path,
                "summary": _summary(episodes[c.name]),
                "episodes": episodes[c.name],
            }
            for c in contenders
        ],
        "comparisons": [e for g in groups for e in _comparisons(g, episodes, n_resamples)],
    }
    write_report(report, out_dir)
    return report


def _episode_seconds(c: Contender) -> float:
    """The episode length of ``c``'s env [s]: its own setting, else the env's default."""
    from dualarm_gym.config import EnvConfig

    default = next(f.default for f in dataclasses.fields(EnvConfig) if f.name == "episode_seconds")
    return float(c.env_kwargs.get("episode_seconds", default))


def _cell(stat: dict[str, Any], scale: float, digits: int) -> str:
    mean, (lo, hi) = stat["mean"], stat["ci95"]
    if not np.isfinite(mean):
        return "n/a"
    return f"{mean * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]"


def format_table(report: dict[str, Any]) -> str:
    """The agent report as a Markdown table (mean [95 % CI] over seeds) plus the comparison lines."""
    digits = {
        "force_rmse": 2,
        "reading_rmse": 2,
        "out_of_contact": 1,
        "err_x": 2,
        "err_z": 2,
        "episode_return": 0,
    }
    head = ["agent"] + [f"{METRICS[m][0]} [{METRICS[m][1]}]" for m in AGENT_METRICS] + ["diverged"]
    rows = []
    n = len(report["seeds"])
    for a in report["agents"]:
        s = a["summary"]
        cells = [_cell(s[m], METRICS[m][2], digits[m]) for m in AGENT_METRICS]
        rows.append([a["label"], *cells, f"{s['diverged']}/{n}"])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = [
        "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |" for r in [head, *rows]
    ]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for c in report["comparisons"]:
        r = c["force_rmse_reduction"]
        lo, hi = r["ci95"]
        red = f"{r['estimate']:.1%} [{lo:.1%}, {hi:.1%}]"
        text = f"- {c['agent']} vs {c['baseline']}: force RMSE reduction {red}"
        for axis in ("err_x", "err_z"):
            d = c[f"{axis}_change"]
            text += f"; {METRICS[axis][0]} change {d['mean'] * 1000:+.2f} mm"
            text += f" [{d['ci95'][0] * 1000:+.2f}, {d['ci95'][1] * 1000:+.2f}]"
        text += f"; target {'met' if c['target_met'] else 'NOT met'}"
        lines.append(text)
        if "jr_gap_closed" in c:
            g = c["jr_gap_closed"]
            lines.append(
                f"- {c['agent']} closes {g['estimate']:.1%} [{g['ci95'][0]:.1%}, {g['ci95'][1]:.1%}] of the "
                f"JR_prime-vs-JR force-RMSE gap ({g['gap_N']:.2f} N)"
            )
    return "\n".join(lines)


def _agent_csv(report: dict[str, Any]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    header = ["agent", "kind", "jacobian", "env_id", "n_seeds", "diverged"]
    for m in AGENT_METRICS:
        header += [f"{m}_mean", f"{m}_ci95_lo", f"{m}_ci95_hi"]
    writer.writerow(header)
    for a in report["agents"]:
        s = a["summary"]
        row = [a["label"], a["kind"], a["jacobian"], a["env_id"], len(report["seeds"]), s["diverged"]]
        for m in AGENT_METRICS:
            row += [repr(s[m]["mean"]), repr(s[m]["ci95"][0]), repr(s[m]["ci95"][1])]
        writer.writerow(row)
    return buffer.getvalue()


def _plot_png(report: dict[str, Any]) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    shown = [m for m in AGENT_METRICS if m != "episode_return"]
    fig = Figure(figsize=(3.2 * len(shown), 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    labels = [a["label"] for a in report["agents"]]
    colors = ["#777777" if a["kind"] == "analytic" else "#1f77b4" for a in report["agents"]]
    for ax, m in zip(fig.subplots(1, len(shown)), shown, strict=True):
        label, unit, scale = METRICS[m]
        means = np.array([a["summary"][m]["mean"] for a in report["agents"]]) * scale
        cis = np.array([a["summary"][m]["ci95"] for a in report["agents"]]) * scale
        err = np.nan_to_num(np.abs(np.stack([means - cis[:, 0], cis[:, 1] - means])))
        ax.bar(range(len(labels)), means, yerr=err, color=colors, capsize=3)
        ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=7)
        ax.set_title(f"{label} [{unit}]", fontsize=9)
    envs = ", ".join(s["env_id"] for s in report["settings"])
    fig.suptitle(f"{envs}: mean and 95 % CI over {len(report['seeds'])} seeds", fontsize=9)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    return buffer.getvalue()


def write_report(report: dict[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """Write ``table.md``, ``summary.csv``, ``report.json`` and ``metrics.png`` into ``out_dir``,
    a results folder of kind ``"agent_eval"`` (:func:`results_folder`)."""
    out = Path(out_dir)
    names = {"table": "table.md", "csv": "summary.csv", "json": "report.json", "plot": "metrics.png"}
    contents: dict[str, bytes | str] = {
        names["table"]: format_table(report) + "\n",
        names["csv"]: _agent_csv(report),
        names["json"]: json_text(report),
        names["plot"]: _plot_png(report),
    }
    write_results(out, "agent_eval", contents)
    return {k: out / v for k, v in names.items()}


# -- command line ------------------------------------------------------------------------------


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``low``, else an argument error that names the value."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value

    return parse


def _settle_type(text: str) -> float:
    """An argparse ``type`` for ``--settle-seconds``: a finite float >= 0 (the episode's length,
    which it must be shorter than, is checked where it is known)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(
            f"must be finite, >= 0 and shorter than the episode [s], got {text!r}"
        )
    return value


def build_parser(prog: str = "dualarm-eval") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--agent",
        action="append",
        metavar="PATH",
        help="a trained policy (run folder, agent folder or model .zip), repeatable: score it beside "
        "the analytic JR and JR_prime controllers at its settings",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="results folder: a new or empty one, or one of the same kind of evaluation to resume "
        "(default results/eval; results/agent_eval with --agent)",
    )
    sweep = "the J_R/J'_R comparison only (without --agent)"
    parser.add_argument("--tasks", nargs="+", help=f"default: table cabinet mobile_table; {sweep}")
    parser.add_argument("--jacobians", nargs="+", help=f"default: JR JR_prime; {sweep}")
    parser.add_argument("--rates", nargs="+", type=int, help=f"control rates [Hz], default 125 1000; {sweep}")
    parser.add_argument("--gains", nargs="+", help=f"gain presets, default paper tuned; {sweep}")
    parser.add_argument(
        "--video", action="store_true", help=f"also render one MP4 per case (headless); {sweep}"
    )
    parser.add_argument("--seeds", type=int_at_least(1), help="number of seeds (default 3; 20 with --agent)")
    parser.add_argument(
        "--seed-start", type=int_at_least(0), help="first seed (default 0; 1000 with --agent: held out)"
    )
    parser.add_argument(
        "--episode-seconds",
        "--duration",
        dest="episode_seconds",
        type=float,
        help="episode length [s] (default 30; with --agent, the agents' own)",
    )
    parser.add_argument(
        "--settle-seconds",
        type=_settle_type,
        help=f"leading time left out of the metrics [s], >= 0 and shorter than the episode (default "
        f"{SETTLE_SECONDS:g}; samples from it on; with --agent, after it; not with --heldout)",
    )
    parser.add_argument(
        "--workers", type=int_at_least(1), default=None, help="worker processes (default: all cores)"
    )
    parser.add_argument(
        "--ablation",
        action="store_true",
        help="the robot-side ablation instead (dualarm_gym.ablation: paper gains, both experiments, "
        "J_R and J'_R, both projectors, ideal to robot='fri'); default folder results/ablation",
    )
    parser.add_argument(
        "--heldout",
        action="store_true",
        help="the held-out comparison instead (dualarm_gym.heldout: the randomised FRI robot's held-out "
        "conditions; analytic presets, best constant residual, per-condition oracle, residual, "
        "VICES-style and delta-pose PPO; table and cabinet; 30 seeds from 1000 unless --seeds/--seed-start); "
        "default folder results/heldout",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run the episodes as Ray tasks (pip install 'dualarm_gym[ray]'): on an embedded local Ray "
        "with --workers CPUs, or on the cluster at ADDRESS ('auto', 'ray://host:10001'); the default is "
        "worker processes on this machine",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    agent_mode = bool(args.agent)
    n_seeds = args.seeds if args.seeds is not None else (20 if agent_mode else 3)
    seed_start = args.seed_start if args.seed_start is not None else (1000 if agent_mode else 0)
    seeds = tuple(range(seed_start, seed_start + n_seeds))
    settle = SETTLE_SECONDS if args.settle_seconds is None else args.settle_seconds
    try:
        if args.heldout:
            if agent_mode or args.ablation:
                raise DualArmError("--heldout scores its own rows; give no --agent or --ablation")
            if args.settle_seconds is not None:
                raise DualArmError(
                    f"--heldout scores every row after the first {SETTLE_SECONDS:g} s, as its "
                    f"policies' cards do; give no --settle-seconds (got {args.settle_seconds:g})"
                )
            if args.episode_seconds is not None:
                raise DualArmError(
                    "--heldout runs the episode length its policies were trained on; give no "
                    f"--episode-seconds (got {args.episode_seconds:g})"
                )
            from dualarm_gym import heldout

            n = args.seeds if args.seeds is not None else len(heldout.SEEDS)
            start = args.seed_start if args.seed_start is not None else heldout.SEEDS[0]
            report = heldout.heldout(
                args.out or Path("results/heldout"),
                seeds=range(start, start + n),
                tasks=args.tasks or tuple(heldout.TASK_IDS),
                workers=args.workers,
            )
            print(heldout.format_report(report))
        elif args.ablation:
            if agent_mode:
                raise DualArmError("--ablation scores the analytic controllers; give no --agent")
            from dualarm_gym import ablation

            out = args.out or Path("results/ablation")
            duration = _check_duration(30.0 if args.episode_seconds is None else args.episode_seconds)
            ablation.run(
                out,
                seeds,
                duration,
                args.workers,
                settle_seconds=check_settle_seconds(settle, duration),
            )
            print(f"results in {out}/")
        elif agent_mode:
            given = [
                f"--{k}" for k in ("tasks", "jacobians", "rates", "gains") if getattr(args, k) is not None
            ]
            if args.video:
                given.append("--video")
            if given:
                raise DualArmError(
                    f"{given} apply to the J_R/J'_R comparison; with --agent the analytic rows take "
                    "each agent's settings"
                )
            out = args.out or Path("results/agent_eval")
            report = evaluate_agents(
                out,
                args.agent,
                seeds,
                args.episode_seconds,
                settle,
                args.workers,
                ray_address=args.ray,
            )
            for s in report["settings"]:
                print(f"{s['env_id']} {s['env_kwargs']}, seeds {seeds[0]}..{seeds[-1]}")
            print(format_table(report))
            print(f"results in {out}/")
        else:
            out = args.out or Path("results/eval")
            evaluate(
                out,
                args.tasks or ("table", "cabinet", "mobile_table"),
                args.jacobians or ("JR", "JR_prime"),
                args.rates or (125, 1000),
                args.gains or ("paper", "tuned"),
                seeds,
                30.0 if args.episode_seconds is None else args.episode_seconds,
                args.workers,
                args.video,
                settle_seconds=settle,
                ray_address=args.ray,
            )
            print(f"results in {out}/")
    except DualArmError as err:
        parser.error(str(err))
    except KeyboardInterrupt:  # what was finished is kept (see worker_pool's note)
        return 128 + signal.SIGINT
    return 0


if __name__ == "__main__":
    sys.exit(main())
