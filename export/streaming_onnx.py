"""Trace a gyro denoiser's streaming step to ONNX with every state tensor explicit.

Graph inputs: ``imu`` [1, T, 6] (SI units; normalisation is inside the graph) and the state
(each causal conv's shift buffer, then the LSTM's h and c for UGDN); outputs: ``gyr_corrected_rad_s``
[1, T, 3] and the new state. BatchNorm is folded into the preceding convolution and dropout is
gone (eval mode) before tracing. Exported with torch's legacy exporter (``dynamo=False``, opset
17, fixed shapes): it keeps LSTM weights as initializers, which onnxruntime's dynamic LSTM
quantization needs (see ../shared/DESIGN.md).

First part of issue 5: the manifest, DPI-LSTM, quantization and ``imuedge export`` come next.
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

ONNX_OPSET = 17


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """A copy of ``model`` in eval mode with each block's BatchNorm folded into its Conv1d."""
    folded = copy.deepcopy(model).eval()
    for block in folded.blocks:
        if isinstance(block.norm, nn.BatchNorm1d):
            block.conv = fuse_conv_bn_eval(block.conv, block.norm)
            block.norm = nn.Identity()
    return folded


class _GyroStep(nn.Module):
    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, imu: torch.Tensor, *state: torch.Tensor):
        rate, new_state = self.model.step(imu, list(state))
        return (rate, *new_state)


def state_names(model: nn.Module) -> list[str]:
    names = [f"conv{i}_buffer" for i in range(len(model.blocks))]
    if hasattr(model, "lstm"):
        names += ["lstm_h", "lstm_c"]
    return names


def export_gyro_step(model: nn.Module, path: str | Path, chunk_frames: int) -> dict:
    """Write the T = ``chunk_frames`` streaming step; returns its I/O description."""
    folded = fold_batchnorm(model)
    state = folded.initial_state(1)
    names = state_names(folded)
    inputs = ["imu", *[f"{n}_in" for n in names]]
    outputs = ["gyr_corrected_rad_s", *[f"{n}_out" for n in names]]
    with torch.no_grad():
        torch.onnx.export(_GyroStep(folded), (torch.zeros(1, chunk_frames, 6), *state), str(path),
                          input_names=inputs, output_names=outputs, opset_version=ONNX_OPSET, dynamo=False)
    return {"inputs": inputs, "outputs": outputs, "state_shapes": {n: list(s.shape) for n, s in zip(names, state)},
            "chunk_frames": chunk_frames}
