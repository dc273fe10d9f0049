"""A model's streaming step (and its full-sequence form) as ONNX with every state tensor explicit.

Graph inputs: ``imu`` [1, T, 6] in SI units (normalisation is inside the graph) and each state
tensor ``X`` as ``X_in``; outputs: the model's outputs [1, T, …] and each new state as ``X_out``.
BatchNorm is folded into the preceding convolution and dropout is gone (eval mode) first.
The steps are built node by node from the weights (``compact_step``: fewer nodes per call than the
tracer writes); the sequence graphs are traced with torch's legacy exporter (``dynamo=False``, opset 17, fixed shapes for the steps): it
keeps LSTM weights as initializers, which onnxruntime's dynamic LSTM quantization needs
(docs/architecture.md). The full-sequence graph has no state and a dynamic frame axis.

This file holds the gyro models' graphs (UGDN, Gyros-Net, the calibration alone); DPI-LSTM's are in ``dpi_onnx``.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import onnx
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from imuedge.core.manifest import IMU_CHANNELS, IMU_INPUT, ModelKind, state_input_name, state_output_name
from imuedge.export.compact_step import ONNX_OPSET, calibration_step_model, gyro_state_names, gyro_step_model

GYRO_OUTPUTS = {"gyr_corrected_rad_s": 3}


@dataclass
class Graph:
    """One traceable graph: the module, example state, and the names and widths of its outputs."""

    module: nn.Module
    outputs: dict[str, int]  # output name → last-axis width (shape [1, T, width])
    state: dict[str, torch.Tensor] = field(default_factory=dict)  # state name → initial value (the trace example)
    warmup_frames: int = 0  # outputs before this frame are not valid (window DPI-LSTM fills its buffer)
    build: Callable[[int], onnx.ModelProto] | None = None  # T frames → the graph built from the weights; None: traced


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """A copy of ``model`` in eval mode with each block's BatchNorm folded into its Conv1d."""
    folded = copy.deepcopy(model).eval()
    for block in getattr(folded, "blocks", []):
        if isinstance(block.norm, nn.BatchNorm1d):
            block.conv = fuse_conv_bn_eval(block.conv, block.norm)
            block.norm = nn.Identity()
    return folded


def gyro_initial_state(folded: nn.Module) -> dict[str, torch.Tensor]:
    """The compact step's state at the start: zero buffers, zero per-layer h/c ([1, 1, H] each)."""
    buffers = [b.initial_buffer(1) for b in folded.blocks if b.buffer_frames]
    lstm = [torch.zeros(1, 1, folded.lstm.hidden_size) for _ in range(2 * folded.lstm.num_layers)] if hasattr(folded, "lstm") else []
    return dict(zip(gyro_state_names(folded), buffers + lstm))


def gyro_graph(model: nn.Module, role: str) -> Graph:
    """``role`` = "step" (explicit state) or "sequence" (whole recording from the initial state)."""
    folded = fold_batchnorm(model)
    if role == "sequence":
        return Graph(folded, GYRO_OUTPUTS)
    if folded.kind == ModelKind.GYRO_CALIBRATION:
        return Graph(folded, GYRO_OUTPUTS, build=lambda frames: calibration_step_model(folded, GYRO_OUTPUTS, frames))
    return Graph(folded, GYRO_OUTPUTS, gyro_initial_state(folded),
                 build=lambda frames: gyro_step_model(folded, GYRO_OUTPUTS, frames))


def write_onnx(graph: Graph, path: str | Path, frames: int, dynamic_frames: bool = False) -> dict:
    """Write ``graph`` for inputs of ``frames`` frames (built, or traced); returns its I/O description."""
    inputs = [IMU_INPUT, *[state_input_name(n) for n in graph.state]]
    outputs = [*graph.outputs, *[state_output_name(n) for n in graph.state]]
    description = {"inputs": inputs, "outputs": outputs, "state_shapes": {n: list(s.shape) for n, s in graph.state.items()},
                   "chunk_frames": frames}
    if graph.build is not None:
        onnx.save(graph.build(frames), str(path))
        return description
    axes = {n: {1: "frames"} for n in [IMU_INPUT, *graph.outputs]} if dynamic_frames else None
    with torch.no_grad(), warnings.catch_warnings():
        # known and harmless here: Slice with steps ≠ 1 is not constant-folded; LSTM batch ≠ 1 (window
        # DPI-LSTM) with a dynamic length — the parity tests check both graphs at other lengths
        warnings.filterwarnings("ignore", message="Constant folding - Only steps=1", category=UserWarning)
        warnings.filterwarnings("ignore", message="Exporting a model to ONNX with a batch_size other than 1", category=UserWarning)
        torch.onnx.export(graph.module.eval(), (torch.zeros(1, frames, IMU_CHANNELS), *graph.state.values()), str(path),
                          input_names=inputs, output_names=outputs, opset_version=ONNX_OPSET, dynamo=False,
                          dynamic_axes=axes)
    return description

