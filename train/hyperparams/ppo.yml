# PPO hyperparameters of the residual-gain policies, keyed by env id (read with yaml.safe_load).
# Every key is required; `env_kwargs` are the env's defaults, which the command line's
# --jacobian / --control-hz / --gains / --episode-seconds override (and --n-envs `n_envs`).
# ppo_fast.yml beside this file trains the table task on 16 batched envs in minutes.
#
# The policy starts at the analytic controller (SB3 initialises the action head near zero) and
# explores gently: log_std_init -1 is a standard deviation of 0.37 in action units, i.e. gain
# factors within about x/÷ 1.7 of the current mean.

DualArmTable-v0:
  env_kwargs:
    jacobian: JR
    gains: paper
    control_hz: 125
    episode_seconds: 10
    # force, motion, action weights: motion x4 over the env's default, so that millimetres of
    # x/z error weigh against newtons of force error
    reward_weights: {force: 1.0, motion: 4.0, action: 0.01}
  n_timesteps: 600000
  n_steps: 1024          # per env: 2048 steps (1.6 episodes of 10 s) per rollout with 2 envs
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99            # horizon of about 100 control steps (0.8 s at 125 Hz)
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  activation: tanh
  log_std_init: -1.0
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  checkpoint_every: 50000
  keep_checkpoints: 3
  eval_every: 50000
  n_eval_episodes: 2
  n_envs: 1              # --n-envs overrides; the envs run batched (--vec-env batch) by default
  torch_threads: 1
  stagger_starts: false
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  target_kl: null
  lr_schedule: constant
  zero_init: false
  critic_burn_in: 0
  fixed_eval_seeds: false
  eval_envs: 1
  action_hold: 1
  rollouts: sb3

DualArmCabinet-v0:
  env_kwargs:
    jacobian: JR
    gains: paper
    control_hz: 125
    episode_seconds: 10
  n_timesteps: 600000
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  activation: tanh
  log_std_init: -1.0
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  checkpoint_every: 50000
  keep_checkpoints: 3
  eval_every: 50000
  n_eval_episodes: 2
  n_envs: 1              # --n-envs overrides; the envs run batched (--vec-env batch) by default
  torch_threads: 1
  stagger_starts: false
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  target_kl: null
  lr_schedule: constant
  zero_init: false
  critic_burn_in: 0
  fixed_eval_seeds: false
  eval_envs: 1
  action_hold: 1
  rollouts: sb3

DualArmMobileTable-v0:
  env_kwargs:
    jacobian: JR
    gains: paper
    control_hz: 125
    episode_seconds: 10
  n_timesteps: 600000
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  activation: tanh
  log_std_init: -1.0
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  checkpoint_every: 50000
  keep_checkpoints: 3
  eval_every: 50000
  n_eval_episodes: 2
  n_envs: 1              # --n-envs overrides; the envs run batched (--vec-env batch) by default
  torch_threads: 1
  stagger_starts: false
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  target_kl: null
  lr_schedule: constant
  zero_init: false
  critic_burn_in: 0
  fixed_eval_seeds: false
  eval_envs: 1
  action_hold: 1
  rollouts: sb3
