"""Training, evaluation and classical baselines.

Only modules that need it import torch (models, losses, rotations_torch); datasets, metrics and
baselines are numpy-only, so ``imuedge baselines`` starts fast.
"""
