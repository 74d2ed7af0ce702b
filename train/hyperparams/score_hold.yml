# score.yml's residual PPO as a slower residual: each action is held for 5 control cycles (a
# decision every 40 ms, 25 Hz over the 125 Hz loop; action_hold, agents/run_config.py), the batched
# env stepping the 5 cycles natively and returning their summed score reward. Everything else is
# score.yml's, its discount and its schedule kept in seconds of the task: the step counts below are
# decisions (5 env steps each); gamma 0.951 = 0.99 ** 5 per decision (score.yml's horizon of 0.8 s);
# the burn-in, the evaluations and the checkpoints every 20000 decisions (score.yml's 100000 env
# steps). A rollout of 64 decisions per env spans 320 control cycles. Less work per env step: one
# forward pass, buffer entry and update sample per 5 cycles. The budget, 360000 decisions (1.8M env
# steps, 3 x score.yml's): at score.yml's 600000 env steps (120000 decisions, 59 updates) the
# validation return was still rising at every evaluation (docs/heldout.md, "Training rates").

DualArmTable-v0:
  env_kwargs: &score_env
    jacobian: JR
    gains: tuned
    control_hz: 125
    episode_seconds: 10
    robot: fri_tare
    conditions: all
    split: train
    reward: score
    reward_force: contact
  n_timesteps: 360000
  n_envs: 32
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  learning_rate: 1.0e-4
  gamma: 0.951
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  activation: tanh
  log_std_init: [-2.5, -3.0, -3.0, -2.5, -2.5, -2.5]
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  checkpoint_every: 20000
  keep_checkpoints: 2
  eval_every: 20000
  n_eval_episodes: 8
  stagger_starts: true
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  torch_threads: 1
  target_kl: 0.01
  lr_schedule: linear
  zero_init: true
  critic_burn_in: 20000
  fixed_eval_seeds: true
  eval_envs: 8
  action_hold: 5
  rollouts: sb3

DualArmCabinet-v0:
  env_kwargs: *score_env
  n_timesteps: 360000
  n_envs: 32
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  learning_rate: 1.0e-4
  gamma: 0.951
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  activation: tanh
  # rx and z smaller still: on the cabinet the rx stiffness alone, at sigma 0.05, takes the adaptive
  # impedance from 0.31 to 3.2 N (scripts/objective_diagnostic.py and docs/learning_diagnostics.md)
  log_std_init: [-2.5, -3.5, -4.5, -2.5, -2.5, -2.5]
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  checkpoint_every: 20000
  keep_checkpoints: 2
  eval_every: 20000
  n_eval_episodes: 8
  stagger_starts: true
  stagger_mode: ahead
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  torch_threads: 1
  target_kl: 0.01
  lr_schedule: linear
  zero_init: true
  critic_burn_in: 20000
  fixed_eval_seeds: true
  eval_envs: 8
  action_hold: 5
  rollouts: sb3
