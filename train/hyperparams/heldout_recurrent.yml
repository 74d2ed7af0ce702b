# heldout.yml with an LSTM of 64 units (sb3-contrib's RecurrentPPO, MlpLstmPolicy, the critic with its own):
# a memory of the whole episode, for the held-out rows "... with an LSTM" (docs/heldout.md).
# Everything else as heldout.yml.

DualArmTable-v0:
  env_kwargs: &heldout_env
    jacobian: JR
    gains: tuned
    control_hz: 125
    episode_seconds: 10
    robot: fri
    conditions: all
    split: train
    # force x50, motion x1: with the tuned preset the force errors are 1-3 N, and at (4, 1) (the
    # weights of ppo_fast.yml, made for the paper gains' 5-12 N) the motion term outweighed them
    # ~10x: those policies cut |e_z| by half and lost on force (measured, docs/heldout.md)
    reward_weights: {force: 50.0, motion: 1.0, action: 0.01}
  n_timesteps: 400000
  n_envs: 32
  n_steps: 64
  batch_size: 1024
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
  checkpoint_every: 100000
  keep_checkpoints: 2
  eval_every: 10000000
  n_eval_episodes: 1
  stagger_starts: true
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 64
  privileged: none
  target_kl: null
  lr_schedule: constant
  zero_init: false
  critic_burn_in: 0
  fixed_eval_seeds: false
  eval_envs: 1
  action_hold: 1
  rollouts: sb3
  torch_threads: 1

DualArmCabinet-v0:
  env_kwargs: *heldout_env
  n_timesteps: 400000
  n_envs: 32
  n_steps: 64
  batch_size: 1024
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
  checkpoint_every: 100000
  keep_checkpoints: 2
  eval_every: 10000000
  n_eval_episodes: 1
  stagger_starts: true
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 64
  privileged: none
  target_kl: null
  lr_schedule: constant
  zero_init: false
  critic_burn_in: 0
  fixed_eval_seeds: false
  eval_envs: 1
  action_hold: 1
  rollouts: sb3
  torch_threads: 1
