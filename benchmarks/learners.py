"""The learners' training rates beside the batched env's own, measured in one run (issue "learning
that fits its score": policy search at >= 90 % of the batched env's rate, PPO at >= 60 %).

The env is the learners' own: ``DualArmTable-v0`` on the FRI robot with the F/T tare, the tuned
preset, every randomised condition of the training split and ``reward="score"``
(:data:`dualarm_gym.experiments.policy_search.TRAINING_ENV`). Its rate is the batched env's
``step_batch`` with zero actions at each learner's batch size (32 envs for PPO's
``score.yml``, popsize x episodes for the search), median of repeats; each learner's rate is
env steps over the wall time of its own training loop (PPO: ``TrainResult.steps_per_second``,
its evaluations and updates included; the search: its generations, its validation excluded).
The verdict compares it with the env's rate in that same loop, its env steps over the time of
the batched env's native steps there (PPO: in its rollouts; the search: in its generations): the
share of the loop's time the env steps, free of the machine's drift, which moved the env's rate
alone by 20-30 % between the measurements before and after one learner.
PPO runs as long as a shipped run (``score.yml``'s ``n_timesteps``, 600k): a shorter one would be
its critic burn-in alone (100k), whose updates are cheaper, with an evaluation more per step.
The slower residual PPO (``ppo_hold``: ``score_hold.yml``, each action held 5 cycles) is timed the
same way, for its file's 360k decisions (1.8M env steps); its rate counts env steps (control cycles).
PPO's line also gives its rate without its evaluations (the search's leaves its validation out)
and where its time goes (:func:`ppo_breakdown`). ``--ppo-set KEY=VALUE`` times PPO with one of
``score.yml``'s settings changed in every env's section (``n_envs``, ``n_steps``, ...): a rate
only, of a configuration that no shipped run was trained with. Every learner is measured three
times (``--search-repeats``, ``--ppo-repeats``), and its run of the median ratio is kept.

    python -m benchmarks.learners [--env-steps 20000] [--ppo-steps N] [--ppo-hold-steps N]
        [--generations 3] [--search-repeats 3] [--ppo-repeats 3] [--ppo-set n_envs=128 --ppo-set n_steps=16]
    python -m benchmarks.learners --breakdown [--ppo-set rollouts=sb3]   # every-cycle PPO alone
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from dualarm_gym.errors import DualArmError


def env_rate(num_envs: int, steps: int, repeats: int = 3) -> float:
    """The batched env's env steps per second with zero actions (median of ``repeats``)."""
    import gymnasium as gym

    from dualarm_gym.experiments.policy_search import TRAINING_ENV

    venv = gym.make_vec("DualArmTable-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **TRAINING_ENV)  # fmt: skip
    try:
        venv.reset(seed=0)
        zero = np.zeros((num_envs, 6))
        rates = []
        per = max(1, steps // num_envs)
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(per):
                venv.step_batch(zero)
                done = venv.terminations | venv.truncations
                for i in map(int, np.flatnonzero(done)):
                    venv.reset_env(i)
            rates.append(per * num_envs / (time.perf_counter() - t0))
        return statistics.median(rates)
    finally:
        venv.close()


def ppo_config(
    timesteps: int | None, overrides: dict | None = None, folder: Path | None = None, hyper: str = "score.yml"
):
    """The run config of ``train/hyperparams/<hyper>`` (``score.yml``, or ``score_hold.yml``'s
    slower residual) for ``DualArmTable-v0``, with ``overrides`` set in every env's section of a
    copy written into ``folder``."""
    import yaml

    from dualarm_gym.agents import training
    from dualarm_gym.agents.run_config import DEFAULT_HYPERPARAMS

    path = DEFAULT_HYPERPARAMS.with_name(hyper)
    if overrides:
        if folder is None:
            raise ValueError(f"ppo_config: overrides need a folder for the changed copy of {hyper}")
        doc = yaml.safe_load(path.read_text())
        for section in doc.values():
            section.update(overrides)
        path = folder / hyper
        path.write_text(yaml.safe_dump(doc))
    return training.make_config("DualArmTable-v0", timesteps=timesteps, hyperparams=path)


def ppo_rate(timesteps: int | None, overrides: dict | None = None, hyper: str = "score.yml") -> dict:
    """PPO of ``train/hyperparams/<hyper>`` (with ``overrides``) for ``timesteps`` of SB3's
    timesteps (``None``: its ``n_timesteps``; decisions of ``action_hold`` env steps), its own rate."""
    from dualarm_gym.agents import training

    with tempfile.TemporaryDirectory() as tmp:
        config = ppo_config(timesteps, overrides, Path(tmp), hyper)
        result = training.train(config, Path(tmp) / "run", progress=False)
    hold = config.ppo.action_hold
    return {"num_envs": config.n_envs, "hyperparams": hyper, "action_hold": hold,
            "timesteps": result.num_timesteps, "env_steps": result.num_timesteps * hold,
            "wall_s": round(result.seconds, 1), "steps_per_s": result.steps_per_second}  # fmt: skip


class _Timers:
    """Seconds spent inside some functions, each call's time added to its key under the keys whose
    calls were running around it (``(key, frozenset of outer keys)``); wrapped in place, then
    restored."""

    def __init__(self, targets: dict[str, tuple[object, str]]):
        self.targets, self.seconds = targets, collections.Counter()
        self._saved: list[tuple[object, str, object]] = []
        self._active: list[str] = []

    def __enter__(self):
        for key, (owner, name) in self.targets.items():
            original = getattr(owner, name)
            self._saved.append((owner, name, original))

            def timed(*args, _f=original, _key=key, **kwargs):
                outer = frozenset(self._active)
                self._active.append(_key)
                t0 = time.perf_counter()
                try:
                    return _f(*args, **kwargs)
                finally:
                    self.seconds[(_key, outer)] += time.perf_counter() - t0
                    self._active.pop()

            setattr(owner, name, timed)
        return self

    def __exit__(self, *exc):
        for owner, name, original in reversed(self._saved):
            setattr(owner, name, original)

    def total(self, key: str, outer: set[str] | None = None) -> float:
        """Time in ``key``'s calls (only those whose outer calls were exactly ``outer``)."""
        return sum(v for (k, o), v in self.seconds.items() if k == key and (outer is None or o == outer))


def ppo_breakdown(timesteps: int | None, overrides: dict | None = None, hyper: str = "score.yml") -> dict:
    """Where PPO's wall time goes, in one run of ``hyper``: its collection (the rollouts, the
    evaluations that SB3's callbacks run inside them apart), the batched env's native steps in it,
    its updates and its evaluations."""
    from stable_baselines3 import PPO
    from stable_baselines3.common import callbacks
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    from dualarm_gym import native
    from dualarm_gym.agents import batched_rollouts

    # SB3's collection, or (rollouts: batched) the module's, which its PPO subclass calls instead
    targets = {"rollouts": (OnPolicyAlgorithm, "collect_rollouts"), "batched": (batched_rollouts, "collect"),
               "updates": (PPO, "train"), "evaluations": (callbacks, "evaluate_policy"),
               "native": (native.BatchStep, "step")}  # fmt: skip
    with _Timers(targets) as t:
        rate = ppo_rate(timesteps, overrides, hyper)
    evaluations = t.total("evaluations")
    collection = t.total("rollouts") + t.total("batched", set())
    seconds = {
        "collection": collection - t.total("evaluations", {"rollouts"}) - t.total("evaluations", {"batched"}),
        "collection_native_steps": t.total("native", {"rollouts"}) + t.total("native", {"batched"}),
        "updates": t.total("updates"),
        "evaluations": evaluations,
    }
    seconds["other"] = rate["wall_s"] - sum(v for k, v in seconds.items() if k != "collection_native_steps")
    rounded = {k: round(v, 1) for k, v in seconds.items()}
    return {**rate, "seconds": rounded, "native_s": round(seconds["collection_native_steps"], 2)}


def search_rate(generations: int, popsize: int = 12, episodes: int = 4) -> dict:
    """The policy search for ``generations`` generations, its own rate, and the time of the
    batched env's native steps in its generations (``native_s``; its validation's left out)."""
    from dualarm_gym import native
    from dualarm_gym.experiments import policy_search

    per_generation = popsize * episodes * 1250
    calls: list[float] = []  # native seconds of each batch_returns call, in order
    with tempfile.TemporaryDirectory() as tmp, _Timers({"native": (native.BatchStep, "step")}) as t:
        original = policy_search.batch_returns

        def counted(*args, **kwargs):
            before = t.total("native")
            try:
                return original(*args, **kwargs)
            finally:
                calls.append(t.total("native") - before)

        policy_search.batch_returns = counted
        try:
            out = Path(tmp) / "s.json"
            budget = generations * per_generation
            record = policy_search.search("DualArmTable-v0", {}, out, budget, popsize=popsize,
                                          episodes_per_generation=episodes, progress=False)  # fmt: skip
        finally:
            policy_search.batch_returns = original
    return {
        "num_envs": popsize * episodes,
        "env_steps": record["env_steps"],
        "wall_s": record["seconds"],
        "steps_per_s": record["steps_per_second"],
        "native_s": round(sum(calls[:generations]), 2),  # the generations come first, then the validation
    }


def measure(
    env_steps: int,
    ppo_steps: int | None,
    generations: int,
    ppo_overrides: dict | None = None,
    ppo_envs: int = 32,
    search_repeats: int = 3,
    hold_steps: int | None = None,
    ppo_repeats: int = 3,
) -> dict:
    """Every rate and the two ratios (PPO's run with ``ppo_envs`` envs: its config's). The batched
    env's rate is measured right before and right after each learner, at its batch size, and
    averaged: this machine's speed drifts within minutes; ``ratio_in_run`` is against the env's
    native steps inside the learner's loop. Each learner is measured several times (the search
    ``search_repeats``, each PPO ``ppo_repeats``) and the run of the median ``ratio_in_run`` kept
    (each in ``"ratios"``): one run of either moves by 0.01-0.02 with the machine."""
    out = {}
    for name, num_envs, run, repeats in (
        ("ppo", ppo_envs, functools.partial(ppo_breakdown, ppo_steps, ppo_overrides), ppo_repeats),
        (
            "ppo_hold",
            ppo_envs,
            functools.partial(ppo_breakdown, hold_steps, ppo_overrides, "score_hold.yml"),
            ppo_repeats,
        ),
        ("search", 48, functools.partial(search_rate, generations), search_repeats),
    ):
        tries = []
        for _ in range(repeats):
            before = env_rate(num_envs, env_steps)
            learner = run()
            after = env_rate(num_envs, env_steps)
            env = 0.5 * (before + after)
            steps = learner["env_steps"]
            in_run = steps / learner["native_s"]  # the env's native steps inside the learner's loop
            tries.append({**learner, "env_steps_per_s": round(env, 1), "ratio": learner["steps_per_s"] / env,
                          "env_before_after": [round(before), round(after)],
                          "env_in_run_per_s": round(in_run, 1),
                          "ratio_in_run": learner["steps_per_s"] / in_run})  # fmt: skip
        ratios = [t["ratio_in_run"] for t in tries]
        kept = tries[ratios.index(statistics.median_low(ratios))]
        out[name] = {**kept, "ratios": [round(r, 3) for r in ratios]}
    for ppo in (out["ppo"], out["ppo_hold"]):
        # like the search's rate, which leaves its validation out: PPO without its evaluations
        training_s = ppo["wall_s"] - ppo["seconds"]["evaluations"]
        ppo["ratio_without_evaluations"] = ppo["env_steps"] / training_s / ppo["env_steps_per_s"]
        ppo["ratio_in_run_without_evaluations"] = ppo["env_steps"] / training_s / ppo["env_in_run_per_s"]
        if ppo_overrides:
            ppo["score_yml_changed"] = dict(ppo_overrides)
    return out


def parse_settings(items: list[str]) -> dict:
    """``["n_envs=128", ...]`` as ``{"n_envs": 128, ...}`` (values read as YAML)."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--ppo-set takes KEY=VALUE (e.g. n_envs=128), got {item!r}")
        out[key] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=20_000, help="env steps per rate measurement")
    parser.add_argument("--ppo-steps", type=int, default=None, help="PPO's env steps (default: score.yml's)")
    parser.add_argument(
        "--ppo-hold-steps",
        type=int,
        default=None,
        help="the held PPO's decisions (default: score_hold.yml's)",
    )
    parser.add_argument("--generations", type=int, default=3, help="the search's generations")
    parser.add_argument("--search-repeats", type=int, default=3, help="the search's measurements (median)")
    parser.add_argument("--ppo-repeats", type=int, default=3, help="each PPO's measurements (median)")
    parser.add_argument("--out", help="write the results as JSON")
    parser.add_argument(
        "--ppo-set", action="append", default=[], metavar="KEY=VALUE",
        help="time PPO with this setting of score.yml changed (repeatable; a rate only, not a trained run)",
    )  # fmt: skip
    parser.add_argument(
        "--breakdown", action="store_true", help="PPO alone: its time in collection, updates, evaluations"
    )
    args = parser.parse_args(argv)
    overrides = parse_settings(args.ppo_set)
    try:
        with tempfile.TemporaryDirectory() as tmp:  # a bad --ppo-set fails here, named
            ppo_envs = ppo_config(args.ppo_steps, overrides, Path(tmp)).n_envs
    except DualArmError as e:
        raise SystemExit(f"--ppo-set: {e}") from None
    if args.breakdown:
        b = ppo_breakdown(args.ppo_steps, overrides)
        t = b["seconds"]
        b["ratio_in_run"] = b["steps_per_s"] / (b["env_steps"] / b["native_s"])
        print(
            f"PPO: {b['timesteps']} env steps in {b['wall_s']} s ({b['steps_per_s']:.0f}/s), "
            f"{b['ratio_in_run']:.2f}x its env's native steps in the same loop"
        )
        print(
            f"  collection {t['collection']} s, of which the batched env's native steps "
            f"{t['collection_native_steps']} s; updates {t['updates']} s; evaluations "
            f"{t['evaluations']} s; the rest (the staggered start, checkpoints) {t['other']} s"
        )
        if args.out:
            Path(args.out).write_text(json.dumps(b, indent=2) + "\n")
        return 0
    for flag, value in (("--search-repeats", args.search_repeats), ("--ppo-repeats", args.ppo_repeats)):
        if value < 1:
            raise SystemExit(f"{flag} must be >= 1, got {value}")
    out = measure(
        args.env_steps, args.ppo_steps, args.generations, overrides, ppo_envs, args.search_repeats,
        args.ppo_hold_steps, args.ppo_repeats,
    )  # fmt: skip
    for name, target in (("ppo", 0.6), ("ppo_hold", 0.6), ("search", 0.9)):
        r = out[name]
        verdict = "met" if r["ratio_in_run"] >= target else "NOT MET"
        print(
            f"{name}: {r['steps_per_s']:.0f} env steps/s training, its env's native steps in the same loop "
            f"{r['env_in_run_per_s']:.0f}/s = {r['ratio_in_run']:.2f}x (target >= {target}: {verdict}); "
            f"the batched env alone ({r['num_envs']} envs) before and after it {r['env_steps_per_s']:.0f}/s "
            f"= {r['ratio']:.2f}x"
        )
        if len(r["ratios"]) > 1:
            each = ", ".join(f"{x:.2f}x" for x in r["ratios"])
            print(f"  the median of {len(r['ratios'])} measurements: {each}")
        if name.startswith("ppo"):
            t = r["seconds"]
            print(
                f"  without its evaluations (as the search's rate leaves its validation out) "
                f"{r['ratio_in_run_without_evaluations']:.2f}x in the loop, "
                f"{r['ratio_without_evaluations']:.2f}x against the env alone; "
                f"its {r['wall_s']} s: collection {t['collection']} s "
                f"(the batched env's native steps {t['collection_native_steps']} s), "
                f"updates {t['updates']} s, evaluations {t['evaluations']} s"
            )
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
