"""Train a gyro denoiser (UGDN or Gyros-Net) — UGDN §3.4–3.5 and Brossard et al.'s recipe.

Adam (lr 0.01, weight decay 0.1), cosine annealing with warm restarts, long crops of whole
recordings, noise and bias augmentation, the multi-scale rotation-increment Huber loss. At the
end the model is scored on the test recordings and written as a model directory.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from imuedge.core.attitude_filter import AttitudeConfig
from imuedge.core.config import config_to_dict
from imuedge.core.errors import ConfigError, ModelError
from imuedge.core.manifest import GYRO_KINDS, ModelKind
from imuedge.core.recording import Recording
from imuedge.train.checkpoint import save_model_dir
from imuedge.train.config_schema import GyroTrainConfig
from imuedge.train.evaluation.baseline_scores import gyro_baseline_scores
from imuedge.train.evaluation.classical_baselines import fused_from_reference, integrate_from_reference
from imuedge.train.evaluation.metrics import orientation_errors_deg
from imuedge.train.gyro.batches import GyroCropSampler, GyroTrainingSequence, step_times_s
from imuedge.train.gyro.inference import corrected_rates_rad_s
from imuedge.train.losses.rotation_increment_loss import rotation_increment_loss
from imuedge.train.models import build_model
from imuedge.train.training_data import input_statistics, load_split, model_input
from imuedge.train.training_loop import WeightAverage, run_training_loop, seed_everything


def _model_args(cfg: GyroTrainConfig) -> dict[str, Any]:
    if cfg.model.class_path is not None:  # a class of the model contract: its own arguments
        return dict(cfg.model.args)
    if cfg.model.kind not in GYRO_KINDS:  # a config built in code skips the loader's Literal check
        raise ConfigError(f"model.kind: {cfg.model.kind!r} is not a gyro model {sorted(k.value for k in GYRO_KINDS)}")
    if cfg.model.kind == ModelKind.GYRO_CALIBRATION:  # nine numbers (or three: diagonal), no network
        unknown = sorted(set(cfg.model.args) - {"diagonal"})
        if unknown or not isinstance(cfg.model.args.get("diagonal", False), bool):
            raise ConfigError(f"model.args: {cfg.model.args!r}: gyro_calibration takes only diagonal: true/false "
                              "(a per-axis scale alone)")
        return dict(cfg.model.args)
    return {"dropout": cfg.model.dropout, "correction_scale_rad_s": cfg.model.correction_scale_rad_s, **cfg.model.args}


def build_gyro_model(cfg: GyroTrainConfig) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The model a config names (a shipped kind or a class of the contract), checked to give [B, T, 3]."""
    from imuedge.train.models.contract import check_contract_output

    model_args = _model_args(cfg)
    try:
        model = build_model(cfg.model.model_kind, model_args, cfg.model.class_path, cfg.model.output)
    except ModelError as exc:
        raise ConfigError(f"model: {exc}") from None
    check_contract_output(model, f"model {cfg.model.class_path or cfg.model.kind}")
    if cfg.loss.correction_mean_weight and not hasattr(model, "calibration_matrix"):
        raise ConfigError("loss.correction_mean_weight: the model has no calibration matrix to take the network "
                          "correction from (only the shipped denoisers do)")
    return model, model_args


@dataclass(frozen=True)
class ValidationPart:
    """What early stopping scores: a recording from ``start`` on, its attitude started from the reference there and
    its rates from the model run over the whole recording (as the vehicle runs it, state from the start)."""

    recording: Recording
    start: int

    @property
    def name(self) -> str:
        if self.start == self.recording.first_valid_index():
            return self.recording.name
        return f"{self.recording.name} from {self.recording.t_s[self.start] - self.recording.t_s[0]:.0f} s"


def training_stop_index(recording: Recording, segment_fraction: float) -> int:
    """Where a recording's training part ends: its last ``segment_fraction`` is held out for validation (0: none)."""
    return recording.n_samples - int(round(segment_fraction * recording.n_samples)) if segment_fraction else recording.n_samples


