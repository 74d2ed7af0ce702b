"""RMA's student: a policy that infers the conditions its teacher was told, from its own history.

Rapid Motor Adaptation (Kumar, Fu, Pathak and Malik 2021) trains in two phases. Phase 1 is the
teacher (:class:`~dualarm_gym.agents.privileged.TeacherPolicy`, ``privileged: teacher``): PPO
whose policy ``pi(x, z)`` sees the robot's observation ``x`` and an encoding ``z = mu(e)`` of the
episode's drawn conditions ``e``. Phase 2, here, fits an adaptation module ``phi`` that estimates
``z`` from the last :data:`HISTORY` observations and actions, ``z_hat = phi(x_{t-H+1..t},
a_{t-H..t-1})``, by regression on ``z`` along rollouts on the training conditions in which the
student itself acts (``pi(x, z_hat)``; the first rollout is the teacher's own, with the true
``z``), all rollouts kept (DAgger's aggregation). ``pi`` and ``mu`` stay frozen. The student
:class:`StudentAgent` then acts on what a robot senses alone.

A student's folder holds the teacher's ``model.zip`` and ``vecnormalize.pkl``, the module's
``adaptation.pt`` and an ``agent.json`` with ``"algo": "RMA"``; ``dualarm_gym.agents.load``
reads it. ``python -m dualarm_gym.agents.adaptation --teacher RUN --out DIR`` trains one; an
interrupted run resumes from its last finished rollout.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import io
import json
import math
import pickle
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dualarm_gym.agents.agent_files import (
    META_FILE,
    MODEL_FILE,
    VECNORM_FILE,
    AgentSnapshot,
    DamagedAgent,
    read_agent,
    read_meta,
    read_vec_normalize,
)
from dualarm_gym.agents.observations import check_obs
from dualarm_gym.console import say
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_bytes, atomic_write_json

HISTORY = 32  # control steps of (observation, previous action) the student sees: 0.256 s at 125 Hz
WIDTH = 32  # the adaptation module's channels
MODULE_FILE = "adaptation.pt"
CONFIG_FILE = "config.json"


class AdaptationModule(torch.nn.Module):
    """``phi``: a window of ``(history, n_obs + n_act)`` normalised observations and actions to an
    estimate of the teacher's ``z``, as RMA's: each step embedded by one linear layer, then two
    temporal convolutions (kernel 8 stride 4, kernel 5), then a linear layer and ``tanh`` (``z``'s
    range). The convolutions share their weights over time: about 16k weights, where an MLP over
    the flattened window needed 115k and learned the few hundred training episodes by heart
    (measured: its ``z`` error on new training-condition episodes exceeded ``z``'s own variance)."""

    def __init__(self, n_obs: int, n_act: int, latent: int, history: int = HISTORY, width: int = WIDTH):
        super().__init__()
        self.shape = (int(history), int(n_obs) + int(n_act))
        act = torch.nn.ELU
        self.embed = torch.nn.Sequential(torch.nn.Linear(self.shape[1], width), act())
        self.temporal = torch.nn.Sequential(
            torch.nn.Conv1d(width, width, 8, stride=4), act(), torch.nn.Conv1d(width, width, 5), act()
        )
        steps = (int(history) - 8) // 4 + 1 - 4
        if steps < 1:
            raise DualArmError(f"the adaptation module needs a history of at least 24 steps, got {history}")
        self.head = torch.nn.Sequential(torch.nn.Linear(width * steps, latent), torch.nn.Tanh())
        self.config = {
            "n_obs": int(n_obs),
            "n_act": int(n_act),
            "latent": int(latent),
            "history": int(history),
            "width": int(width),
        }

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        x = self.embed(window).transpose(-1, -2)  # (n, width, history)
        return self.head(self.temporal(x).flatten(start_dim=-2))


@dataclass
class StudentState:
    """The student's memory of a batch of episodes: each one's window, and its last action."""

    window: np.ndarray  # (n, HISTORY, n_obs + n_act), the newest last
    last_action: np.ndarray  # (n, n_act)


class StudentAgent:
    """The RMA student: its teacher's policy ``pi(x, z_hat)``, ``z_hat`` from its own history.

    ``predict(obs, state, episode_start, deterministic)`` as SB3's: the state
    (:class:`StudentState`) holds each episode's window; ``episode_start`` true (or ``state=None``)
    starts an episode with a window of zeros. The action is ``pi``'s mean (the policy's
    deterministic action), clipped to ``[-1, 1]`` as SB3 clips it.

    Args:
        teacher: the teacher's PPO model (policy :class:`~dualarm_gym.agents.privileged.TeacherPolicy`).
        vec_normalize: the teacher's ``VecNormalize``; its statistics of the robot's entries.
        module: the fitted :class:`AdaptationModule`.
        env_id, env_kwargs: the env the teacher was trained on.
        meta: ``agent.json``'s contents.
        path: where it was loaded from (named in errors).
    """

    def __init__(
        self,
        teacher,
        vec_normalize,
        module: AdaptationModule,
        env_id: str,
        env_kwargs: dict[str, Any],
        meta: dict[str, Any] | None = None,
        path: str | None = None,
    ):
        self.model = teacher
        self.vec_normalize = vec_normalize
        self.module = module.eval()
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs)
        self.meta = dict(meta or {})
        self.path = path
        policy = teacher.policy
        self.n_private = int(policy.n_private)
        self.n_obs = int(teacher.observation_space.shape[0]) - self.n_private
        self.n_act = int(teacher.action_space.shape[0])
        if module.config["n_obs"] != self.n_obs or module.config["n_act"] != self.n_act:
            raise DualArmError(
                f"the adaptation module takes {module.config['n_obs']} observation and "
                f"{module.config['n_act']} action entries; its teacher has {self.n_obs} and {self.n_act}"
            )

    # -- the pieces, shared by predict and by the training rollouts -----------------------
    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """``(n, n_obs + n_private)`` or ``(n, n_obs)`` raw observations: ``(n, n_obs + n_private)``
        as the teacher saw them (a missing private part as zeros)."""
        if obs.shape[-1] == self.n_obs:
            obs = np.concatenate([obs, np.zeros((obs.shape[0], self.n_private), np.float32)], axis=1)
        return self.vec_normalize.normalize_obs(obs.astype(np.float32))

    def true_z(self, normalized: np.ndarray) -> np.ndarray:
        """The teacher's ``z`` of normalised observations that carry the conditions."""
        with torch.no_grad():
            private = torch.as_tensor(normalized[:, self.n_obs :], dtype=torch.float32)
            return self.model.policy.mlp_extractor.encode(private).numpy()

    def push(self, state: StudentState | None, normalized: np.ndarray, starts) -> StudentState:
        """The window with this step's observation in it (new episodes: zeros before it)."""
        n = normalized.shape[0]
        if state is None or state.window.shape[0] != n:
            state = StudentState(
                np.zeros((n, HISTORY, self.n_obs + self.n_act), np.float32),
                np.zeros((n, self.n_act), np.float32),
            )
        elif starts is not None and np.any(starts):
            fresh = np.broadcast_to(np.asarray(starts, bool), (n,))
            state.window[fresh] = 0.0
            state.last_action[fresh] = 0.0
        state.window = np.roll(state.window, -1, axis=1)
        state.window[:, -1, : self.n_obs] = normalized[:, : self.n_obs]
        state.window[:, -1, self.n_obs :] = state.last_action
        return state

    def estimate_z(self, state: StudentState) -> np.ndarray:
        with torch.no_grad():
            return self.module(torch.as_tensor(state.window)).numpy()

    def act(self, normalized: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``pi``'s deterministic action for the robot's normalised entries and a ``z``."""
        policy = self.model.policy
        with torch.no_grad():
            x = torch.as_tensor(normalized[:, : self.n_obs], dtype=torch.float32)
            latent = policy.mlp_extractor.forward_with(x, torch.as_tensor(z, dtype=torch.float32))
            mean = policy.action_net(latent).numpy()
        return np.clip(mean, -1.0, 1.0).astype(np.float32)

    # -- SB3's interface -------------------------------------------------------------------
    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        source = "" if self.path is None else f" {self.path!r}"
        owner = f"RMA student{source} (trained on {self.env_id}, observation shape ({self.n_obs},))"
        obs = check_obs(obs, (self.n_obs,), owner).astype(np.float32)
        batch = obs.reshape(-1, self.n_obs)
        normalized = self.normalize(batch)
        state = self.push(state, normalized, episode_start)
        action = self.act(normalized, self.estimate_z(state))
        state.last_action = action.copy()
        return (action[0] if obs.ndim == 1 else action), state

    @property
    def num_timesteps(self) -> int:
        return int(self.meta.get("num_timesteps", self.model.num_timesteps))

    def __repr__(self) -> str:
        return f"StudentAgent(env_id={self.env_id!r}, env_kwargs={self.env_kwargs!r})"


def _read_agent(folder: Path, what: str):
    """``(PPO model, VecNormalize, agent.json)`` of the agent folder ``folder``."""
    from stable_baselines3 import PPO

    for name in (MODEL_FILE, VECNORM_FILE, META_FILE):
        if not (folder / name).is_file():
            raise DualArmError(f"{what} folder {str(folder)!r} has no {name}")
    try:
        meta = json.loads((folder / META_FILE).read_text())
        model = PPO.load(folder / MODEL_FILE, device="cpu")
        with open(folder / VECNORM_FILE, "rb") as f:
            vec_normalize = pickle.load(f)
    except Exception as e:  # zipfile, torch, json and pickle errors alike mean unreadable files
        raise DualArmError(f"cannot read the {what} in {str(folder)!r}: {e!r}") from e
    return model, vec_normalize, meta


def _load_teacher(folder: Path):
    model, vec_normalize, meta = _read_agent(folder, "RMA teacher")
    if meta.get("privileged") != "teacher":
        raise DualArmError(
            f"{str(folder)!r} is not an RMA teacher (its agent.json says privileged "
            f"{meta.get('privileged', 'none')!r}; train one with train/hyperparams/heldout_teacher.yml)"
        )
    return model, vec_normalize, meta


def load_student(folder: str | Path | AgentSnapshot) -> StudentAgent:
    """The student saved in ``folder`` (``agent.json`` with ``"algo": "RMA"``), or in its files as
    read once (:class:`~dualarm_gym.agents.agent_files.AgentSnapshot`).

    Raises:
        DamagedAgent: a file is missing, empty, truncated or holds another module than its
            teacher's (the message names the file and what is wrong).
    """
    from stable_baselines3 import PPO

    snap = folder if isinstance(folder, AgentSnapshot) else read_agent(folder)
    for role in (MODEL_FILE, VECNORM_FILE, META_FILE, MODULE_FILE):
        if role not in snap.files:
            raise DamagedAgent(f"RMA student folder {snap.source!r} has no {role}")
    meta = read_meta(snap)
    vec_normalize = read_vec_normalize(snap)
    try:
        model = PPO.load(io.BytesIO(snap.files[MODEL_FILE]), device="cpu")
    except Exception as e:  # zipfile, torch and json errors alike mean an unreadable model
        raise DamagedAgent(f"cannot read the RMA student's model {snap.where(MODEL_FILE)!r}: {e!r}") from e
    where = snap.where(MODULE_FILE)
    data = snap.files[MODULE_FILE]
    if not data:
        raise DamagedAgent(
            f"the RMA student's adaptation module {where!r} is empty (0 bytes): train it again"
        )
    try:
        saved = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as e:  # a truncated archive: EOFError, RuntimeError, pickle's errors
        raise DamagedAgent(
            f"the RMA student's adaptation module {where!r} does not read ({len(data)} bytes; truncated or "
            f"not a torch file: {e!r}): train it again"
        ) from e
    try:
        config = saved["config"]
        module = AdaptationModule(
            config["n_obs"], config["n_act"], config["latent"], config["history"], config["width"]
        )
        module.load_state_dict(saved["state_dict"])
        return StudentAgent(
            model, vec_normalize, module, meta["env_id"], meta["env_kwargs"], meta, snap.source
        )
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as e:  # keys, shapes
        raise DamagedAgent(
            f"the RMA student's adaptation module {where!r} does not fit its teacher "
            f"({snap.where(MODEL_FILE)!r}): {e!r}"
        ) from e


# -- phase 2: fitting the adaptation module ----------------------------------------------------


def _rollout(student: StudentAgent, venv, seed: int, use_true_z: bool, stride: int, steps: int):
    """One episode of every env of ``venv`` with the student acting (the teacher, with the true
    ``z``, where ``use_true_z``); ``(windows, z)`` every ``stride`` steps, and the mean reward."""
    venv.seed(seed)
    obs = venv.reset()
    state, starts = None, np.ones(venv.num_envs, bool)
    windows, targets, rewards = [], [], []
    for k in range(steps):
        normalized = student.normalize(obs)
        state = student.push(state, normalized, starts)
        z = student.true_z(normalized)
        if k % stride == stride - 1:
            windows.append(state.window.copy())
            targets.append(z)
        action = student.act(normalized, z if use_true_z else student.estimate_z(state))
        state.last_action = action.copy()
        obs, reward, starts, _ = venv.step(action)
        rewards.append(reward)
    return np.concatenate(windows), np.concatenate(targets), float(np.mean(rewards))


def _error(module: AdaptationModule, windows: np.ndarray, targets: np.ndarray) -> float:
    """The mean squared error of ``module``'s ``z`` on ``windows``."""
    with torch.no_grad():
        return float(torch.nn.functional.mse_loss(module(torch.as_tensor(windows)), torch.as_tensor(targets)))


VALIDATION = 0.2  # the share of each rollout's episodes the fit holds out to stop on


def _fit(
    module: AdaptationModule, windows: np.ndarray, targets: np.ndarray, epochs: int, seed: int, n_envs: int
) -> tuple[float, float]:
    """Adam on the mean squared error of ``z``, stopped early: the last :data:`VALIDATION` of each
    rollout's episodes (window ``i`` is of episode ``i % n_envs``) are held out, and the module
    keeps the weights of the epoch with the lowest error on them. Returns ``(training error,
    held-out error)`` of those weights."""
    torch.manual_seed(seed)
    held = np.arange(len(windows)) % n_envs >= n_envs - max(1, int(round(VALIDATION * n_envs)))
    x, y = torch.as_tensor(windows[~held]), torch.as_tensor(targets[~held])
    optimizer = torch.optim.Adam(module.parameters(), lr=1e-3, weight_decay=1e-4)
    best = (math.inf, math.inf, None)
    for _ in range(epochs):
        module.train()
        order = torch.randperm(len(x))
        total = 0.0
        for i in range(0, len(x), 512):
            idx = order[i : i + 512]
            loss = torch.nn.functional.mse_loss(module(x[idx]), y[idx])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(idx)
        module.eval()
        error = _error(module, windows[held], targets[held])
        if error < best[1]:
            best = (total / len(x), error, copy.deepcopy(module.state_dict()))
    module.load_state_dict(best[2])
    module.eval()
    return best[0], best[1]


def train_student(
    teacher_dir: str | Path,
    out_dir: str | Path,
    iterations: int = 10,
    n_envs: int = 48,
    stride: int = 4,
    epochs: int = 10,
    seed: int = 0,
    progress: bool = True,
) -> StudentAgent:
    """Phase 2 of RMA for the teacher in ``teacher_dir`` (a ``dualarm-train`` run with
    ``privileged: teacher``); the student is written to ``out_dir``.

    Rollout ``k`` runs one episode of ``n_envs`` training-condition envs (seeds ``seed + 50_000 +
    k * n_envs + i``, apart from the teacher's and the evaluation's), the first with the teacher's
    true ``z`` and the others with the student's estimate, and keeps every ``stride``-th window;
    after each, the module is fitted on all windows so far. Each rollout's windows are saved in
    ``out_dir``, so an interrupted run resumes where it stopped, with the same numbers.
    """
    from dualarm_gym.agents.privileged import VecPrivilegedObservation
    from dualarm_gym.agents.vec_env import BatchedVecEnv
    from dualarm_gym.conditions import Conditions

    teacher_dir, out_dir = Path(teacher_dir), Path(out_dir)
    model, vec_normalize, meta = _load_teacher(teacher_dir)
    torch.manual_seed(seed)
    latent = model.policy.mlp_extractor.encoder[0].out_features
    n_private = int(model.policy.n_private)
    n_obs = int(model.observation_space.shape[0]) - n_private
    module = AdaptationModule(n_obs, int(model.action_space.shape[0]), latent)
    student = StudentAgent(model, vec_normalize, module, meta["env_id"], meta["env_kwargs"], meta)
    venv = BatchedVecEnv(meta["env_id"], n_envs, dict(meta["env_kwargs"]))
    venv = VecPrivilegedObservation(venv, Conditions.parse(meta["env_kwargs"].get("conditions")))
    steps = int(venv.get_attr("max_steps", indices=[0])[0])
    out_dir.mkdir(parents=True, exist_ok=True)
    record = {
        "teacher": str(teacher_dir),
        "iterations": iterations,
        "n_envs": n_envs,
        "stride": stride,
        "epochs": epochs,
        "seed": seed,
        "history": HISTORY,
        "rollouts": [],
    }
    config_path = out_dir / CONFIG_FILE
    if config_path.is_file():
        done = json.loads(config_path.read_text())
        if {k: done.get(k) for k in ("teacher", "n_envs", "stride", "epochs", "seed", "history")} != {
            k: record[k] for k in ("teacher", "n_envs", "stride", "epochs", "seed", "history")
        }:
            raise DualArmError(
                f"{str(out_dir)!r} holds a student of other settings: remove it or pick another --out"
            )
        record["rollouts"] = done["rollouts"]
    windows, targets = [], []
    started = time.monotonic()
    for k in range(iterations):
        part = out_dir / f"rollout_{k:02d}.npz"
        if k < len(record["rollouts"]) and part.is_file():
            with np.load(part) as saved:
                windows.append(saved["windows"])
                targets.append(saved["targets"])
            if k == len(record["rollouts"]) - 1:
                module.load_state_dict(torch.load(out_dir / MODULE_FILE, weights_only=True)["state_dict"])
            continue
        t0 = time.monotonic()
        w, z, reward = _rollout(student, venv, seed + 50_000 + k * n_envs, k == 0, stride, steps)
        buffer = _npz_bytes(windows=w, targets=z)
        atomic_write_bytes(part, buffer)
        # new conditions the module has not been fitted on: its error there is out of sample
        unseen = _error(module, w, z) if k > 0 else None
        windows.append(w)
        targets.append(z)
        loss, held_out = _fit(
            module, np.concatenate(windows), np.concatenate(targets), epochs, seed + k, n_envs
        )
        _save_module(out_dir, module)
        record["rollouts"].append(
            {
                "rollout": k,
                "acted_with": "true z" if k == 0 else "estimated z",
                "mean_reward": reward,
                "z_mse_before_fit": unseen,
                "z_mse_after_fit": loss,
                "z_mse_held_out": held_out,
                "z_variance": float(np.mean(np.var(z, axis=0))),
                "env_steps": n_envs * steps,
                "seconds": round(time.monotonic() - t0, 1),
            }
        )
        atomic_write_json(config_path, record)
        if progress:
            say(
                f"rollout {k + 1}/{iterations}: mean reward {reward:.4f} "
                f"({'true' if k == 0 else 'estimated'} z), z error "
                + ("" if unseen is None else f"{unseen:.4f} on it before the fit, ")
                + f"{loss:.4f} after, {held_out:.4f} on its held-out episodes "
                + f"(z variance {record['rollouts'][-1]['z_variance']:.4f}), "
                + f"{time.monotonic() - t0:.0f} s"
            )
    venv.close()
    student_steps = sum(r["env_steps"] for r in record["rollouts"])
    teacher_config = json.loads((teacher_dir / CONFIG_FILE).read_text())
    teacher_seconds = sum(s.get("seconds", 0.0) for s in teacher_config.get("sessions", []))
    for name in (MODEL_FILE, VECNORM_FILE):
        shutil.copyfile(teacher_dir / name, out_dir / name)
    atomic_write_json(
        out_dir / META_FILE,
        {
            **meta,
            "algo": "RMA",
            "teacher": teacher_dir.name,
            "teacher_timesteps": int(model.num_timesteps),
            "student_env_steps": student_steps,
            "num_timesteps": int(model.num_timesteps) + student_steps,
            "history": HISTORY,
            "saved": datetime.datetime.now().isoformat(timespec="seconds"),
            "student_seed": seed,
            "hyperparams_file": teacher_config.get("hyperparams_file"),
            "wall_seconds": round(teacher_seconds + sum(r["seconds"] for r in record["rollouts"]), 1),
        },
    )
    if progress:
        say(f"student written to {out_dir} ({student_steps} env steps, {time.monotonic() - started:.0f} s)")
    return load_student(out_dir)


def _npz_bytes(**arrays) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _save_module(folder: Path, module: AdaptationModule) -> None:
    import io

    buffer = io.BytesIO()
    torch.save({"config": module.config, "state_dict": module.state_dict()}, buffer)
    atomic_write_bytes(folder / MODULE_FILE, buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.agents.adaptation", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--teacher", required=True, help="the teacher's run folder (privileged: teacher)")
    parser.add_argument(
        "--out", required=True, help="the student's folder (resumed if it holds an unfinished run)"
    )
    parser.add_argument("--iterations", type=int, default=10, help="rollouts (default 10)")
    parser.add_argument("--n-envs", type=int, default=48, help="envs per rollout (default 48)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    train_student(
        args.teacher, args.out, args.iterations, args.n_envs, seed=args.seed, progress=not args.no_progress
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
