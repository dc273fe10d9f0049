"""Causal dilated Conv1d block (Conv1d → BatchNorm → GELU → Dropout) with a streaming form.

Offline, the input is left-padded with (k−1)·d zeros; streaming, a shift buffer of the last
(k−1)·d inputs (initially zeros) is concatenated in front of the new frames. Both see exactly the
same numbers, which is what makes the exported step match the offline model.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


ACTIVATIONS = {"gelu": nn.GELU, "relu": nn.ReLU, "silu": nn.SiLU, "tanh": nn.Tanh, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
NORMS = ("batch", "layer", "none")


class ChannelLayerNorm(nn.Module):
    """LayerNorm over the channels of a [B, C, T] tensor (each frame on its own: streamable)."""

    def __init__(self, channels: int):
        super().__init__()
        self.norm = nn.LayerNorm(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x.transpose(1, 2)).transpose(1, 2)


def _norm(kind: str, channels: int) -> nn.Module:
    if kind not in NORMS:
        raise ValueError(f"norm {kind!r}, expected one of {list(NORMS)}")
    return {"batch": lambda: nn.BatchNorm1d(channels), "layer": lambda: ChannelLayerNorm(channels), "none": nn.Identity}[kind]()


def _activation(kind: str) -> nn.Module:
    if kind not in ACTIVATIONS:
        raise ValueError(f"activation {kind!r}, expected one of {sorted(ACTIVATIONS)}")
    return ACTIVATIONS[kind]()


class CausalConvBlock(nn.Module):
    def __init__(self, in_channels: int, out_channels: int, kernel: int, dilation: int, dropout: float,
                 norm_and_activation: bool = True, activation: str = "gelu", norm: str = "batch"):
        super().__init__()
        self.conv = nn.Conv1d(in_channels, out_channels, kernel, dilation=dilation)
        self.norm = _norm(norm, out_channels) if norm_and_activation else nn.Identity()
        self.activation = _activation(activation) if norm_and_activation else nn.Identity()
        self.dropout = nn.Dropout(dropout) if norm_and_activation else nn.Identity()
        self.buffer_frames = (kernel - 1) * dilation
        self.in_channels = in_channels

    def _body(self, padded: torch.Tensor) -> torch.Tensor:
        return self.dropout(self.activation(self.norm(self.conv(padded))))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [B, C_in, T] → [B, C_out, T]; output t sees inputs ≤ t only."""
        return self._body(F.pad(x, (self.buffer_frames, 0)))

    def step(self, x: torch.Tensor, buffer: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: [B, C_in, T] new frames, buffer: [B, C_in, (k−1)·d] → (output [B, C_out, T], new buffer)."""
        full = torch.cat((buffer, x), dim=2)
        return self._body(full), full[:, :, full.shape[2] - self.buffer_frames:]

    def initial_buffer(self, batch: int = 1) -> torch.Tensor:
        return torch.zeros(batch, self.in_channels, self.buffer_frames)


def receptive_field_frames(blocks: list[CausalConvBlock]) -> int:
    return 1 + sum(b.buffer_frames for b in blocks)
