"""Shared fixtures: headless rendering backend and the registered env ids."""

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # train/, eval/, bench/ are importable as packages
    sys.path.insert(0, str(ROOT))

import tulip_gym  # noqa: E402,F401  (registers the environments)
