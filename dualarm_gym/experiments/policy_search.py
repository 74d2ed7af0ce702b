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

Two variants, for a base that a zero start does not reach and for conditions beyond training's:

* ``--start FILE`` starts the search's mean at another agent's action (a constant residual's
  file, as the best constant of ``baselines/``, or another schedule), which is then a candidate
  of the choice beside the zero action;
* ``--cvar ALPHA`` scores a candidate by the mean of its worst ``ALPHA`` share of the paired
  episodes, in the search and in the choice (the conditional value at risk; EPOpt, Rajeswaran et
  al. 2017): the search then pays most for the training conditions it handles worst, those
  nearest the edge of the training ranges.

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

from dualarm_gym.agents.observations import check_hold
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


def batch_returns(venv, params: np.ndarray, seeds: list[int], hold: int = 1) -> np.ndarray:
    """The return of every schedule of ``params`` ``(n, 6, N_FEATURES + 1)`` on every seed:
    ``(n, len(seeds))``, on the first ``n x len(seeds)`` rows of the batched env ``venv`` (row
    ``i k + j``: schedule ``i`` on seed ``j``), each run to its episode's end; each decision is
    held ``hold`` control cycles, as the schedule's agent holds it."""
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
    # every row starts at the reset and steps with the others: cycle t is each running row's t-th
    t = 0
    while running.any():
        if t % hold == 0:
            # float32, as the schedule's agent acts (LinearScheduleAgent.predict): the same episodes
            held = actions(rows, venv.observations, task_force).astype(np.float32)
        venv.step_batch(held, running)
        returns[running] += venv.rewards[running]
        running &= ~(venv.terminations | venv.truncations)
        t += 1
    return returns[:rows_used].reshape(n, k)


def cvar(returns: np.ndarray, alpha: float) -> np.ndarray:
    """The mean of the worst ``ceil(alpha k)`` of each row's ``k`` returns (``alpha = 1``: the mean)."""
    returns = np.asarray(returns, dtype=float)
    if not 0.0 < alpha <= 1.0:
        raise DualArmError(f"the CVaR share is in (0, 1] (1: the mean), got {alpha!r}")
    worst = max(1, int(np.ceil(alpha * returns.shape[-1] - 1e-9)))
    return np.sort(returns, axis=-1)[..., :worst].mean(axis=-1)


