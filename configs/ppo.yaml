# PPO hyperparameters for the Tulip environments, in RL Baselines3 Zoo's format
# (https://github.com/DLR-RM/rl-baselines3-zoo/blob/master/hyperparams/ppo.yml). Both tools
# read this file as it is:
#
#   python train/ppo.py --env TulipWalk                 # or: tulip-train --env TulipWalk
#   python -m rl_zoo3.train --algo ppo --env TulipWalk-v0 --gym-packages tulip_gym -conf configs/ppo.yaml
#
# One entry per environment id, with the Zoo's keys only (n_timesteps, policy, n_envs,
# normalize, policy_kwargs, env_kwargs, callback and PPO's own arguments):
#   policy_kwargs    a restricted literal, not Python code: dict(k=v, ...), dict/list/tuple
#                    literals, numbers, strings, True/False/None and the names nn.Tanh, nn.ReLU,
#                    nn.ELU, nn.LeakyReLU, nn.SiLU, nn.GELU, th.optim.Adam (train/ppo.py parses
#                    it without eval; the Zoo evaluates the same text to the same values)
#   learning_rate, clip_range   a number, or "lin_<value>" for a linear decay to zero
#   callback         tulip_gym.rl.callbacks.ActionLogStd: {<action name>: <log std>} sets the
#                    initial log std of named action entries (names from env.action_names),
#                    overriding policy_kwargs' log_std_init for them (both tools apply it)
#
# The train_ppo section at the end holds what only train/ppo.py reads (the Zoo has flags for
# the same: --eval-freq, --eval-episodes, --save-freq):
#   eval_freq        evaluate the deterministic policy every this many timesteps (best model)
#   n_eval_episodes  episodes per evaluation
#   save_freq        checkpoint (model + VecNormalize statistics) every this many timesteps
# Keys starting with "_" are templates for YAML anchors; both tools ignore them.
#
# Note for the Zoo: its evaluation env gets only --eval-env-kwargs (not env_kwargs), so with
# evaluations on (its default) pass the entry's env_kwargs there too, e.g. for TulipGetUp-v0
#   --eval-env-kwargs action_scale:0.1 "tempo_range:(0.7, 1.4)"
#
# The residual policies start near the baseline: a small initial action std
# (log_std_init) keeps early exploration within a fraction of the residual action scale.

_ppo_defaults: &ppo_defaults
  policy: MlpPolicy
  n_envs: 2
  normalize: true
  n_steps: 1024
  batch_size: 128
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5

