"""Repository-root conftest: puts the repo root on ``sys.path`` so tests import the script
packages ``train`` and ``eval`` (``from train.ppo import main``) however pytest is started."""

import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parent)
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