def start_params(path: Path, env_id: str) -> np.ndarray:
    """The schedule ``(6, N_FEATURES + 1)`` a search starts from: a constant residual's action as the
    bias (``W = 0``: that constant exactly), or another schedule's weights, read from ``path`` as
    the evaluation reads them (:func:`~dualarm_gym.agents.constant.load_constant`).

    Raises:
        DualArmError: the file is unreadable, of another env, or neither a constant nor a schedule.
    """
    from dualarm_gym.agents.constant import ConstantAgent, load_constant

    try:
        agent, made_for, _ = load_constant(path)
    except DualArmError as e:
        raise DualArmError(f"cannot read the search's start {str(path)!r}: {e}") from None
    if made_for != env_id:
        raise DualArmError(f"the start {str(path)!r} was made for {made_for!r}, the search runs {env_id!r}")
    if isinstance(agent, LinearScheduleAgent):
        return np.asarray(agent.params, dtype=float)
    if not isinstance(agent, ConstantAgent):
        raise DualArmError(
            f"the start {str(path)!r} is neither a constant residual ('constant_action') nor a schedule"
        )
    if agent.action.shape != (N_ACTION,) or np.abs(agent.action).max() > 1:
        raise DualArmError(f"{str(path)!r}: 'constant_action' is not {N_ACTION} finite entries in [-1, 1]")
    params = np.zeros((N_ACTION, N_FEATURES + 1))
    params[:, -1] = agent.action  # float32, as the constant's own agent acts
    return params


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
    cvar_alpha: float = 1.0,
    start: Path | None = None,
    hold: int = 1,
) -> dict[str, Any]:
    """Run (or resume) the search; write ``out`` (a schedule agent) and return its record.
    ``cvar_alpha`` < 1 scores the candidates by :func:`cvar`; ``start`` is a file of
    :func:`start_params`; ``hold`` is the control cycles each decision of the schedule is held."""
    import cma

    cvar(np.zeros(1), cvar_alpha)  # the share's check, before anything runs
    hold = check_hold(hold, "a schedule")
    kwargs = {**TRAINING_ENV, **env_kwargs}
    if kwargs.get("split") != "train":
        raise DualArmError(f"the policy search trains on split 'train', got {kwargs.get('split')!r}")
    steps_per_episode = int(round(kwargs["episode_seconds"] * kwargs["control_hz"]))
    per_generation = popsize * episodes_per_generation * steps_per_episode
    if budget_steps < per_generation:
        raise DualArmError(f"budget {budget_steps} is below one generation's {per_generation} env steps")
    dim = N_ACTION * (N_FEATURES + 1)
    x0 = np.zeros(dim) if start is None else start_params(start, env_id).ravel()
    if out.exists():
        try:
            theirs = "schedule" in json.loads(out.read_text())
        except (OSError, UnicodeDecodeError, ValueError, TypeError):
            theirs = False
        if not theirs:
            raise DualArmError(f"--out {out} exists and is not a schedule's result file; give a new file")
    state_path = out.with_name(out.name + ".state")
    # the start by its content (a file changed under the same name is another search)
    settings = (env_id, kwargs, popsize, episodes_per_generation, sigma0, seed, cvar_alpha, x0.tolist(), hold)
    if state_path.is_file():
        with state_path.open("rb") as f:
            state = pickle.load(f)
        if state["settings"] != settings:
            raise DualArmError(f"{state_path} is another search's state; remove it to start anew")
    else:
        es = cma.CMAEvolutionStrategy(x0, sigma0, {"popsize": popsize, "seed": seed + 1, "verbose": -9})
        state = {"settings": settings, "es": es, "steps": 0, "seconds": 0.0, "means": [], "history": []}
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
    popsize, episodes_per_generation, sigma0, seed, alpha, x0, hold = state["settings"][2:]
    dim = N_ACTION * (N_FEATURES + 1)
    state_path = out.with_name(out.name + ".state")
    while state["steps"] + per_generation <= budget_steps:
        t0 = time.perf_counter()
        seeds = [int(s) for s in rng.integers(0, 2**31 - 1, episodes_per_generation)]
        xs = es.ask()
        params = np.array(xs).reshape(popsize, N_ACTION, N_FEATURES + 1)
        returns = cvar(batch_returns(venv, params, seeds, hold), alpha)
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
    # the choice, on the validation episodes (PPO's): the zero action, the start (where it is
    # another), every generation's mean
    starts = [np.zeros(dim)] + ([np.asarray(x0)] if np.any(x0) else [])
    candidates = np.array([*starts, *state["means"]]).reshape(-1, N_ACTION, N_FEATURES + 1)
    val_seeds = list(range(VALIDATION_SEED, VALIDATION_SEED + validation_episodes))
    chunk = venv.num_envs // validation_episodes  # candidates per batch
    validation = np.concatenate(
        [
            cvar(batch_returns(venv, candidates[i : i + chunk], val_seeds, hold), alpha)
            for i in range(0, len(candidates), chunk)
        ]
    )
    pick = int(np.argmax(validation))
    names = ["zero action", "start"][: len(starts)]
    names += [f"generation {g + 1}" for g in range(len(state["means"]))]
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
        "cvar": alpha,  # 1: the mean return
        "hold": hold,  # control cycles per decision
        "start": None if len(starts) == 1 else np.asarray(x0).reshape(N_ACTION, -1).tolist(),
        "validation": {
            "seed": VALIDATION_SEED,
            "episodes": validation_episodes,
            "split": "train",
            "returns": [float(v) for v in validation],
            "candidates": names,
        },  # fmt: skip
        "selected": names[pick],  # the candidate of validation.returns[selected_index]
        "selected_index": pick,
        "selected_generation": max(pick - len(starts) + 1, 0),  # 0: the zero action or the start
        "zero_action_won": pick == 0,
        "start_won": names[pick] == "start",
        "history": state["history"],
    }
    agent = LinearScheduleAgent(candidates[pick], get_task(_task_of(env_id)).force, env_id, kwargs, hold)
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
    parser.add_argument(
        "--cvar",
        type=float,
        default=1.0,
        help="score by the mean of the worst share of the episodes (1: the mean)",
    )
    parser.add_argument("--start", type=Path, help="start at this constant residual's or schedule's action")
    parser.add_argument(
        "--hold", type=int, default=1, help="control cycles each decision is held (25 at 125 Hz: 5 Hz)"
    )
    parser.add_argument("--validation-episodes", type=int, default=8)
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
                        args.validation_episodes, seed=args.seed, cvar_alpha=args.cvar,
                        start=args.start, hold=args.hold)  # fmt: skip
    except DualArmError as e:
        parser.error(str(e))
    say(f"wrote {args.out}: {record['selected']} chosen, "
        f"{record['env_steps']} env steps in {record['seconds']} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
