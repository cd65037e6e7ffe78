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
  n_timesteps: !!float 2e6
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
  policy_kwargs: "dict(log_std_init=-1.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  env_kwargs: {}
  eval_freq: 20000
  n_eval_episodes: 5
  save_freq: 50000

TulipWalk-v0:
  n_timesteps: !!float 5e6
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 2048
  batch_size: 256
  gamma: 0.995
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: lin_3e-4
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  env_kwargs: {}
  eval_freq: 50000
  n_eval_episodes: 5
  save_freq: 100000
