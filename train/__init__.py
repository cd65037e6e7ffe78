"""Training scripts for the Tulip environments (``python train/ppo.py --env TulipWalk``)."""
