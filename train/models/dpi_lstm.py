"""DPI-LSTM (DPI-LSTM §4–5, Table 2): a shared 2-layer LSTM encoder (hidden 128) over IMU frames,
then a position branch and an attitude branch (hidden 64 each), the attitude output normalised to
a unit quaternion.

What it estimates here — the IMU *preintegrated* pose over the last W frames (Forster et al. 2017):
ΔR = R_sᵀ R_k, Δv = R_sᵀ (v_k − v_s − g Δt), Δp = R_sᵀ (p_k − p_s − v_s Δt − ½ g Δt²) with s = k − W.
Those are functions of the IMU window alone (an absolute pose is not observable from 40 frames of
IMU), and the navigation equations compose them into a trajectory from a known start (see
``imuedge.core.dpi_pose``). The position branch gives (Δp, Δv), the attitude branch ΔR.

``dual_branch=False`` is the single-head ablation (the paper's LSTM and PI-LSTM rows): one 64-unit
head gives all ten numbers. Physics terms are in the loss, not the model.

``residual=True`` (residual DPI-LSTM): the heads output a correction to the window's own IMU
preintegration instead — (δp, δv) and a rotation vector δθ, ΔR = ΔR_imu ⊗ Exp(δθ) — with the last
layers zero-initialised, so an untrained model is plain preintegration (``core.window_increments``).
The plain increments come from outside the network (``to_increments``'s ``base``): in training and
evaluation from ``train.preintegration``, on the vehicle from the runtime's ``WindowPreintegrator``;
the ONNX graph carries only the network.

Two inference forms: **window** — each output from its own W-frame window, LSTM from zero state
(``forward_window``); **stateful** — the LSTM carries h/c from frame to frame over the whole stream
(``forward_sequence``), trained with truncated back-propagation through time.
"""

from __future__ import annotations

import torch
from torch import nn

from imuedge.core.manifest import ModelKind
from imuedge.train.rotations_torch import quat_multiply, quat_normalize, so3_exp

TRANSLATION_OUTPUTS = 6  # Δp (m), Δv (m/s), body frame at the window start
QUATERNION_OUTPUTS = 4
ROTVEC_OUTPUTS = 3  # residual form: δθ (rad)


def _head(hidden: int, branch_hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(hidden, branch_hidden), nn.GELU(), nn.Linear(branch_hidden, outputs))


class DpiLstm(nn.Module):
    kind = ModelKind.DPI_LSTM.value

    def __init__(self, window_frames: int = 40, hidden: int = 128, layers: int = 2, branch_hidden: int = 64,
                 dual_branch: bool = True, stateful: bool = False, residual: bool = False):
        super().__init__()
        self.window_frames = window_frames
        self.hidden = hidden
        self.layers = layers
        self.dual_branch = dual_branch
        self.stateful = stateful
        self.residual = residual
        rotation_outputs = ROTVEC_OUTPUTS if residual else QUATERNION_OUTPUTS
        self.encoder = nn.LSTM(6, hidden, num_layers=layers, batch_first=True)
        if dual_branch:
            self.position_head = _head(hidden, branch_hidden, TRANSLATION_OUTPUTS)
            self.attitude_head = _head(hidden, branch_hidden, rotation_outputs)
        else:
            self.joint_head = _head(hidden, branch_hidden, TRANSLATION_OUTPUTS + rotation_outputs)
        self.register_buffer("input_mean", torch.zeros(6))
        self.register_buffer("input_std", torch.ones(6))
        self.register_buffer("translation_mean", torch.zeros(TRANSLATION_OUTPUTS))  # residual: stays zero
        self.register_buffer("translation_std", torch.ones(TRANSLATION_OUTPUTS))  # residual: the correction's scale
        if residual:
            self.register_buffer("rotation_std", torch.ones(ROTVEC_OUTPUTS))
            self._init_zero_correction()
        else:
            self._init_identity_attitude()

    def _last_layers(self) -> list[nn.Linear]:
        return [self.position_head[-1], self.attitude_head[-1]] if self.dual_branch else [self.joint_head[-1]]

    def _init_identity_attitude(self) -> None:
        with torch.no_grad():
            self._last_layers()[-1].bias[-4:] = torch.tensor([1.0, 0.0, 0.0, 0.0])

    def _init_zero_correction(self) -> None:
        """Zero output weights and biases: the correction starts at exactly zero; the gradient still
        reaches these layers (it is the hidden layers' that is zero at the first step)."""
        with torch.no_grad():
            for layer in self._last_layers():
                layer.weight.zero_()
                layer.bias.zero_()

    def set_normalization(self, input_mean, input_std, translation_mean, translation_std, rotation_std=None) -> None:
        """Input statistics; the translation outputs' mean and scale (residual: zero mean, the correction's scale,
        and ``rotation_std`` the rotation correction's scale in rad)."""
        self.input_mean.copy_(torch.as_tensor(input_mean, dtype=torch.float32))
        self.input_std.copy_(torch.as_tensor(input_std, dtype=torch.float32).clamp_min(1e-6))
        self.translation_mean.copy_(torch.as_tensor(translation_mean, dtype=torch.float32))
        self.translation_std.copy_(torch.as_tensor(translation_std, dtype=torch.float32).clamp_min(1e-6))
        if self.residual:
            self.rotation_std.copy_(torch.as_tensor(rotation_std, dtype=torch.float32).clamp_min(1e-6))

    def _heads(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """features [..., H] → (Δp Δv [..., 6] SI, unit ΔR quaternion [..., 4], raw quaternion [..., 4]);
        residual: (δp δv [..., 6] SI, δθ [..., 3] rad, None)."""
        if self.dual_branch:
            translation, rotation = self.position_head(features), self.attitude_head(features)
        else:
            joint = self.joint_head(features)
            translation, rotation = joint[..., :TRANSLATION_OUTPUTS], joint[..., TRANSLATION_OUTPUTS:]
        translation = translation * self.translation_std + self.translation_mean
        if self.residual:
            return translation, rotation * self.rotation_std, None
        return translation, quat_normalize(rotation), rotation

    def to_increments(self, translation: torch.Tensor, rotation: torch.Tensor, quat_raw: torch.Tensor | None,
                      base: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The heads' outputs as increments (Δp Δv [..., 6], unit ΔR [..., 4], raw quaternion [..., 4]);
        ``base`` holds the plain preintegration of the same windows (base_dp, base_dv, base_dq), used when residual."""
        if not self.residual:
            return translation, rotation, quat_raw
        plain = torch.cat([base["base_dp"], base["base_dv"]], dim=-1)
        quat = quat_normalize(quat_multiply(base["base_dq"], so3_exp(rotation)))
        return translation + plain, quat, quat

    def _normalized(self, imu: torch.Tensor) -> torch.Tensor:
        return (imu - self.input_mean) / self.input_std

    def forward_window(self, windows: torch.Tensor):
        """windows [B, W, 6] SI → the heads' outputs for the last frame of each window (LSTM from zero state)."""
        features, _ = self.encoder(self._normalized(windows))
        return self._heads(features[:, -1])

    def forward_sequence(self, imu: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None):
        """imu [B, T, 6] SI → (translation [B, T, 6], rotation [B, T, 4 or 3], quat_raw, (h, c)) with carried state."""
        features, new_state = self.encoder(self._normalized(imu), state)
        return (*self._heads(features), new_state)

    def initial_state(self, batch: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
        zeros = torch.zeros(self.layers, batch, self.hidden)
        return zeros, zeros.clone()