def validation_parts(train: list[Recording], validation: list[Recording], segment_fraction: float) -> list[ValidationPart]:
    """Whole validation recordings, or the held-out end of every training recording (where its reference is valid):
    validation then sees every power-up and every motion the training set has, not one group's."""
    parts = [ValidationPart(r, r.first_valid_index()) for r in validation]
    if segment_fraction:
        for r in train:
            valid = np.flatnonzero(r.ref_valid[training_stop_index(r, segment_fraction):])
            if len(valid):
                parts.append(ValidationPart(r, training_stop_index(r, segment_fraction) + int(valid[0])))
    return parts


def _training_sequences(recordings, rest_calibration: bool, rest_window_s: float,
                        segment_fraction: float = 0.0) -> list[GyroTrainingSequence]:
    """Each recording's training part (the rest calibration from its start-up rest, as on the vehicle)."""
    sequences = []
    for r in recordings:
        stop = training_stop_index(r, segment_fraction)
        sequences.append(GyroTrainingSequence(r.name, model_input(r, rest_calibration, rest_window_s).imu[:stop],
                                              step_times_s(r.t_s)[:stop], r.quat_ref[:stop], r.ref_valid[:stop]))
    return sequences


VALIDATION_FILTER = AttitudeConfig(filter="vqf", vqf_bias_estimation=False)


def score_on_recordings(model, recordings, rest_calibration: bool, rest_window_s: float, fused: bool = False) -> dict[str, Any]:
    """Per recording and mean orientation errors of the corrected rates, integrated open loop (default) or fed to the
    attitude filter the vehicle runs (``fused``)."""
    return score_on_parts(model, [ValidationPart(r, r.first_valid_index()) for r in recordings], rest_calibration,
                          rest_window_s, fused)


def score_on_parts(model, parts: list[ValidationPart], rest_calibration: bool, rest_window_s: float,
                   fused: bool = False) -> dict[str, Any]:
    rows = {}
    for part in parts:
        r, start = part.recording, part.start
        rates = corrected_rates_rad_s(model, r, rest_calibration, rest_window_s)
        q = (fused_from_reference(r, rates, VALIDATION_FILTER, start) if fused
             else integrate_from_reference(r, rates, start))
        scored = r.eval_mask & r.ref_valid
        scored[:start] = False
        rows[part.name] = orientation_errors_deg(q, r.quat_ref, scored)
    keys = [k for k in next(iter(rows.values())) if k != "n_samples"] if rows else []
    return {"recordings": rows, "mean": {k: float(np.mean([row[k] for row in rows.values()])) for k in keys}}


class _Best:
    """Early stopping on validation parts: the weights with the lowest mean error seen so far.

    Without validation parts it keeps the last weights. Step 0 (the untrained model, i.e. plain integration of the
    input) competes too, so training never ships something worse there.
    """

    def __init__(self, parts: list[ValidationPart], rest_calibration: bool, rest_window_s: float, metric: str = "aoe_deg"):
        self.parts, self.rest_calibration, self.rest_window_s = parts, rest_calibration, rest_window_s
        self.metric = metric
        self.history: list[tuple[int, float]] = []
        self.step, self.value, self.state = None, float("inf"), None

    def consider(self, model, step: int) -> None:
        if not self.parts:
            self.step = step
            return
        if self.history and self.history[-1][0] == step:
            return
        fused = self.metric == "fused_total_deg"
        scores = score_on_parts(model.eval(), self.parts, self.rest_calibration, self.rest_window_s, fused)
        value = scores["mean"]["total_deg" if fused else "aoe_deg"]
        self.history.append((step, value))
        if value < self.value:
            self.step, self.value, self.state = step, value, copy.deepcopy(model.state_dict())

    def restore(self, model) -> None:
        if self.state is not None:
            model.load_state_dict(self.state)


def _describe_parts(parts: list[ValidationPart]) -> str:
    names = [p.name for p in parts]
    return ", ".join(names) if len(names) <= 4 else f"{len(names)} parts: {', '.join(names[:3])}, …"


