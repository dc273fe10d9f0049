"""DPI-LSTM over a whole recording: increments for windows ending at the given frames.

window form — each increment from its own W-frame window (LSTM from zero state);
stateful form — one pass over the recording with carried state, read at the same frames.
A residual model's corrections are applied to the plain preintegration of the same windows with
``core.window_increments.apply_corrections``, the function the vehicle uses.
"""

from __future__ import annotations

import numpy as np
import torch

from imuedge.core.window_increments import apply_corrections
from imuedge.train.evaluation.preintegration import Increments, imu_increments

_WINDOW_BATCH = 4096


@torch.no_grad()
def dpi_increments(model, imu: np.ndarray, t_s: np.ndarray, ends: np.ndarray, form: str,
                   specific_force_bias_m_s2: np.ndarray | None = None) -> Increments:
    """Increments (s = k − W → k) for each k in ``ends`` (every k ≥ W); a residual model corrects the plain
    preintegration of ``imu`` with ``specific_force_bias_m_s2`` (the rest's, ``ModelInput``) removed."""
    w = model.window_frames
    model.eval()
    if form == "window":
        index = ends[:, None] - w + np.arange(w)[None, :]
        windows = torch.from_numpy(imu[index].astype(np.float32))
        parts = [model.forward_window(windows[i:i + _WINDOW_BATCH]) for i in range(0, len(windows), _WINDOW_BATCH)]
        translation = torch.cat([p[0] for p in parts]).double().numpy()
        rotation = torch.cat([p[1] for p in parts]).double().numpy()
    else:
        out = model.forward_sequence(torch.from_numpy(imu.astype(np.float32)).unsqueeze(0))
        translation = out[0][0, ends - 1].double().numpy()
        rotation = out[1][0, ends - 1].double().numpy()
    if getattr(model, "residual", False):
        acc_bias = np.zeros(3) if specific_force_bias_m_s2 is None else specific_force_bias_m_s2
        plain = imu_increments(t_s, imu[:, :3], imu[:, 3:] - acc_bias, ends - w, ends)
        dq, dv, dp = apply_corrections(plain.dq, plain.dv_m_s, plain.dp_m, translation[:, :3], translation[:, 3:], rotation)
        return Increments(ends - w, ends, plain.dt_s, dq, dv, dp)
    quat = rotation / np.linalg.norm(rotation, axis=1, keepdims=True)
    return Increments(ends - w, ends, t_s[ends] - t_s[ends - w], quat, translation[:, 3:], translation[:, :3])
