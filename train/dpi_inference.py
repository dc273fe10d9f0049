"""DPI-LSTM over a whole recording: increments for windows ending at the given frames.

window form — each increment from its own W-frame window (LSTM from zero state);
stateful form — one pass over the recording with carried state, read at the same frames.
"""

from __future__ import annotations

import numpy as np
import torch

from imuedge.train.preintegration import Increments

_WINDOW_BATCH = 4096


@torch.no_grad()
def dpi_increments(model, imu: np.ndarray, t_s: np.ndarray, ends: np.ndarray, form: str) -> Increments:
    """Increments (s = k − W → k) for each k in ``ends`` (every k ≥ W)."""
    w = model.window_frames
    model.eval()
    if form == "window":
        index = ends[:, None] - w + np.arange(w)[None, :]
        windows = torch.from_numpy(imu[index].astype(np.float32))
        parts = [model.forward_window(windows[i:i + _WINDOW_BATCH]) for i in range(0, len(windows), _WINDOW_BATCH)]
        translation = torch.cat([p[0] for p in parts]).double().numpy()
        quat = torch.cat([p[1] for p in parts]).double().numpy()
    else:
        out = model.forward_sequence(torch.from_numpy(imu.astype(np.float32)).unsqueeze(0))
        translation = out[0][0, ends - 1].double().numpy()
        quat = out[1][0, ends - 1].double().numpy()
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return Increments(ends - w, ends, t_s[ends] - t_s[ends - w], quat, translation[:, 3:], translation[:, :3])
