# PPO in minutes: the table task's residual on the batched native env (dualarm-train
# DualArmTable-v0 --hyperparams train/hyperparams/ppo_fast.yml). The same env, reward and
# network as ppo.yml; what changes is how the samples are gathered and used: many envs stepped
# in one call on native threads, shorter rollouts per env, larger minibatches, fewer passes.
# Chosen by measurement (benchmarks/batch.py: ppo; benchmarks/time_to_target.py), see the
# README's Performance section for the numbers and docs/training.md for the held-out quality.

DualArmTable-v0:
  env_kwargs:
    jacobian: JR
    gains: paper
    control_hz: 125
    episode_seconds: 10
    # force x4, motion x1 (ppo.yml: force x1, motion x4). With many envs sampled at once PPO
    # climbs the reward faster per step, and under ppo.yml's weights it climbs past the point
    # where force and motion error are both better to a policy that trades force for motion:
    # 500k steps ended at twice the analytic force RMSE with 1.9 mm |e_z| (measured, seed 0)
    reward_weights: {force: 4.0, motion: 1.0, action: 0.01}
  n_timesteps: 300000
  n_envs: 32
  n_steps: 64            # per env: 2048 steps per rollout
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
  eval_every: 1000000     # no evaluation inside the run: it would cost more than it tells here
  n_eval_episodes: 1
  stagger_starts: true    # the envs spread over the episode, not all at one instant of it
  stagger_mode: ahead
  frame_stack: 1          # the current observation only (a memoryless policy)
  lstm_hidden_size: 0          # no LSTM (PPO); > 0: sb3-contrib's RecurrentPPO
  privileged: none         # critic: the critic also sees the drawn conditions; teacher: the policy too
  target_kl: null
  lr_schedule: constant
  zero_init: false
  critic_burn_in: 0
  fixed_eval_seeds: false
  eval_envs: 1
  action_hold: 1
  rollouts: sb3
  torch_threads: 1        # the updates' (rollouts run on one: there 2 fought the env's threads)
