"""Train DPI-LSTM or one of its ablations (LSTM, PI-LSTM, D-LSTM) in the window or stateful form.

window — random batches of W-frame windows, each output from its own window (the paper's form);
stateful — every training recording streamed in consecutive chunks with the LSTM state carried
(detached) between chunks: truncated back-propagation through time, as it will run on a vehicle.
Adam, gradient clipping at 0.5, the data + physics loss of ``losses.dpi_loss``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from imuedge.core.config import config_to_dict
from imuedge.core.errors import ConfigError
from imuedge.core.manifest import ModelKind
from imuedge.train.checkpoint import save_model_dir
from imuedge.train.config_schema import DpiTrainConfig
from imuedge.train.dpi.data import DpiSequence, prepare_dpi_sequence, target_statistics, targets_to_torch
from imuedge.train.losses.dpi_loss import dpi_loss
from imuedge.train.models import build_model
from imuedge.train.training_data import input_statistics, load_split
from imuedge.train.training_loop import run_training_loop, seed_everything

VARIANTS = {(False, False): "lstm", (False, True): "pi_lstm", (True, False): "d_lstm", (True, True): "dpi_lstm"}


def variant_name(cfg: DpiTrainConfig) -> str:
    """The paper's row name for this config's (dual_branch, physics) pair, ``residual_`` in front when residual."""
    return ("residual_" if cfg.model.residual else "") + VARIANTS[(cfg.model.dual_branch, cfg.loss.physics)]


class WindowBatches:
    def __init__(self, sequences: list[DpiSequence], window_frames: int, noise_std: np.ndarray, seed: int):
        self.sequences, self.w, self.noise_std = sequences, window_frames, noise_std
        self.rng = np.random.default_rng(seed)
        self.rows = [np.flatnonzero(s.targets["valid"]) for s in sequences]

    def batch(self, n: int):
        seq_ids = self.rng.integers(0, len(self.sequences), size=n)
        imu, targets = [], []
        for sid in np.unique(seq_ids):
            rows = self.rng.choice(self.rows[sid], size=int(np.sum(seq_ids == sid)))
            index = rows[:, None] + np.arange(self.w)[None, :]  # row i ends at frame i + W
            imu.append(self.sequences[sid].imu[index])
            targets.append(targets_to_torch(self.sequences[sid].targets, rows))
        imu = np.concatenate(imu)
        imu = imu + self.rng.normal(size=imu.shape) * self.noise_std
        merged = {k: torch.cat([t[k] for t in targets]) for k in targets[0]}
        return torch.from_numpy(imu.astype(np.float32)), merged


class StreamChunks:
    """Consecutive chunks of every sequence; a sequence that ends restarts from a random offset < W."""

    def __init__(self, sequences: list[DpiSequence], chunk_frames: int, noise_std: np.ndarray, seed: int):
        self.sequences, self.chunk, self.noise_std = sequences, chunk_frames, noise_std
        self.rng = np.random.default_rng(seed)
        self.w = sequences[0].window_frames
        self.cursor = [int(self.rng.integers(0, self.w)) for _ in sequences]

    def next(self) -> tuple[torch.Tensor, dict[str, torch.Tensor], list[int]]:
        """(imu [S, T, 6], targets [S, T, ·] with valid False before the first full window, restarted ids)."""
        restarted = []
        imu, targets = [], []
        for i, seq in enumerate(self.sequences):
            if self.cursor[i] + self.chunk > len(seq.imu):
                self.cursor[i] = int(self.rng.integers(0, self.w))
                restarted.append(i)
            frames = np.arange(self.cursor[i], self.cursor[i] + self.chunk)
            rows = frames + 1 - self.w  # output at frame j is the increment ending at j + 1
            usable = rows >= 0
            rows = np.clip(rows, 0, len(seq.targets["valid"]) - 1)
            t = targets_to_torch(seq.targets, rows)
            t["valid"] = t["valid"] & torch.from_numpy(usable)
            imu.append(seq.imu[frames] + self.rng.normal(size=(self.chunk, 6)) * self.noise_std)
            targets.append(t)
            self.cursor[i] += self.chunk
        merged = {k: torch.stack([t[k] for t in targets]) for k in targets[0]}
        return torch.from_numpy(np.stack(imu).astype(np.float32)), merged, restarted


def _model_args(cfg: DpiTrainConfig) -> dict[str, Any]:
    if cfg.model.form not in ("window", "stateful"):
        raise ConfigError(f"model.form: {cfg.model.form!r}; expected window or stateful")
    m = cfg.model
    return {"window_frames": m.window_frames, "hidden": m.hidden, "layers": m.layers, "branch_hidden": m.branch_hidden,
            "dual_branch": m.dual_branch, "stateful": m.form == "stateful", "residual": m.residual}


def train_dpi(cfg: DpiTrainConfig, progress: bool = True) -> dict[str, Any]:
    from imuedge.train.dpi.pose_evaluation import evaluate_dpi_on_recordings

    seed_everything(cfg.seed, cfg.threads)
    started = time.perf_counter()
    recordings, split = load_split(cfg.data)
    w = cfg.model.window_frames
    sequences = [prepare_dpi_sequence(r, w, cfg.data.rest_calibration, cfg.data.rest_window_s) for r in recordings["train"]]
    stats_np = target_statistics(sequences, cfg.model.residual)
    model_args = _model_args(cfg)
    model = build_model(ModelKind.DPI_LSTM, model_args)
    model.set_normalization(*input_statistics([s.imu for s in sequences]), stats_np["translation_mean"],
                            stats_np["translation_std"], stats_np["rotation_std_rad"])
    stats = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in stats_np.items()}
    a = cfg.augment
    noise_std = np.array([a.gyro_noise_std_rad_s] * 3 + [a.acc_noise_std_m_s2] * 3)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.optim.lr, weight_decay=cfg.optim.weight_decay)
    stateful = cfg.model.form == "stateful"
    source = StreamChunks(sequences, cfg.optim.tbptt_frames, noise_std, cfg.seed) if stateful \
        else WindowBatches(sequences, w, noise_std, cfg.seed)
    carried = [model.initial_state(len(sequences)) if stateful else None]  # the LSTM state between chunks

    def loss_step():
        if stateful:
            imu, targets, restarted = source.next()
            h, c = (s.detach() for s in carried[0])
            for i in restarted:
                h[:, i], c[:, i] = 0.0, 0.0
            *heads, carried[0] = model.forward_sequence(imu, (h, c))
        else:
            imu, targets = source.batch(cfg.optim.batch_windows)
            heads = model.forward_window(imu)
        translation, quat, quat_raw = model.to_increments(*heads, targets)
        loss, terms = dpi_loss(translation, quat, quat_raw, targets, stats, cfg.loss)
        return loss, {"data": f"{terms['data']:.3g}"}

    losses = run_training_loop(model, optimizer, loss_step, cfg.optim.steps, cfg.name, cfg.optim.grad_clip_norm,
                               progress=progress)
    train_time_s = time.perf_counter() - started
    model.eval()
    rate_hz = float(np.median([r.rate_hz for r in recordings["train"]]))
    metrics = evaluate_dpi_on_recordings({variant_name(cfg): (model, cfg.model.form)}, recordings["test"],
                                         cfg.data.rest_calibration, cfg.data.rest_window_s)
    payload = {
        "config": config_to_dict(cfg),
        "variant": variant_name(cfg),
        "form": cfg.model.form,
        "split": split,
        "inputs": {"rate_hz": rate_hz, "rest_calibration": cfg.data.rest_calibration,
                   "rest_window_s": cfg.data.rest_window_s, "channels": "gyr_rad_s(3), acc_m_s2(3)", "window_frames": w},
        "target_statistics": {k: v.tolist() for k, v in stats_np.items()},
        "metrics": {"test": metrics["mean"][variant_name(cfg)], "test_all_methods": metrics["mean"]},
        "loss_history": losses,
        "train_time_s": train_time_s,
        "parameters": sum(p.numel() for p in model.parameters()),
    }
    save_model_dir(cfg.out, model, model_args, payload)
    return payload
