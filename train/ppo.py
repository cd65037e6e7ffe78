"""Train (or resume) a residual PPO policy on a Tulip environment (= the ``tulip-train`` command).

    python train/ppo.py --env TulipWalk                      # latest TulipWalk-v*, residual
    python train/ppo.py --env TulipStand --from-scratch -p n_steps=512 -p policy_kwargs.log_std_init=-1
    python train/ppo.py --resume runs/TulipStand-v0__0__20250101-120000

Hyperparameters: ``configs/ppo.yaml`` (RL Baselines3 Zoo format) and ``-p key=value``
overrides. The command line is :func:`tulip_gym.rl.cli.train_main`, the training
:mod:`tulip_gym.rl.trainer`; the run folder's contents: :mod:`tulip_gym.rl.runs`.
"""

import sys

from tulip_gym.rl.cli import train_main as main

if __name__ == "__main__":
    sys.exit(main())
