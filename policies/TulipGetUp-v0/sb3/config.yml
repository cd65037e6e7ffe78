TulipGetUp-v0:
  n_timesteps: 800000
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: 0.0001
  target_kl: 0.03
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: dict(log_std_init=-2.5, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256,
    256], vf=[256, 256]))
  action_log_std:
    routine_pace: -0.5
  env_kwargs:
    action_scale: 0.1
    tempo_range:
    - 0.7
    - 1.4
  eval_freq: 20000
  n_eval_episodes: 5
  save_freq: 50000
