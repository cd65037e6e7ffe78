"""The training library: configs, run folders, PPO training, evaluation and ONNX export.

``train/ppo.py``, ``eval/evaluate.py`` and ``eval/export.py`` (and the console commands
``tulip-train``, ``tulip-eval``, ``tulip-export``) are thin command lines over this package
(:mod:`tulip_gym.rl.cli`). The modules, each importing only those below it:

* :mod:`~tulip_gym.rl.errors`: ``ConfigError`` and the artifact errors;
* :mod:`~tulip_gym.rl.kwargs_syntax`: the restricted ``policy_kwargs`` literal syntax (no ``eval``);
* :mod:`~tulip_gym.rl.config`: env names, the Zoo-format config file, checks and overrides;
* :mod:`~tulip_gym.rl.stats`, :mod:`~tulip_gym.rl.artifacts`: pickle-free normalization
  statistics, atomic files and signed model pairs;
* :mod:`~tulip_gym.rl.runs`: run folders, their lock, and loading a trained model;
* :mod:`~tulip_gym.rl.factory`: vector envs, normalization and the PPO model (shared with the
  benchmarks);
* :mod:`~tulip_gym.rl.callbacks`: checkpoints, best model, per-action initial std (also an
  RL Baselines3 Zoo ``callback`` hook);
* :mod:`~tulip_gym.rl.trainer`: new runs, resume, interrupts;
* :mod:`~tulip_gym.rl.evaluation`: controllers on shared seeds, summaries, tables and plots;
* :mod:`~tulip_gym.rl.export`: the ONNX export;
* :mod:`~tulip_gym.rl.cli`: the three command lines.

Nothing here is imported by ``import tulip_gym``: the environments do not depend on it.
"""
