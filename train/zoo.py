"""The residual-gain PPO hyperparameters in RL Baselines3 Zoo's format, generated from ``ppo.yml``.

``ppo.yml`` is the one source; ``zoo_ppo.yml`` beside it is written from it by this module and
shipped, so that the Zoo trains the same PPO on the same envs (install the ``zoo`` extra)::

    python -m rl_zoo3.train --algo ppo --env DualArmTable-v0 --gym-packages dualarm_gym \\
        --conf-file "$(python -m dualarm_gym.train.zoo)"

(``python -m dualarm_gym.train.zoo`` prints the shipped file's path; ``--write FILE`` writes the
file generated from ``--hyperparams`` (default ``ppo.yml``); tests/test_zoo.py checks that the
shipped file is what ``ppo.yml`` generates.) What maps where:

* the PPO arguments, ``n_timesteps`` and ``n_envs`` as they are; ``policy: MlpPolicy`` (as
  ``dualarm-train``'s default);
* ``norm_obs``, ``norm_reward``, ``clip_obs`` into the Zoo's ``normalize`` mapping (the Zoo gives
  VecNormalize PPO's gamma, as we do);
* ``net_arch``, ``activation``, ``log_std_init`` into ``policy_kwargs``, the Python expression the
  Zoo evaluates (its format; ``nn`` is ``torch.nn`` there);
* ``env_kwargs`` as they are;
* the schedule of our trainer (``checkpoint_every``, ``keep_checkpoints``, ``eval_every``,
  ``n_eval_episodes``, ``eval_envs``) and ``torch_threads`` have no place in a Zoo file: they are
  the Zoo's ``--save-freq``, ``--eval-freq``, ``--eval-episodes``, ``--n-eval-envs`` and
  ``--num-threads`` options;
* ``stagger_starts`` and ``stagger_mode`` are ours alone (the batched env's staggered starts);
  the Zoo's own vector env starts every env at the episode's beginning; so is ``rollouts``
  (the Zoo collects with SB3's own ``collect_rollouts``, which ``rollouts: batched`` reproduces
  faster);
* ``privileged`` is ours alone too (the conditions appended for the critic): a file with it
  on has no Zoo form, and is an error; so are ``lr_schedule: linear``, ``zero_init``,
  ``critic_burn_in``, ``fixed_eval_seeds`` and ``action_hold`` (our trainer's; the hold is the
  batched env's, which the Zoo does not step), and a per-entry ``log_std_init``;
  ``target_kl`` is PPO's own and maps as it is.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from dualarm_gym.agents.run_config import DEFAULT_HYPERPARAMS, PPOSettings, load_hyperparams
from dualarm_gym.errors import DualArmError

ZOO_HYPERPARAMS = DEFAULT_HYPERPARAMS.with_name("zoo_ppo.yml")
PPO_ARGS = (
    "n_steps",
    "batch_size",
    "n_epochs",
    "learning_rate",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
)
NORMALIZE_ARGS = ("norm_obs", "norm_reward", "clip_obs")
ZOO_CLI_ONLY = (
    "checkpoint_every",
    "keep_checkpoints",
    "eval_every",
    "n_eval_episodes",
    "eval_envs",
    "torch_threads",
)
# Ours only: the Zoo steps its own vector env (DummyVecEnv or SubprocVecEnv), which cannot start
# its envs spread over the episode as the batched env does; it collects its rollouts with SB3's own
# collect_rollouts, whose rollouts ``rollouts: batched`` collects faster (the same algorithm).
NOT_IN_ZOO = ("stagger_starts", "stagger_mode", "privileged", "rollouts")
# Our trainer's alone, with the value a Zoo run has: any other has no Zoo form (an error).
OURS_ONLY = {"lr_schedule": "constant", "zero_init": False, "critic_burn_in": 0, "fixed_eval_seeds": False,
             "action_hold": 1}  # fmt: skip
# The Zoo's own optional hyperparameters, written only where they differ from its default.
ZOO_OPTIONAL = {"frame_stack": 1, "target_kl": None}
ACTIVATION_CLASSES = {"tanh": "nn.Tanh", "relu": "nn.ReLU"}
HEADER = (
    "# RL Baselines3 Zoo hyperparameters of the residual-gain PPO policies, GENERATED from ppo.yml\n"
    "# by `python -m dualarm_gym.train.zoo --write <this file>`: edit ppo.yml, not this file.\n"
    "#   python -m rl_zoo3.train --algo ppo --env DualArmTable-v0 --gym-packages dualarm_gym \\\n"
    '#       --conf-file "$(python -m dualarm_gym.train.zoo)"\n'
)


def zoo_entry(ppo: PPOSettings, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """One env's entry of a Zoo hyperparameter file."""
    if ppo.privileged != "none":
        raise DualArmError(
            f"privileged {ppo.privileged!r} has no RL Zoo form (the Zoo's env does not append the drawn "
            "conditions for the critic): train it with dualarm-train"
        )
    other = {name: getattr(ppo, name) for name, value in OURS_ONLY.items() if getattr(ppo, name) != value}
    if other or isinstance(ppo.log_std_init, tuple):
        shown = other or {"log_std_init": list(ppo.log_std_init)}  # type: ignore[arg-type]
        raise DualArmError(
            f"{shown} has no RL Zoo form (dualarm-train's own settings): train it with dualarm-train"
        )
    arch = list(ppo.net_arch)
    # an LSTM (lstm_hidden_size > 0) is the Zoo's algo ppo_lstm (sb3-contrib's RecurrentPPO)
    lstm = (
        f", lstm_hidden_size={ppo.lstm_hidden_size}, n_lstm_layers=1, shared_lstm=False, "
        "enable_critic_lstm=True"
        if ppo.lstm_hidden_size
        else ""
    )
    policy_kwargs = (
        f"dict(net_arch=dict(pi={arch}, vf={arch}), activation_fn={ACTIVATION_CLASSES[ppo.activation]}, "
        f"log_std_init={ppo.log_std_init!r}{lstm})"
    )
    return {
        "env_kwargs": dict(env_kwargs),
        "n_envs": ppo.n_envs,
        "n_timesteps": ppo.n_timesteps,
        "policy": "MlpLstmPolicy" if ppo.lstm_hidden_size else "MlpPolicy",
        **{name: getattr(ppo, name) for name in PPO_ARGS},
        "normalize": {name: getattr(ppo, name) for name in NORMALIZE_ARGS},
        "policy_kwargs": policy_kwargs,
        **{
            name: getattr(ppo, name)
            for name, default in ZOO_OPTIONAL.items()
            if getattr(ppo, name) != default
        },
    }


def zoo_table(source: str | Path = DEFAULT_HYPERPARAMS) -> dict[str, dict[str, Any]]:
    """Every env of ``source`` (our format, checked as ``dualarm-train`` checks it) in the Zoo's."""
    env_ids = yaml.safe_load(Path(source).read_text())
    return {env_id: zoo_entry(*load_hyperparams(env_id, source)) for env_id in env_ids}


def zoo_yaml(source: str | Path = DEFAULT_HYPERPARAMS) -> str:
    """The text of the Zoo file generated from ``source``."""
    return HEADER + "\n" + yaml.safe_dump(zoo_table(source), sort_keys=False, width=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m dualarm_gym.train.zoo", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--write", metavar="FILE", help="write the generated Zoo file here")
    parser.add_argument("--hyperparams", default=str(DEFAULT_HYPERPARAMS), help="our YAML (default ppo.yml)")
    args = parser.parse_args(argv)
    if args.write is None:
        print(ZOO_HYPERPARAMS)
        return 0
    Path(args.write).write_text(zoo_yaml(args.hyperparams))
    return 0


if __name__ == "__main__":
    sys.exit(main())
