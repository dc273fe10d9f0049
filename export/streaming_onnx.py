"""A model's streaming step (and its full-sequence form) as ONNX with every state tensor explicit.

Graph inputs: ``imu`` [1, T, 6] in SI units (normalisation is inside the graph) and each state
tensor ``X`` as ``X_in``; outputs: the model's outputs [1, T, …] and each new state as ``X_out``.
Every gyro model — the shipped kinds and a user's class alike — is converted from its traced graph by
``streaming_converter`` (BatchNorm folded, dropout gone, linear maps fused, the LSTM weights as initializers, which
onnxruntime's dynamic LSTM quantization needs). The full-sequence graph is the step for a symbolic frame axis with
its state made constants of the initial state (``compact_step.without_state``). DPI-LSTM's graphs are in
``dpi_onnx``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import onnx
import torch
from torch import nn

from imuedge.core.manifest import IMU_INPUT, state_input_name, state_output_name
from imuedge.export.compact_step import DYNAMIC_FRAMES, without_state
from imuedge.export.streaming_converter import convert

GYRO_OUTPUTS = {"gyr_corrected_rad_s": 3}


@dataclass
class Graph:
    """One graph of a model directory: how to build it, and the PyTorch module it computes (the parity reference)."""

    module: nn.Module
    outputs: dict[str, int]  # output name → last-axis width (shape [1, T, width])
    build: Callable[[int | None], onnx.ModelProto]  # T frames (None: a symbolic T) → the graph built from the weights
    state: dict[str, torch.Tensor] = field(default_factory=dict)  # state name → initial value
    warmup_frames: int = 0  # outputs before this frame are not valid (window DPI-LSTM fills its buffer)
    receptive_field_frames: int | None = None  # measured from the graph; None: unbounded (a recurrent layer)


def sequence_of(step: Graph, module: nn.Module, name: str) -> Graph:
    """The whole-recording graph of ``step``: its state made constants of the initial state, no state I/O."""
    initial = {n: v.detach().cpu().numpy() for n, v in step.state.items()}
    return Graph(module, step.outputs, lambda frames: without_state(step.build(frames), initial, name),
                 warmup_frames=step.warmup_frames, receptive_field_frames=step.receptive_field_frames)


def gyro_graph(model: nn.Module, role: str) -> Graph:
    """Any gyro model of the contract, converted from its traced graph (``streaming_converter``): ``role`` = "step"
    (explicit state) or "sequence" (whole recording from the initial state)."""
    converted = convert(model.eval(), list(GYRO_OUTPUTS))
    state = {name: torch.from_numpy(value) for name, value in converted.state.items()}
    step = Graph(model, converted.outputs, converted.build, state, receptive_field_frames=converted.receptive_field_frames)
    if role == "step" or not state:  # no state: the step for a symbolic T is the sequence graph
        return step
    return sequence_of(step, model, "gyro_sequence")


def write_onnx(graph: Graph, path: str | Path, frames: int, dynamic_frames: bool = False) -> dict:
    """Write ``graph`` built for ``frames`` frames (a symbolic frame axis with ``dynamic_frames``); returns its I/O
    description."""
    inputs = [IMU_INPUT, *[state_input_name(n) for n in graph.state]]
    outputs = [*graph.outputs, *[state_output_name(n) for n in graph.state]]
    onnx.save(graph.build(DYNAMIC_FRAMES if dynamic_frames else frames), str(path))
    return {"inputs": inputs, "outputs": outputs, "state_shapes": {n: list(s.shape) for n, s in graph.state.items()},
            "chunk_frames": None if dynamic_frames else frames}