TulipStand-v0:
  <<: *ppo_defaults
  n_timesteps: !!float 1e6
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(log_std_init=-1.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_kwargs:
    push_force: 20.0

TulipGetUp-v0:
  # The routine is timing-sensitive (docs/getup.md): a residual of 0.3 rad with the default
  # exploration breaks it, so the joint scale is 0.1 rad with a small std (0.08).
  # Joint residuals alone (377k steps) kept 100 % success but did not lower energy or time;
  # the policy also sets the routine's pace (tempo_range: 0.7x to 1.4x the scripted clock).
  # With std 0.08 on the pace too its mean moved 0.04 in 250k steps; std 0.37 on every entry
  # with lr 3e-4 learned the pace but lost 4/20 get-ups and cost 25 % more energy: so the
  # pace entry alone starts with std 0.61 (the ActionLogStd callback).
  <<: *ppo_defaults
  n_timesteps: !!float 3e5
  n_epochs: 5
  learning_rate: !!float 1e-4
  target_kl: 0.03
  policy_kwargs: "dict(log_std_init=-2.5, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  callback:
    - tulip_gym.rl.callbacks.ActionLogStd:
        routine_pace: -0.5
  env_kwargs:
    action_scale: 0.1
    tempo_range: [0.7, 1.4]

TulipGetUp-v1:
  # Getting up from any fall (issue 15, tulip_gym/envs/getup_v1.py): random starts, the
  # sensing routine as the baseline, TulipWalk-v1's batched PPO settings (256 envs, 16 steps
  # each) and its training randomization (friction, masses, torso COM, motor limit, gains,
  # ankle springs, damping, sensor noise, 0-20 ms latency). v0's joint residual scale (0.1
  # rad) and small std; the policy may set the routine's pace (tempo_range; no reward pays
  # for it, the task pays for standing sooner), its entry with a larger std (0.37). gamma
  # 0.998 (a 10 s horizon: the stand comes 10-20 s after the start; a first run at 0.995
  # with the first reward scales lost get-ups over 1.4M steps).
  # 64 steps per env (16384 samples an update) at 5e-5 with target_kl 0.02: with 16 steps at
  # 1e-4 every update stopped on the KL limit (clip fraction 0.26-0.30) and the success rate
  # of the rollouts swung between 0.5 and 0.8 over 5M steps (runs/m16/res_s0).
  <<: *ppo_defaults
  n_timesteps: !!float 1e7
  n_envs: 256
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.998
  learning_rate: !!float 5e-5
  target_kl: 0.02
  policy_kwargs: "dict(log_std_init=-2.5, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  callback:
    - tulip_gym.rl.callbacks.ActionLogStd:
        routine_pace: -1.0
  env_kwargs:
    start: random
    gamma: 0.998
    action_scale: 0.1
    tempo_range: [0.7, 2.0]
    randomization:
      floor_friction: [0.5, 1.25]
      body_mass: [0.85, 1.15]
      torso_com_x: [-0.02, 0.02]
      torso_com_y: [-0.01, 0.01]
      torque_limit: [0.85, 1.0]
      kp: [0.85, 1.15]
      kv: [0.85, 1.15]
      ankle_stiffness: [0.8, 1.2]
      joint_damping: [0.5, 1.5]
    sensor_noise: {gyro: 0.05, gravity: 0.02, joint_pos: 0.005, joint_vel: 0.1}
    action_latency: [0.0, 0.02]

TulipWalk-v0:
  # Batched (issue 12): 256 envs in one mujoco.batch.Batch (train/ppo.py's default vec env
  # "auto" = batch), a rollout of 4096 steps (16 per env), minibatches of 1024, 5 epochs:
  # bench/ppo_throughput.py --env TulipWalk printed 4,705 PPO steps/s for this against 3,966
  # at 64 envs and about 1,100 on the single envs of the earlier config (2 envs, n_steps
  # 2048, batch 256, 10 epochs). Learning rate 1e-4 with the KL stop, as before (3e-4 hit the
  # KL stop in most updates and levelled off near return 1300: docs/training.md). Forward commands drawn from 0.4..0.7 m/s per episode, 10 N
  # pushes every 2-4 s, residual scale 0.15 rad, a small initial std and orthogonal init (tiny
  # initial actions: the policy starts on the gait controller), as the walker falls within a
  # second if disturbed. The shipped policies/TulipWalk-v0 was trained with the earlier
  # settings (its run's command.txt); docs/training.md compares the two against wall time.
  <<: *ppo_defaults
  n_timesteps: !!float 5e6
  n_envs: 256
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.995
  learning_rate: !!float 1e-4
  target_kl: 0.03
  policy_kwargs: "dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  env_kwargs:
    command: [[0.4, 0.7], 0.0, 0.0]
    action_scale: 0.15
    push_force: 10.0

TulipWalk-v1:
  # Command tracking (tulip_gym/envs/joystick.py): the batched PPO settings of TulipWalk-v0;
  # commands from the task's own ranges, resampled every 4-8 s, 10 N pushes from random
  # directions every 2-4 s (issue 14 judges 40 N; constant 20 N pushes from the start of
  # training fell within 6 s on average after 2M steps, and a fine-tune with 0-40 N every
  # 3-6 s, runs/m14b/path_push40_s0, survived the randomized model less), the model randomized per episode
  # (tulip_gym/envs/randomization.py; ranges chosen to cover issue 14's robustness cases:
  # friction 0.5x, torso mass +-15 %), sensor noise, 0-20 ms action latency. The shipped
  # policy's matrix ran 3M of the 20M steps (policies/README.md).
  # The policy also offsets the gait controller's command (command_offset: up to 0.15 m/s,
  # 0.06 m/s, 0.05 rad/s; the controller walks 0.22 m/s at a 0.25 command and 0.30 at 0.35,
  # the shipped v1 policy of the joint residual alone 0.13 at 0.2; a first run with 0.2 rad/s
  # turned 25-106 deg off its heading in 20 s, runs/m19/cmd_s0), explored wider than the
  # joints (log std -1.0: 0.055 m/s); the footstep plan as a shaping term (0.5 per footstep
  # at the plan, ~3.4 footsteps/s). Pushes of 10 N, as the shipped policy's training: with
  # 0-40 N that first run walked 0.14 m/s at a 0.3 command after 8M steps.
  # Velocity tracking at 3.0 (twice JoystickConfig's scale) and no alive term: the runs with
  # 1.5 and 0.5 walked 0.15 m/s at a 0.3 command after 8M steps; with 3.0 and 0 the shipped
  # policy (runs/s11/trk3_noalive_s1, best at 4.8M) met 23 of issue 14's 40 targets on
  # validation seeds against 18 (3.0 with the alive term kept: 20; docs/walk_v1.md).
  <<: *ppo_defaults
  n_timesteps: !!float 2e7
  n_envs: 256
  n_steps: 16
  batch_size: 1024
  n_epochs: 5
  gamma: 0.995
  learning_rate: !!float 1e-4
  target_kl: 0.03
  policy_kwargs: "dict(log_std_init=-2.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  callback:
    - tulip_gym.rl.callbacks.ActionLogStd:
        command_vx: -1.0
        command_vy: -1.0
        command_yaw_rate: -1.0
  env_kwargs:
    action_scale: 0.15
    command_offset: [0.15, 0.06, 0.05]
    w_footstep: 0.5
    w_tracking_lin_vel: 3.0
    w_alive: 0.0
    # the path hold (1/s): the gait controller walks a sideways drift back onto the commanded
    # path (session 13: the shipped policy drifted 0.5-3.1 m per 10 m at forward commands on
    # validation seeds; with 0.5 and 1.0, unretrained, 0.09-0.27 up to 0.6 m/s, 1.0 keeping
    # more margin at 0.4 m/s: 0.089 against 0.193; docs/walk_v1.md)
    path_gain: 1.0
    push_force: 10.0
    randomization:
      floor_friction: [0.5, 1.25]
      body_mass: [0.85, 1.15]
      torso_com_x: [-0.02, 0.02]
      torso_com_y: [-0.01, 0.01]
      torque_limit: [0.85, 1.0]
      kp: [0.85, 1.15]
      kv: [0.85, 1.15]
      ankle_stiffness: [0.8, 1.2]
      joint_damping: [0.5, 1.5]
    sensor_noise: {gyro: 0.05, gravity: 0.02, joint_pos: 0.005, joint_vel: 0.1}
    action_latency: [0.0, 0.02]

train_ppo:
  TulipStand-v0: &run_defaults
    eval_freq: 20000
    n_eval_episodes: 5
    save_freq: 50000
  TulipGetUp-v0: *run_defaults
  TulipWalk-v0: &walk_run
    <<: *run_defaults
    eval_freq: 200000
    n_eval_episodes: 20
    save_freq: 500000
  TulipWalk-v1: *walk_run
  TulipGetUp-v1:
    <<: *walk_run
