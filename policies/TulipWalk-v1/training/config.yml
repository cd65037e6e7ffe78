TulipWalk-v1:
  n_timesteps: 20000000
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
    action_scale: 0.15
    command_offset:
    - 0.15
    - 0.06
    - 0.05
    w_footstep: 0.5
    w_tracking_lin_vel: 3.0
    w_alive: 0.0
    path_gain: 1.0
    push_force: 10.0
    randomization:
      floor_friction:
      - 0.5
      - 1.25
      body_mass:
      - 0.85
      - 1.15
      torso_com_x:
      - -0.02
      - 0.02
      torso_com_y:
      - -0.01
      - 0.01
      torque_limit:
      - 0.85
      - 1.0
      kp:
      - 0.85
      - 1.15
      kv:
      - 0.85
      - 1.15
      ankle_stiffness:
      - 0.8
      - 1.2
      joint_damping:
      - 0.5
      - 1.5
    sensor_noise:
      gyro: 0.05
      gravity: 0.02
      joint_pos: 0.005
      joint_vel: 0.1
    action_latency:
    - 0.0
    - 0.02
    gravity_filter: 1.0
  eval_freq: 200000
  n_eval_episodes: 20
  save_freq: 500000
  action_log_std:
    command_vx: -1.0
    command_vy: -1.0
    command_yaw_rate: -1.0
