"""Policy search on the score itself: CMA-ES over a zero-initialised linear gain schedule
(:mod:`dualarm_gym.agents.schedule`), each generation scored on paired, deterministic episodes of
the training conditions, the zero action always a candidate.

The objective of a candidate is the mean return of ``reward="score"`` with
``reward_force="contact"`` (minus the sum of squared contact-force errors after the 1 s ramp, a
lost contact ending the episode at its worst) over ``episodes_per_generation`` training
episodes; every candidate of a generation runs the same episodes (common random numbers: the
generation's ranking is of the candidates, not of the draws), and each generation draws new
ones from the training seeds. All candidates x episodes of a generation are one batched env
(:class:`~dualarm_gym.envs.DualArmVectorEnv`), the schedule acting for every row in one matrix
product, so the search runs at about the batched env's own rate. After the budget, the search's
mean of each generation and the zero action are scored on the validation episodes
(:data:`~dualarm_gym.agents.residual_setup.VALIDATION_SEED`, as PPO's ``best/``) and the best is
written; the zero action wins where nothing beats it::

    python -m dualarm_gym.experiments.policy_search DualArmTable-v0 \\
        --env-kwargs '{"jacobian": "JR", "robot": "fri_tare", "gains": "tuned"}' \\
        --budget 1500000 --out agents/pretrained/heldout/table_JR_search.json

The search's state is written after every generation (``<out>.state``): an interrupted search
resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import pickle
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dualarm_gym.agents.residual_setup import VALIDATION_SEED
from dualarm_gym.agents.schedule import N_FEATURES, LinearScheduleAgent, actions, write_schedule
from dualarm_gym.console import say
from dualarm_gym.errors import DualArmError
from dualarm_gym.storage import atomic_write_bytes
from dualarm_gym.tasks import get_task

# the episodes the search trains on: the training conditions under the score, as score.yml's PPO
TRAINING_ENV: dict[str, Any] = {
    "gains": "tuned",
    "control_hz": 125,
    "episode_seconds": 10,
    "robot": "fri_tare",
    "conditions": "all",
    "split": "train",
    "reward": "score",
    "reward_force": "contact",
}
N_ACTION = 6  # the gains residual


def make_batch(env_id: str, env_kwargs: dict[str, Any], n_rows: int):
    """The batched env a search steps all its rows in (made once, reset for each generation)."""
    return gym.make_vec(env_id, num_envs=n_rows, vectorization_mode="vector_entry_point", **env_kwargs)


def batch_returns(venv, params: np.ndarray, seeds: list[int]) -> np.ndarray:
    """The return of every schedule of ``params`` ``(n, 6, N_FEATURES + 1)`` on every seed:
    ``(n, len(seeds))``, on the first ``n x len(seeds)`` rows of the batched env ``venv`` (row
    ``i k + j``: schedule ``i`` on seed ``j``), each run to its episode's end."""
    n, k = len(params), len(seeds)
    rows_used = n * k
    if rows_used > venv.num_envs:
        raise DualArmError(f"{n} schedules x {k} seeds need {rows_used} envs, the batch has {venv.num_envs}")
    spare = venv.num_envs - rows_used
    venv.reset(seed=[int(s) for s in seeds] * n + [0] * spare)
    rows = np.zeros((venv.num_envs, *params.shape[1:]))
    rows[:rows_used] = np.repeat(params, k, axis=0)
    task_force = get_task(venv.envs[0].config.task).force
    returns = np.zeros(venv.num_envs)
    running = np.zeros(venv.num_envs, dtype=bool)
    running[:rows_used] = True
    while running.any():
        # float32, as the schedule's agent acts (LinearScheduleAgent.predict): the same episodes
        venv.step_batch(actions(rows, venv.observations, task_force).astype(np.float32), running)
        returns[running] += venv.rewards[running]
        running &= ~(venv.terminations | venv.truncations)
    return returns[:rows_used].reshape(n, k)


