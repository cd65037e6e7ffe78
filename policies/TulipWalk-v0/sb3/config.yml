TulipWalk-v0:
  n_timesteps: 5000000
  policy: MlpPolicy
  n_envs: 256
  normalize: true
  n_steps: 16
  batch_size: 1024
  gamma: 0.995
  gae_lambda: 0.95
  n_epochs: 5
  learning_rate: 0.0001
  ent_coef: 0.0
  vf_coef: 0.5
  clip_range: 0.2
  max_grad_norm: 0.5
  target_kl: 0.03
  policy_kwargs: dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256,
    256], vf=[256, 256]))
  env_kwargs:
    command:
    - - 0.4
      - 0.7
    - 0.0
    - 0.0
    action_scale: 0.15
    push_force: 10.0
  eval_freq: 200000
  n_eval_episodes: 20
  save_freq: 500000
