"""Gyro-correction networks of the kind robotics engineers write, as a module file to copy.

The model contract (docs/bring_your_own_model.md): ``forward(imu)`` takes imu [B, T, 6] — gyro rad/s (3), then
specific force m/s² (3), body frame — and returns [B, T, 3]: a correction added to the gyro (``output: correction``,
the default) or the corrected rate itself (``output: rates``). Output frame t may depend on frames ≤ t only. Write
the ordinary whole-sequence forward: ``imuedge export`` turns it into the streaming step (shift buffers for
left-padded convolutions, carried h/c for LSTM/GRU) and refuses, by layer, what a step cannot compute.

Use one in a training config:

    model:
      class: examples/gyro_nets.py:CausalTcn     # or an importable "my_pkg.my_nets:CausalTcn"
      args: {channels: 32, dilations: [1, 2, 4, 8]}
      output: correction
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

# the gyro's scale: a network output of 1 is this correction (a random start adds little to the gyro)
CORRECTION_RAD_S = 0.01


def _gyro_scale_input(imu: torch.Tensor) -> torch.Tensor:
    """imu [B, T, 6] SI → roughly unit-scale features (gravity taken off the z accelerometer)."""
    return torch.cat([imu[..., :3], (imu[..., 3:] - torch.tensor([0.0, 0.0, 9.81])) / 9.81], dim=-1)


class CausalTcn(nn.Module):
    """A temporal convolutional network: causal dilated Conv1d (kernel 3), GELU, residual adds."""

    def __init__(self, channels: int = 32, kernel: int = 3, dilations: tuple[int, ...] = (1, 2, 4, 8)):
        super().__init__()
        self.pads = [(kernel - 1) * d for d in dilations]
        self.inp = nn.Conv1d(6, channels, 1)
        self.convs = nn.ModuleList(nn.Conv1d(channels, channels, kernel, dilation=d) for d in dilations)
        self.out = nn.Conv1d(channels, 3, 1)

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        x = self.inp(_gyro_scale_input(imu).transpose(1, 2))
        for pad, conv in zip(self.pads, self.convs):
            x = x + F.gelu(conv(F.pad(x, (pad, 0))))
        return CORRECTION_RAD_S * self.out(x).transpose(1, 2)


class GruNet(nn.Module):
    """A stacked GRU over the IMU frames and a Linear read-out."""

    def __init__(self, hidden: int = 64, layers: int = 2):
        super().__init__()
        self.gru = nn.GRU(6, hidden, num_layers=layers, batch_first=True)
        self.head = nn.Linear(hidden, 3)

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        features, _ = self.gru(_gyro_scale_input(imu))
        return CORRECTION_RAD_S * self.head(features)


class SeparableConvLstm(nn.Module):
    """Depthwise-separable causal convolution (groups = channels, then 1×1), LayerNorm over channels, an LSTM."""

    def __init__(self, channels: int = 24, kernel: int = 5, dilation: int = 2, hidden: int = 32):
        super().__init__()
        self.widen = nn.Conv1d(6, channels, 1)
        # written as symmetric padding plus a trailing slice: the converter accepts either way of being causal
        self.trim = (kernel - 1) * dilation
        self.depthwise = nn.Conv1d(channels, channels, kernel, dilation=dilation, groups=channels, padding=self.trim)
        self.pointwise = nn.Conv1d(channels, channels, 1)
        self.norm = nn.LayerNorm(channels)
        self.lstm = nn.LSTM(channels, hidden, batch_first=True)
        self.head = nn.Linear(hidden, 3)

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        x = self.depthwise(self.widen(_gyro_scale_input(imu).transpose(1, 2)))[:, :, :-self.trim]
        x = F.silu(self.pointwise(x)).transpose(1, 2)
        features, _ = self.lstm(self.norm(x))
        return CORRECTION_RAD_S * self.head(features)


class GatedTcn(nn.Module):
    """WaveNet-style gated residual blocks: tanh(filter) · sigmoid(gate), a residual and a skip path."""

    def __init__(self, channels: int = 16, kernel: int = 2, dilations: tuple[int, ...] = (1, 2, 4, 8, 16)):
        super().__init__()
        self.pads = [(kernel - 1) * d for d in dilations]
        self.inp = nn.Conv1d(6, channels, 1)
        self.filters = nn.ModuleList(nn.Conv1d(channels, channels, kernel, dilation=d) for d in dilations)
        self.gates = nn.ModuleList(nn.Conv1d(channels, channels, kernel, dilation=d) for d in dilations)
        self.residuals = nn.ModuleList(nn.Conv1d(channels, channels, 1) for _ in dilations)
        self.out = nn.Sequential(nn.ReLU(), nn.Conv1d(channels, 3, 1))

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        x = self.inp(_gyro_scale_input(imu).transpose(1, 2))
        skip = None
        for pad, f, g, r in zip(self.pads, self.filters, self.gates, self.residuals):
            padded = F.pad(x, (pad, 0))
            gated = torch.tanh(f(padded)) * torch.sigmoid(g(padded))
            skip = gated if skip is None else skip + gated
            x = x + r(gated)
        return CORRECTION_RAD_S * self.out(skip).transpose(1, 2)
