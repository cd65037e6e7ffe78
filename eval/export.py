"""Export a trained run to ``policy.onnx`` + ``policy.json`` (= ``tulip-export``).

    python eval/export.py runs/TulipStand-v0__0__20250101-120000 --out out/export
    python eval/export.py runs/.../best/best_model.zip --out out/export_best
    python eval/export.py policies/TulipWalk-v0/sb3 --out out/walk --trust   # a zip from elsewhere

The command line is :func:`tulip_gym.rl.cli.export_main`; the graph and the spec:
:mod:`tulip_gym.rl.export`. An SB3 zip not written by a run on this machine can run code when
loaded and needs ``--trust``; the ONNX + JSON written here holds no code.
"""

import sys

from tulip_gym.rl.cli import export_main as main

if __name__ == "__main__":
    sys.exit(main())
