"""A model's streaming step (and its full-sequence form) as ONNX with every state tensor explicit.

Graph inputs: ``imu`` [1, T, 6] in SI units (normalisation is inside the graph) and each state
tensor ``X`` as ``X_in``; outputs: the model's outputs [1, T, …] and each new state as ``X_out``.
BatchNorm is folded into the preceding convolution and dropout is gone (eval mode) first.
Every graph is built node by node from the weights (``compact_step``: fewer nodes per call than a tracer
writes, no dependence on torch's ONNX exporters, and the LSTM weights as initializers, which onnxruntime's
dynamic LSTM quantization needs). The full-sequence graph is the step for a symbolic frame axis with its state
made constants of the initial state (``compact_step.without_state``).

This file holds the gyro models' graphs (UGDN, Gyros-Net, the calibration alone); DPI-LSTM's are in ``dpi_onnx``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import onnx
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from imuedge.core.manifest import IMU_INPUT, ModelKind, state_input_name, state_output_name
from imuedge.export.compact_step import (
    DYNAMIC_FRAMES,
    calibration_step_model,
    gyro_state_names,
    gyro_step_model,
    without_state,
)

GYRO_OUTPUTS = {"gyr_corrected_rad_s": 3}


@dataclass
class Graph:
    """One graph of a model directory: how to build it, and the PyTorch module it computes (the parity reference)."""

    module: nn.Module
    outputs: dict[str, int]  # output name → last-axis width (shape [1, T, width])
    build: Callable[[int | None], onnx.ModelProto]  # T frames (None: a symbolic T) → the graph built from the weights
    state: dict[str, torch.Tensor] = field(default_factory=dict)  # state name → initial value
    warmup_frames: int = 0  # outputs before this frame are not valid (window DPI-LSTM fills its buffer)


def sequence_of(step: Graph, module: nn.Module, name: str) -> Graph:
    """The whole-recording graph of ``step``: its state made constants of the initial state, no state I/O."""
    initial = {n: v.detach().cpu().numpy() for n, v in step.state.items()}
    return Graph(module, step.outputs, lambda frames: without_state(step.build(frames), initial, name),
                 warmup_frames=step.warmup_frames)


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
    if folded.kind == ModelKind.GYRO_CALIBRATION:  # no state: the step for a symbolic T is the sequence graph
        return Graph(folded, GYRO_OUTPUTS, lambda frames: calibration_step_model(folded, GYRO_OUTPUTS, frames))
    step = Graph(folded, GYRO_OUTPUTS, lambda frames: gyro_step_model(folded, GYRO_OUTPUTS, frames), gyro_initial_state(folded))
    return step if role == "step" else sequence_of(step, folded, f"{folded.kind}_sequence")


def write_onnx(graph: Graph, path: str | Path, frames: int, dynamic_frames: bool = False) -> dict:
    """Write ``graph`` built for ``frames`` frames (a symbolic frame axis with ``dynamic_frames``); returns its I/O
    description."""
    inputs = [IMU_INPUT, *[state_input_name(n) for n in graph.state]]
    outputs = [*graph.outputs, *[state_output_name(n) for n in graph.state]]
    onnx.save(graph.build(DYNAMIC_FRAMES if dynamic_frames else frames), str(path))
    return {"inputs": inputs, "outputs": outputs, "state_shapes": {n: list(s.shape) for n, s in graph.state.items()},
            "chunk_frames": None if dynamic_frames else frames}

