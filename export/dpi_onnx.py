"""DPI-LSTM's graphs, in both inference forms, so the two can be compared on the vehicle; the modules here are the
PyTorch references the built graphs are checked against.

Outputs per frame k: the preintegrated increments over the last W frames (k−W+1 … k), body frame
at the window start — ``delta_p_m`` [1, T, 3], ``delta_v_m_s`` [1, T, 3], ``delta_quat_wxyz``
[1, T, 4] (unit) — which the runtime composes into a pose with the navigation equations. A residual
model outputs the corrections to the runtime's own preintegration of those frames instead
(``delta_p_correction_m``, ``delta_v_correction_m_s``, ``delta_rotvec_correction_rad``, each [1, T, 3];
``core.window_increments``): the preintegration stays outside the graph, one cheap float update a sample.

- **stateful**: each encoder layer's h and c (each [1, 1, hidden]) are the state; one LSTM step a frame. Its
  graphs are converted from the module (``streaming_converter``), as every gyro model's are: the normalisation
  folds into the first LSTM, and the two heads fuse into one MatMul, one GELU and one block-diagonal MatMul.
- **window** stays built by hand (``compact_step.dpi_window_step_model``): each output re-runs the LSTM from zero
  state over its own W-frame window, which is not a streaming rule of any layer.
  The last W−1 raw frames are the state (``window_buffer`` [1, W−1, 6]); every frame
  the W-frame window ending there is run from zero LSTM state (W LSTM steps a frame). The buffer
  starts as zeros, so the first W−1 outputs are warm-up (``warmup_frames``), not estimates.
"""

from __future__ import annotations

import torch
from torch import nn

from imuedge.core.window_increments import ABSOLUTE_OUTPUTS, RESIDUAL_OUTPUTS
from imuedge.export.compact_step import dpi_window_step_model
from imuedge.export.streaming_converter import convert
from imuedge.export.streaming_onnx import Graph, sequence_of


def dpi_output_names(model) -> dict[str, int]:
    """The graph's outputs and their widths: increments, or a residual model's corrections."""
    return RESIDUAL_OUTPUTS if model.residual else ABSOLUTE_OUTPUTS


def _split(translation: torch.Tensor, rotation: torch.Tensor):
    return translation[..., :3], translation[..., 3:], rotation


class _StatefulSequence(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, imu):
        translation, quat, _, _ = self.model.forward_sequence(imu)
        return _split(translation, quat)


def _windows_ending_at_each_frame(frames: torch.Tensor, window: int) -> torch.Tensor:
    """frames [1, W−1+T, 6] → [T, W, 6], row t the window ending at frame W−1+t."""
    # the PyTorch reference of the window graphs (compact_step.dpi_window_step_model gathers the same windows)
    count = frames.shape[1] - window + 1
    index = torch.arange(count).unsqueeze(1) + torch.arange(window).unsqueeze(0)
    return frames[0][index]


class _WindowStep(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, imu, window_buffer):
        frames = torch.cat([window_buffer, imu], dim=1)
        translation, quat, _ = self.model.forward_window(_windows_ending_at_each_frame(frames, self.model.window_frames))
        return (*_split(translation.unsqueeze(0), quat.unsqueeze(0)), frames[:, imu.shape[1]:])


class _WindowSequence(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, imu):
        w = self.model.window_frames
        frames = torch.cat([torch.zeros(1, w - 1, 6, dtype=imu.dtype), imu], dim=1)
        translation, quat, _ = self.model.forward_window(_windows_ending_at_each_frame(frames, w))
        return _split(translation.unsqueeze(0), quat.unsqueeze(0))


def dpi_graph(model, form: str, role: str) -> Graph:
    """``form`` = "stateful" | "window"; ``role`` = "step" | "sequence"."""
    model = model.eval()
    outputs = dpi_output_names(model)
    if form == "stateful":  # an ordinary causal module: the converter's, like every gyro model
        sequence = _StatefulSequence(model)
        converted = convert(sequence, list(outputs))
        state = {name: torch.from_numpy(value) for name, value in converted.state.items()}
        step = Graph(sequence, converted.outputs, converted.build, state)
        return step if role == "step" else sequence_of(step, sequence, "dpi_lstm_stateful_sequence")
    warmup = model.window_frames - 1
    step = Graph(_WindowStep(model), outputs, lambda frames: dpi_window_step_model(model, outputs, frames),
                 {"window_buffer": torch.zeros(1, warmup, 6)}, warmup)
    return step if role == "step" else sequence_of(step, _WindowSequence(model), "dpi_lstm_window_sequence")
