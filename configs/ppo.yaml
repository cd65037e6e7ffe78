# PPO hyperparameters for the Tulip environments, in RL Baselines3 Zoo's format
# (https://github.com/DLR-RM/rl-baselines3-zoo/blob/master/hyperparams/ppo.yml): one entry per
# environment id; `policy_kwargs` is a Python expression string as in the Zoo (`nn` = torch.nn);
# `learning_rate` / `clip_range` may be "lin_<value>" for a linear decay to zero.
# Keys beyond the Zoo's (read by train/ppo.py):
#   eval_freq        evaluate the deterministic policy every this many timesteps (best model)
#   n_eval_episodes  episodes per evaluation
#   save_freq        checkpoint (model + VecNormalize statistics) every this many timesteps
#
# The residual policies start near the baseline: a small initial action std
# (log_std_init) keeps early exploration within a fraction of the residual action scale.

TulipStand-v0:
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-1.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_kwargs:
    push_force: 20.0
  eval_freq: 20000
  n_eval_episodes: 5
  save_freq: 50000

TulipGetUp-v0:
  # The routine is timing-sensitive (docs/getup.md): a residual of 0.3 rad with the default
  # exploration breaks it, so the joint scale is 0.1 rad with a small std (0.08).
  # Joint residuals alone (377k steps) kept 100 % success but did not lower energy or time;
  # the policy also sets the routine's pace (tempo_range: 0.7x to 1.4x the scripted clock).
  # With std 0.08 on the pace too its mean moved 0.04 in 250k steps; std 0.37 on every entry
  # with lr 3e-4 learned the pace but lost 4/20 get-ups and cost 25 % more energy: so the
  # pace entry alone starts with std 0.61 (action_log_std).
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.03
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-2.5, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  action_log_std:
    routine_pace: -0.5
  env_kwargs:
    action_scale: 0.1
    tempo_range: [0.7, 1.4]
  eval_freq: 20000
  n_eval_episodes: 5
  save_freq: 50000

TulipWalk-v0:
  # Trained with these settings (policies/TulipWalk-v0: best of 1.12M steps at 850k, ~800
  # steps/s on one core): commands drawn from 0.4..0.7 m/s per episode, 10 N pushes every
  # 2-4 s, residual scale 0.15 rad, a small initial std and orthogonal init (tiny initial
  # actions: the policy starts on the gait controller), a low learning rate with a KL stop,
  # as the walker falls within a second if disturbed.
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 2048
  batch_size: 256
  gamma: 0.995
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 1e-4
  target_kl: 0.03
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  env_kwargs:
    command_speed: [0.4, 0.7]
    action_scale: 0.15
    push_force: 10.0
  eval_freq: 50000
  n_eval_episodes: 5
  save_freq: 100000
