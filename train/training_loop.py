"""The one training loop every trainer shares (gyro denoisers, DPI-LSTM): seeded and deterministic,
zero-grad → backward → clip → optimiser step → scheduler step, a progress bar, the loss history, and
a hook after each step (validation, early stopping). Each trainer supplies only its batch-and-loss."""

from __future__ import annotations

import copy
import math
import sys
from collections.abc import Callable

import numpy as np
import torch
from tqdm import tqdm

from imuedge.core.errors import TrainingError

# (loss, progress-bar fields) for one step; the trainer draws its batch inside
LossStep = Callable[[], tuple[torch.Tensor, dict[str, str]]]


def seed_everything(seed: int, threads: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)


def run_training_loop(model: torch.nn.Module, optimizer: torch.optim.Optimizer, loss_step: LossStep, steps: int,
                      name: str, grad_clip_norm: float | None = None, scheduler=None,
                      after_step: Callable[[int], None] | None = None, progress: bool = True) -> list[float]:
    """Run ``steps`` optimiser steps; returns the loss of each. ``after_step(n)`` runs after step n (1-based)."""
    losses: list[float] = []
    model.train()
    bar = tqdm(range(steps), desc=f"train {name}", disable=not progress, file=sys.stderr)
    for step in bar:
        loss, fields = loss_step()
        if not math.isfinite(loss.item()):  # a NaN model is never written as if trained
            raise TrainingError(f"train {name}: the loss is {loss.item()} at step {step + 1} (last finite: "
                                f"{losses[-1] if losses else 'none'}); check the loss scales (a zero Huber delta or "
                                "normaliser), the learning rate and the input data for NaN or inf")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if grad_clip_norm:
            torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip_norm)
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        losses.append(loss.item())
        bar.set_postfix(loss=f"{losses[-1]:.4g}", **fields)
        if after_step is not None:
            after_step(step + 1)
    return losses


class WeightAverage:
    """An exponential moving average of the weights (Polyak averaging): the last steps of a noisy run averaged,
    which generalises better than any one of them. BatchNorm running statistics are copied, not averaged."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay = decay
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        for avg, live in zip(self.model.parameters(), model.parameters()):
            avg.mul_(self.decay).add_(live.detach(), alpha=1.0 - self.decay)
        for avg, live in zip(self.model.buffers(), model.buffers()):
            avg.copy_(live)