def correction_mean_penalty_rad2(model, imu: torch.Tensor, rates: torch.Tensor, dt_s: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of ‖mean_t(s·ω̃)·T_crop‖²: the rotation a constant part of the network correction
    integrates to over a crop — what a correction that learned the training power-ups' residual bias pays."""
    correction = rates - imu[..., :3] @ model.calibration_matrix().T
    drift_rad = correction.mean(dim=1).double() * dt_s.sum(dim=1, keepdim=True)
    return drift_rad.pow(2).sum(-1).mean()


def train_gyro(cfg: GyroTrainConfig, progress: bool = True) -> dict[str, Any]:
    seed_everything(cfg.seed, cfg.threads)
    started = time.perf_counter()
    recordings, split = load_split(cfg.data)
    rate_hz = float(np.median([r.rate_hz for r in recordings["train"]]))
    segment_fraction = cfg.data.validation_segment_fraction
    sequences = _training_sequences(recordings["train"], cfg.data.rest_calibration, cfg.data.rest_window_s,
                                    segment_fraction)

    model, model_args = build_gyro_model(cfg)
    model.set_normalization(*map(torch.from_numpy, input_statistics([s.imu for s in sequences])))
    smallest_scale = cfg.loss.scales_frames[0]
    skip_blocks = math.ceil(model.receptive_field_frames / smallest_scale)
    sampler = GyroCropSampler(sequences, cfg.optim.sequence_frames, smallest_scale, cfg.augment, cfg.seed)

    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingWarmRestarts(
        optimizer, T_0=cfg.optim.restart_period_steps, T_mult=2, eta_min=cfg.optim.min_lr)
    parts = validation_parts(recordings["train"], recordings["validation"], segment_fraction)
    best = _Best(parts, cfg.data.rest_calibration, cfg.data.rest_window_s, cfg.optim.validation_metric)
    best.consider(model, 0)
    average = WeightAverage(model, cfg.optim.ema_decay) if cfg.optim.ema_decay else None

    def loss_step():
        imu, dt, dq_ref, valid = sampler.batch(cfg.optim.batch_sequences)
        rates = model(imu)
        loss = cfg.loss.loss_scale * rotation_increment_loss(
            rates, dt, dq_ref, valid, cfg.loss.scales_frames, cfg.loss.huber_delta_rad, skip_blocks)
        if cfg.loss.correction_mean_weight:
            loss = loss + cfg.loss.loss_scale * cfg.loss.correction_mean_weight * correction_mean_penalty_rad2(model, imu, rates, dt)
        return loss, {"lr": f"{scheduler.get_last_lr()[0]:.2g}"}

    def validate(step: int) -> None:
        if average is not None:
            average.update(model)
        if cfg.optim.validate_every_steps and step % cfg.optim.validate_every_steps == 0:
            best.consider(model if average is None else average.model, step)
            model.train()

    losses = run_training_loop(model, optimizer, loss_step, cfg.optim.steps, cfg.name, cfg.optim.grad_clip_norm,
                               scheduler, validate, progress)
    if average is not None:  # from here on the averaged weights are the model
        model.load_state_dict(average.model.state_dict())
    best.consider(model, cfg.optim.steps)
    best.restore(model)
    nothing_learned = None
    if best.step == 0 and best.parts:
        nothing_learned = (f"early stopping kept step 0 of {cfg.optim.steps}: the untrained model scored best on the "
                           f"validation ({_describe_parts(best.parts)}); nothing was learned — what ships from this "
                           "checkpoint is its input convention alone")
        print(f"train {cfg.name}: warning: {nothing_learned}", file=sys.stderr)
    train_time_s = time.perf_counter() - started
    model.eval()
    metrics = score_on_recordings(model, recordings["test"], cfg.data.rest_calibration, cfg.data.rest_window_s)
    baselines = gyro_baseline_scores(recordings["test"], cfg.data.rest_window_s)  # for export's deploy gate
    payload = {
        "config": config_to_dict(cfg),
        "split": split,
        "inputs": {"rate_hz": rate_hz, "rest_calibration": cfg.data.rest_calibration,
                   "rest_window_s": cfg.data.rest_window_s, "channels": "gyr_rad_s(3), acc_m_s2(3)",
                   "receptive_field_frames": model.receptive_field_frames},
        "metrics": {"test": metrics["mean"], "test_recordings": metrics["recordings"], "test_baselines": baselines},
        "loss_history": losses,
        "validation": {"history": best.history, "best_step": best.step, "metric": best.metric,
                       "parts": [p.name for p in best.parts], "nothing_learned": nothing_learned},
        "train_time_s": train_time_s,
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    save_model_dir(cfg.out, model, model_args, payload)
    return payload