def search(
    env_id: str,
    env_kwargs: dict[str, Any],
    out: Path,
    budget_steps: int,
    popsize: int = 12,
    episodes_per_generation: int = 4,
    sigma0: float = 0.01,
    validation_episodes: int = 8,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the search; write ``out`` (a schedule agent) and return its record."""
    import cma

    kwargs = {**TRAINING_ENV, **env_kwargs}
    if kwargs.get("split") != "train":
        raise DualArmError(f"the policy search trains on split 'train', got {kwargs.get('split')!r}")
    steps_per_episode = int(round(kwargs["episode_seconds"] * kwargs["control_hz"]))
    per_generation = popsize * episodes_per_generation * steps_per_episode
    if budget_steps < per_generation:
        raise DualArmError(f"budget {budget_steps} is below one generation's {per_generation} env steps")
    dim = N_ACTION * (N_FEATURES + 1)
    if out.exists():
        try:
            theirs = "schedule" in json.loads(out.read_text())
        except (OSError, UnicodeDecodeError, ValueError, TypeError):
            theirs = False
        if not theirs:
            raise DualArmError(f"--out {out} exists and is not a schedule's result file; give a new file")
    state_path = out.with_name(out.name + ".state")
    if state_path.is_file():
        with state_path.open("rb") as f:
            state = pickle.load(f)
        if state["settings"] != (env_id, kwargs, popsize, episodes_per_generation, sigma0, seed):
            raise DualArmError(f"{state_path} is another search's state; remove it to start anew")
    else:
        es = cma.CMAEvolutionStrategy(
            np.zeros(dim), sigma0, {"popsize": popsize, "seed": seed + 1, "verbose": -9}
        )
        state = {"settings": (env_id, kwargs, popsize, episodes_per_generation, sigma0, seed), "es": es,
                 "steps": 0, "seconds": 0.0, "means": [], "history": []}  # fmt: skip
    es = state["es"]
    rng = np.random.default_rng(seed)
    for _ in range(len(state["history"])):  # the same seeds after a resume
        rng.integers(0, 2**31 - 1, episodes_per_generation)
    venv = make_batch(env_id, kwargs, max(popsize * episodes_per_generation, validation_episodes))
    try:
        return _search(state, es, rng, venv, env_id, kwargs, out, budget_steps, per_generation,
                       validation_episodes, steps_per_episode, progress)  # fmt: skip
    finally:
        venv.close()


def _search(state, es, rng, venv, env_id, kwargs, out, budget_steps, per_generation, validation_episodes,
            steps_per_episode, progress) -> dict[str, Any]:  # fmt: skip
    popsize, episodes_per_generation, sigma0, seed = state["settings"][2:]
    dim = N_ACTION * (N_FEATURES + 1)
    state_path = out.with_name(out.name + ".state")
    while state["steps"] + per_generation <= budget_steps:
        t0 = time.perf_counter()
        seeds = [int(s) for s in rng.integers(0, 2**31 - 1, episodes_per_generation)]
        xs = es.ask()
        params = np.array(xs).reshape(popsize, N_ACTION, N_FEATURES + 1)
        returns = batch_returns(venv, params, seeds).mean(axis=1)
        es.tell(xs, list(-returns))  # CMA-ES minimises
        state["steps"] += per_generation
        state["seconds"] += time.perf_counter() - t0
        state["means"].append(np.array(es.mean).tolist())
        state["history"].append({"seeds": seeds, "best": float(returns.max()), "mean": float(returns.mean())})
        atomic_write_bytes(state_path, pickle.dumps(state))
        if progress:
            g = len(state["history"])
            say(f"generation {g}: best {returns.max():.1f}, mean {returns.mean():.1f} "
                f"({state['steps']} env steps, {state['steps'] / state['seconds']:.0f} steps/s)")  # fmt: skip
    # the choice, on the validation episodes (PPO's): every generation's mean and the zero action
    candidates = np.array([np.zeros(dim), *state["means"]]).reshape(-1, N_ACTION, N_FEATURES + 1)
    val_seeds = list(range(VALIDATION_SEED, VALIDATION_SEED + validation_episodes))
    chunk = venv.num_envs // validation_episodes  # candidates per batch
    validation = np.concatenate(
        [
            batch_returns(venv, candidates[i : i + chunk], val_seeds).mean(axis=1)
            for i in range(0, len(candidates), chunk)
        ]
    )
    pick = int(np.argmax(validation))
    record = {
        "budget_steps": budget_steps,
        "env_steps": state["steps"],
        "validation_steps": len(candidates) * validation_episodes * steps_per_episode,
        "seconds": round(state["seconds"], 1),
        "steps_per_second": round(state["steps"] / max(state["seconds"], 1e-9), 1),
        "popsize": popsize,
        "episodes_per_generation": episodes_per_generation,
        "sigma0": sigma0,
        "seed": seed,
        "validation": {
            "seed": VALIDATION_SEED,
            "episodes": validation_episodes,
            "split": "train",
            "returns": [float(v) for v in validation],
        },  # fmt: skip
        "selected_generation": pick,  # 0: the zero action
        "zero_action_won": pick == 0,
        "history": state["history"],
    }
    agent = LinearScheduleAgent(candidates[pick], get_task(_task_of(env_id)).force, env_id, kwargs)
    write_schedule(out, agent, record)
    return record


def _task_of(env_id: str) -> str:
    from dualarm_gym.tasks import env_ids

    return env_ids()[env_id]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.experiments.policy_search", description=__doc__.splitlines()[0]
    )
    parser.add_argument("env_id")
    parser.add_argument("--env-kwargs", default="{}", help="JSON over the training episodes' env kwargs")
    parser.add_argument("--budget", type=int, default=1_500_000, help="env steps of the search")
    parser.add_argument("--popsize", type=int, default=12)
    parser.add_argument("--episodes", type=int, default=4, help="paired training episodes per generation")
    parser.add_argument("--sigma", type=float, default=0.01, help="CMA-ES's initial step size")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the schedule's JSON")
    args = parser.parse_args(argv)
    try:
        kwargs = json.loads(args.env_kwargs)
        if not isinstance(kwargs, dict):
            raise ValueError("not a JSON object")
    except ValueError as e:
        parser.error(f"--env-kwargs must be a JSON object of env kwargs: {e}")
    try:
        record = search(args.env_id, kwargs, args.out, args.budget, args.popsize, args.episodes, args.sigma,
                        seed=args.seed)  # fmt: skip
    except DualArmError as e:
        parser.error(str(e))
    say(f"wrote {args.out}: generation {record['selected_generation']} (0: the zero action), "
        f"{record['env_steps']} env steps in {record['seconds']} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
