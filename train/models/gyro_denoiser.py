"""Gyro denoisers: corrected rate ω̂ = Ĉω·ω_imu + ω̃, with ω̃ from a causal network of the IMU.

- **Gyros-Net** (Brossard et al. 2020): dilated convolutions only — kernel 7, dilations 1/4/16/64,
  channels 6→16→32→64→128, then a 1×1 convolution to 3.
- **UGDN** (UGDN §3.3, Table 1): four causal dilated convolutions 6→16 (k7 d1), 16→64 (k7 d4),
  64→128 (k7 d16), 128→3 (k7 d1), each Conv1d + BatchNorm + GELU + Dropout, then a 2-layer
  LSTM (3→3) that gives the time-varying correction.

Inputs are SI units ([B, T, 6]: gyro rad/s then accel m/s²); the model normalises them with the
training-set statistics it stores as buffers (so they travel in the checkpoint and into ONNX).
The network output is scaled by ``correction_scale_rad_s``, the calibration matrix starts at the
identity and the last layer's output starts at zero (Gyros-Net: zero 1×1 conv; UGDN: zero cell
candidate in the top LSTM layer, so its c and h stay 0), so an untrained model is plain
integration of its input — training moves away from that only where the loss says so.
"""

from __future__ import annotations

import torch
from torch import nn

from imuedge.core.manifest import ModelKind
from imuedge.train.models.causal_conv import CausalConvBlock, receptive_field_frames


def _conv_stack(channels, kernel: int, dilations, dropout: float, activation: str, norm: str) -> list[CausalConvBlock]:
    if len(dilations) != len(channels):
        raise ValueError(f"{len(channels)} channel widths but {len(dilations)} dilations: one per block")
    widths = (6, *channels)
    return [CausalConvBlock(widths[i], widths[i + 1], kernel, dilations[i], dropout, activation=activation, norm=norm)
            for i in range(len(channels))]


class _GyroDenoiser(nn.Module):
    """Shared parts: normalisation buffers, calibration branch, the conv stack."""

    kind = ""

    def __init__(self, blocks: list[CausalConvBlock], correction_scale_rad_s: float):
        super().__init__()
        self.blocks = nn.ModuleList(blocks)
        self.correction_scale_rad_s = correction_scale_rad_s
        self.calibration_delta = nn.Parameter(torch.zeros(3, 3))  # Ĉω = I + delta
        self.register_buffer("input_mean", torch.zeros(6))
        self.register_buffer("input_std", torch.ones(6))

    def set_normalization(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.input_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.input_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(1e-6))

    @property
    def receptive_field_frames(self) -> int:
        return receptive_field_frames(list(self.blocks))

    def calibration_matrix(self) -> torch.Tensor:
        return torch.eye(3, dtype=self.calibration_delta.dtype) + self.calibration_delta

    def _normalized_channels_first(self, imu: torch.Tensor) -> torch.Tensor:
        return ((imu - self.input_mean) / self.input_std).transpose(1, 2)

    def _calibrated(self, imu: torch.Tensor) -> torch.Tensor:
        return imu[..., :3] @ self.calibration_matrix().T

    def _conv_features(self, imu: torch.Tensor) -> torch.Tensor:
        x = self._normalized_channels_first(imu)
        for block in self.blocks:
            x = block(x)
        return x.transpose(1, 2)  # [B, T, C]

    def _conv_features_step(self, imu: torch.Tensor, buffers: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        x = self._normalized_channels_first(imu)
        new_buffers = []
        for block, buffer in zip(self.blocks, buffers):
            x, new_buffer = block.step(x, buffer)
            new_buffers.append(new_buffer)
        return x.transpose(1, 2), new_buffers

    def initial_state(self, batch: int = 1) -> list[torch.Tensor]:
        return [b.initial_buffer(batch) for b in self.blocks]


class GyrosNet(_GyroDenoiser):
    kind = ModelKind.GYROS_NET.value

    def __init__(self, channels: tuple[int, ...] = (16, 32, 64, 128), kernel: int = 7,
                 dilations: tuple[int, ...] = (1, 4, 16, 64), dropout: float = 0.1,
                 correction_scale_rad_s: float = 0.05, activation: str = "gelu", norm: str = "batch"):
        blocks = _conv_stack(channels, kernel, dilations, dropout, activation, norm)
        widths = (6, *channels)
        blocks.append(CausalConvBlock(widths[-1], 3, 1, 1, 0.0, norm_and_activation=False))
        super().__init__(blocks, correction_scale_rad_s)
        nn.init.zeros_(blocks[-1].conv.weight)  # start as plain integration of the input
        nn.init.zeros_(blocks[-1].conv.bias)

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        """imu [B, T, 6] SI → corrected rate [B, T, 3] rad/s."""
        return self._calibrated(imu) + self.correction_scale_rad_s * self._conv_features(imu)

    def step(self, imu: torch.Tensor, state: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        features, buffers = self._conv_features_step(imu, state)
        return self._calibrated(imu) + self.correction_scale_rad_s * features, buffers


class Ugdn(_GyroDenoiser):
    kind = ModelKind.UGDN.value

    def __init__(self, channels: tuple[int, ...] = (16, 64, 128, 3), kernel: int = 7,
                 dilations: tuple[int, ...] = (1, 4, 16, 1), dropout: float = 0.1, lstm_layers: int = 2,
                 correction_scale_rad_s: float = 0.05, activation: str = "gelu", norm: str = "batch", lstm_hidden: int = 3):
        super().__init__(_conv_stack(channels, kernel, dilations, dropout, activation, norm), correction_scale_rad_s)
        self.lstm = nn.LSTM(channels[-1], lstm_hidden, num_layers=lstm_layers, batch_first=True)
        self.lstm_layers, self.lstm_hidden = lstm_layers, lstm_hidden
        # a wider LSTM is read out by a zero-initialised Linear; the paper's width (3) is the correction itself
        self.head = nn.Identity() if lstm_hidden == 3 else nn.Linear(lstm_hidden, 3)
        top, h = lstm_layers - 1, lstm_hidden
        with torch.no_grad():  # zero cell candidate (rows 2H:3H, gate order i, f, g, o) → h = 0 at start
            for name in (f"weight_ih_l{top}", f"weight_hh_l{top}", f"bias_ih_l{top}", f"bias_hh_l{top}"):
                getattr(self.lstm, name)[2 * h:3 * h].zero_()
            if isinstance(self.head, nn.Linear):
                self.head.weight.zero_()
                self.head.bias.zero_()

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        """imu [B, T, 6] SI → corrected rate [B, T, 3] rad/s (LSTM starts from zero state)."""
        correction, _ = self.lstm(self._conv_features(imu))
        return self._calibrated(imu) + self.correction_scale_rad_s * self.head(correction)

    def step(self, imu: torch.Tensor, state: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """state = conv buffers…, h [L, B, 3], c [L, B, 3]."""
        *buffers, h, c = state
        features, new_buffers = self._conv_features_step(imu, buffers)
        correction, (h, c) = self.lstm(features, (h, c))
        return self._calibrated(imu) + self.correction_scale_rad_s * self.head(correction), [*new_buffers, h, c]

    def initial_state(self, batch: int = 1) -> list[torch.Tensor]:
        zeros = torch.zeros(self.lstm_layers, batch, self.lstm_hidden)
        return [*super().initial_state(batch), zeros, zeros.clone()]
