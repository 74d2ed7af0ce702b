# Residual PPO set up for a strong base controller, trained on the score itself (issue "learning
# that fits its score"; docs/heldout.md): the return is the evaluation's force error on MuJoCo's
# contact force after the 1 s ramp (reward: score, reward_force: contact), a lost contact ends the
# episode; the policy starts as the analytic controller (zero_init), the critic learns alone for
# the first 100k env steps, the exploration is small and smaller on the stiff axes z and rx
# (sigma 0.08, 0.05: gain factors x/÷ 1.12, 1.07 at one sigma, against 1.67 at heldout.yml's
# log_std -1), updates stop at a KL of 0.015 (1.5 x target_kl), the learning rate falls linearly; best/ is chosen
# on 8 fixed validation episodes of the training conditions, the zero action (step 0) among them,
# run at once on 8 batched envs (eval_envs), seeds 20000-20007: the policy search's validation episodes;
# while the policy is still the zero action (the burn-in) its evaluation is skipped (step 0's score).
# The base: each case's best analytic row (--env-kwargs: scripts/heldout_score.sh).
# rollouts: batched collects SB3's rollouts with one critic pass per rollout (agents/batched_rollouts.py):
# 0.55x the env's rate in the loop against 0.48x with SB3's collect_rollouts; with torch_threads: 2 for
# the updates (the rollouts keep one thread: the env's native steps use the cores) 0.59x (docs/training_rates.md);
# stagger_mode: cut spreads the envs by cutting their first episodes short, not by zero-action steps ahead
# that PPO never trains on (about 1 s of a run; still 0.59x in the benchmark).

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
  n_timesteps: 600000
  n_envs: 32
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  learning_rate: 1.0e-4
  gamma: 0.99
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
  checkpoint_every: 100000
  keep_checkpoints: 2
  eval_every: 100000
  n_eval_episodes: 8
  stagger_starts: true
  stagger_mode: cut
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  torch_threads: 2
  target_kl: 0.01
  lr_schedule: linear
  zero_init: true
  critic_burn_in: 100000
  fixed_eval_seeds: true
  eval_envs: 8
  action_hold: 1
  rollouts: batched

DualArmCabinet-v0:
  env_kwargs: *score_env
  n_timesteps: 600000
  n_envs: 32
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  learning_rate: 1.0e-4
  gamma: 0.99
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
  checkpoint_every: 100000
  keep_checkpoints: 2
  eval_every: 100000
  n_eval_episodes: 8
  stagger_starts: true
  stagger_mode: cut
  frame_stack: 1
  lstm_hidden_size: 0
  privileged: none
  torch_threads: 2
  target_kl: 0.01
  lr_schedule: linear
  zero_init: true
  critic_burn_in: 100000
  fixed_eval_seeds: true
  eval_envs: 8
  action_hold: 1
  rollouts: batched
