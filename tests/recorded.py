"""What the suite compares with data recorded on another machine, and how closely.

Two kinds of recorded data are held to: ``tests/data/ideal_episodes.npz`` (observations of one
episode per task, recorded at commit b2e3718 on an Intel Xeon) and the shipped held-out policies'
cards (``agents/pretrained/heldout/*/heldout_metrics.json``, measured on an AMD EPYC on
2026-12-17; the tolerances were measured against the cards' earlier Intel Xeon numbers). Neither
numpy's SIMD dispatch, OpenBLAS's kernels, glibc's libm variants, torch's CPU kernels nor the C
compiler's optimisation level promise the same last bits on another CPU, so these comparisons
carry tolerances, and the tolerances come from a measurement: ``scripts/cross_cpu_drift.py`` runs
the functions below under each variation that stands in for another CPU and prints the largest
deviation from the recorded data (docs/testing.md, "Recorded data on any CPU"). Bit-for-bit
equality is only asserted between two runs on one machine (the determinism tests).

The same functions serve the tests (``tests/test_fri.py``, ``tests/test_heldout.py``) and the
drift script, so the script measures exactly what the tests compare.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_gym  # noqa: F401  (registers the envs)
from dualarm_gym.experiments import cards

IDEAL_EPISODES = Path(__file__).with_name("data") / "ideal_episodes.npz"
IDEAL_ENV_IDS = {
    "table": "DualArmTable-v0",
    "cabinet": "DualArmCabinet-v0",
    "mobile_table": "DualArmMobileTable-v0",
}
SHIPPED_HELDOUT = (
    "table_JR",
    "table_JR_prime",
    "cabinet_JR",
    "cabinet_JR_prime",
    *(f"{case}_best_privileged" for case in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")),
    *(f"{case}_best_recurrent" for case in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")),
    *(f"{case}_best_asymmetric" for case in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")),
    *(f"{case}_best_rma" for case in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")),
)
# the distilled oracles (dualarm_gym.experiments.distill), files with their cards beside them
SHIPPED_DISTILLED = tuple(
    f"baselines/distilled_{case}_best.json"
    for case in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime")
)
CARD_SEEDS = (1000, 1001)
CARD_METRICS = ("force_rmse", "err_x", "err_z", "out_of_contact")

# The tolerances, each from the largest deviation scripts/cross_cpu_drift.py measured (on an AMD
# EPYC against the Intel Xeon recordings, and under every variation and all of them at once);
# docs/testing.md lists the measured values.
#: ideal-robot observations over 150 steps at 1 kHz through the compiled step: ``|got - recorded|
#: <= IDEAL_ATOL + IDEAL_RTOL |recorded|``. Measured: at most 2.9e-11 (the absolute term decides).
IDEAL_ATOL = 1e-9
IDEAL_RTOL = 1e-7
#: the numpy reference was rewritten plainly after the recording, so it is held to the recording
#: more loosely than its cross-CPU drift (measured: 2.8e-17) needs
IDEAL_NUMPY_ATOL = 1e-6
IDEAL_NUMPY_RTOL = 1e-5
#: a card's per-seed metrics of an episode that keeps contact, relative (the card states it).
#: Measured over 30 held-out seeds of the four policies: at most 4.6e-4.
CARD_RTOL = cards.CARD_RTOL
#: an episode out of contact for at least this share of its samples bounces and is chaotic
BOUNCING = cards.BOUNCING
#: such an episode still bounces on another CPU, and its force RMSE stays within this factor of
#: the recorded one. Measured: out of contact 19 % or more where 53-85 % was recorded; force RMSE
#: within a factor 1.6.
BOUNCING_FORCE_FACTOR = 3.0


def ideal_episode(task: str, backend: str) -> np.ndarray:
    """Observations (151, n) of the recorded ideal-robot episode of ``task``: tuned gains, seed 7,
    150 seeded random actions."""
    env = gym.make(IDEAL_ENV_IDS[task], gains="tuned", backend=backend, robot="ideal")
    obs, _ = env.reset(seed=7)
    actions = np.random.default_rng(7).uniform(-1, 1, (150, 6)).astype(np.float32)
    rows = [obs]
    for a in actions:
        rows.append(env.step(a)[0])
    env.close()
    return np.array(rows)


def card_metrics(name: str, seeds=CARD_SEEDS) -> dict[int, dict[str, float]]:
    """``{seed: {metric: value}}`` of the shipped held-out policy ``name`` on held-out ``seeds``,
    through the evaluation's own runner and metrics, as its card was made."""
    from dualarm_gym import agents
    from dualarm_gym.evaluation.metrics import episode_metrics
    from dualarm_gym.evaluation.runner import Contender, run_contender

    folder = agents.PRETRAINED_DIR / "heldout" / name
    if name.endswith(".json"):  # a distilled oracle's file
        _, env_id, env_kwargs = agents.load_constant(folder)
    else:
        agent = agents.load(folder)
        env_id, env_kwargs = agent.env_id, agent.env_kwargs
    c = Contender(name, name, "learned", env_id, {**env_kwargs, "split": "heldout"}, str(folder))
    out = {}
    for seed in seeds:
        ep = run_contender(c, seed)
        m = episode_metrics(ep.log, ep.diverged, ep.episode_return)
        out[seed] = {k: float(m[k]) for k in CARD_METRICS}
    return out


def assert_card_metrics(got: dict[str, float], want: dict[str, float], where) -> None:
    """``got`` reproduces the card's ``want`` for one seed: to :data:`CARD_RTOL` where the recorded
    episode kept contact; where it bounced, it bounces again with a force RMSE within
    :data:`BOUNCING_FORCE_FACTOR`."""
    if want["out_of_contact"] < BOUNCING:
        for key in ("force_rmse", "err_x", "err_z", "out_of_contact"):
            assert abs(got[key] - want[key]) <= CARD_RTOL * abs(want[key]), (where, key, got[key], want[key])
    else:
        assert got["out_of_contact"] >= BOUNCING / 2, (where, "out_of_contact", got, want)
        ratio = got["force_rmse"] / want["force_rmse"]
        assert 1 / BOUNCING_FORCE_FACTOR <= ratio <= BOUNCING_FORCE_FACTOR, (where, "force_rmse", got, want)
