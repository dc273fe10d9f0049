"""The learned calibration alone: corrected rate ω̂ = Ĉω·ω_imu with Ĉω = I + Δ (scale and misalignment, 9 numbers).

The same input/output contract as the gyro denoisers (imu [B, T, 6] SI in, rate [B, T, 3] out, a streaming
``step`` with explicit state — none here), so training, export, int8, verify and the runtime treat it as one more
gyro model. Two ways to get one: train Δ alone (``model.kind: gyro_calibration``: the denoisers' loss, crops,
augmentation and early stopping, nothing else to learn), or take a trained denoiser's Ĉω with its network
switched off (``from_denoiser``; ``imuedge export --form calibration``). Δ starts at zero: an untrained model is
the rest-calibrated gyro itself.

``diagonal=True`` keeps only Δ's diagonal — a per-axis scale, 3 numbers (``model.args: {diagonal: true}`` to train
it alone, ``imuedge export --form diagonal`` to take it from any model's Ĉω). Measured on BROAD, leave one power-up
out: the per-axis scale transfers to a power-up the model never saw where the off-diagonal (non-orthogonality)
part does not (docs/gyro_pipelines.md).
"""

from __future__ import annotations

import torch
from torch import nn

from imuedge.core.manifest import ModelKind


class GyroCalibration(nn.Module):
    kind = ModelKind.GYRO_CALIBRATION.value
    receptive_field_frames = 1  # each output depends on its own frame only

    def __init__(self, diagonal: bool = False):
        super().__init__()
        self.diagonal = bool(diagonal)
        self.calibration_delta = nn.Parameter(torch.zeros(3, 3))
        # a buffer, not a Python branch: the exported graph is the same product either way
        self.register_buffer("delta_mask", torch.eye(3) if self.diagonal else torch.ones(3, 3), persistent=False)
        self.blocks = nn.ModuleList()  # no network: export's BatchNorm folding and state naming find nothing

    @classmethod
    def from_denoiser(cls, denoiser: nn.Module, diagonal: bool = False) -> GyroCalibration:
        """The learned Ĉω of ``denoiser`` (or of another calibration) with its network correction ω̃ dropped; its
        diagonal alone (a per-axis scale) with ``diagonal``."""
        model = cls(diagonal)
        with torch.no_grad():
            delta = denoiser.calibration_matrix().float() - torch.eye(3)
            model.calibration_delta.copy_(delta * model.delta_mask)
        return model.eval()

    def set_normalization(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Nothing to normalise for (the denoisers' trainer calls this on every gyro model)."""

    def calibration_matrix(self) -> torch.Tensor:
        return torch.eye(3, dtype=self.calibration_delta.dtype) + self.calibration_delta * self.delta_mask

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        """imu [B, T, 6] SI → calibrated rate [B, T, 3] rad/s."""
        return imu[..., :3] @ self.calibration_matrix().T

    def step(self, imu: torch.Tensor, state: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        return self.forward(imu), []

    def initial_state(self, batch: int = 1) -> list[torch.Tensor]:
        return []
