TulipWalk-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 2048
  batch_size: 256
  gamma: 0.995
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: 0.0001
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256,
    256], vf=[256, 256]))
  env_kwargs:
    command_speed:
    - 0.4
    - 0.7
    action_scale: 0.15
    push_force: 10.0
  eval_freq: 50000
  n_eval_episodes: 5
  save_freq: 100000
  target_kl: 0.03
