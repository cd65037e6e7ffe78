"""Shared set-up: the headless rendering backend, and the registered env ids.

The tests import the installed package (``pip install -e .``); the scripts in ``train/``,
``eval/`` and ``bench/`` are run through ``tulip_gym.rl.cli`` or loaded by path
(``scripts.load_script``), so nothing here touches ``sys.path``.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import tulip_gym  # noqa: E402,F401  (registers the environments)
