"""The step-graph builder every export writes with, and the one graph still built by hand: DPI-LSTM's window form.

Why not torch's tracer: it writes what the Python does. For DPI-LSTM's T = 1 step that was 65 nodes, 30 after
onnxruntime's own fusion — the [layers, 1, H] state split per layer and concatenated back, a Transpose, Squeeze
and Reshape around each LSTM, normalisation as Sub/Div, each head as Reshape/Gemm/Gelu/Gemm/Reshape — and
measured here (scripts/step_node_profile.py) those small nodes cost about as much as both LSTM kernels. Every
streaming model (gyro models, DPI-LSTM stateful) is converted from its traced graph by ``streaming_converter``,
which writes with ``_GraphBuilder`` and reaches the compact form: per-layer h/c state in ONNX's layout, the
input normalisation folded into the first LSTM, BatchNorm into the Conv, linear maps fused, DPI-LSTM's two heads
as one MatMul, one GELU and one block-diagonal MatMul (``graph_fusion``).

The window form is built here: the W-frame windows ending at each of the T frames gathered from [buffer, imu]
with one Gather, one LSTM pass over all T windows as its batch (from zero state), the top layer's Y_h to the
heads. Re-running an LSTM from zero over each window is not the streaming rule of any layer, so no converter
rule makes it. The sequence graphs (a whole recording in one call, a dynamic frame axis, from the initial state)
are the step built for a symbolic T with each state input made a constant of its initial value
(``without_state``). Parity against PyTorch is tested for every graph (tests/test_export_parity.py,
tests/test_streaming_export.py, tests/test_bring_your_own_model.py).
"""

from __future__ import annotations

import math

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper

from imuedge.core.manifest import FRAMES_AXIS, IMU_CHANNELS, IMU_INPUT, state_input_name, state_output_name

ONNX_OPSET = 17


def _array(tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float32) if isinstance(tensor, torch.Tensor) else np.asarray(tensor, np.float32)


def rnn_gate_order(weights: np.ndarray, kind: str = "LSTM") -> np.ndarray:
    """PyTorch stacks LSTM gates i, f, g, o, ONNX i, o, f, c (c = PyTorch's g); GRU r, z, n → ONNX z, r, h."""
    if kind == "LSTM":
        i, f, g, o = np.split(weights, 4, axis=0)
        return np.concatenate([i, o, f, g], axis=0)
    r, z, n = np.split(weights, 3, axis=0)
    return np.concatenate([z, r, n], axis=0)


DYNAMIC_FRAMES = None  # ``frames`` of a graph whose frame axis is symbolic (the sequence graphs)
_TO_THE_END = np.iinfo(np.int64).max  # Slice's end for "to the last element"


class _GraphBuilder:
    """Nodes, initializers and I/O of one step graph, named as the manifest's contract says. ``frames`` = T, or
    DYNAMIC_FRAMES for a symbolic T."""

    def __init__(self, frames: int | None):
        self.frames = frames
        self.single = frames == 1  # T = 1: the shapes that let a few nodes go
        self.nodes: list[onnx.NodeProto] = []
        self.initializers: list[onnx.TensorProto] = []
        self._frames_dim = frames if frames is not None else FRAMES_AXIS
        self.inputs = [helper.make_tensor_value_info(IMU_INPUT, TensorProto.FLOAT, [1, self._frames_dim, IMU_CHANNELS])]
        self.outputs: list[onnx.ValueInfoProto] = []
        self.state_outputs: list[onnx.ValueInfoProto] = []
        self._count = 0

    def name(self, stem: str) -> str:
        self._count += 1
        return f"{stem}_{self._count}"

    def constant(self, stem: str, value, dtype=np.float32) -> str:
        name = self.name(stem)
        self.initializers.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def node(self, op: str, inputs: list[str], outputs: int | list[str] = 1, **attributes) -> list[str]:
        names = [self.name(op.lower()) for _ in range(outputs)] if isinstance(outputs, int) else outputs
        self.nodes.append(helper.make_node(op, inputs, names, **attributes))
        return names

    def one(self, op: str, inputs: list[str], **attributes) -> str:
        return self.node(op, inputs, 1, **attributes)[0]

    def state(self, name: str, shape: list[int]) -> tuple[str, str]:
        """Declares state ``name``; returns (graph input, graph output) names."""
        self.inputs.append(helper.make_tensor_value_info(state_input_name(name), TensorProto.FLOAT, shape))
        self.state_outputs.append(helper.make_tensor_value_info(state_output_name(name), TensorProto.FLOAT, shape))
        return state_input_name(name), state_output_name(name)

    def output(self, name: str, width: int) -> str:
        self.outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, self._frames_dim, width]))
        return name

    def model(self, graph_name: str) -> onnx.ModelProto:
        graph = helper.make_graph(self.nodes, graph_name, self.inputs, self.outputs + self.state_outputs, self.initializers)
        model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)], producer_name="imuedge")
        onnx.checker.check_model(model, full_check=True)
        return model

    def gelu(self, x: str) -> str:
        """Exact (erf) GELU as PyTorch's exporter writes it: onnxruntime fuses this pattern into one Gelu."""
        scaled = self.one("Div", [x, self.constant("sqrt2", math.sqrt(2.0))])
        erf_plus_one = self.one("Add", [self.one("Erf", [scaled]), self.constant("one", 1.0)])
        return self.one("Mul", [self.one("Mul", [x, erf_plus_one]), self.constant("half", 0.5)])

    def window_lstm(self, lstm: torch.nn.LSTM, windows: str, input_weight_scale, input_bias_shift) -> str:
        """Every layer of ``lstm`` over ``windows`` [W, B, in] (B sequences of W steps, each from zero state, the
        input normalisation folded into the first layer: W(x−μ)/σ = (W/σ)x − (W/σ)μ); the top layer's last step
        [1, B, H]."""
        x = windows
        for layer in range(lstm.num_layers):
            w_input = _array(getattr(lstm, f"weight_ih_l{layer}"))
            bias_input = _array(getattr(lstm, f"bias_ih_l{layer}"))
            if layer == 0:
                w_input = w_input * input_weight_scale[None, :]
                bias_input = bias_input + w_input @ input_bias_shift
            bias = np.concatenate([rnn_gate_order(bias_input), rnn_gate_order(_array(getattr(lstm, f"bias_hh_l{layer}")))])
            weights = [x, self.constant("W", rnn_gate_order(w_input)[None]),
                       self.constant("R", rnn_gate_order(_array(getattr(lstm, f"weight_hh_l{layer}")))[None]),
                       self.constant("B", bias[None]), ""]
            top = layer == lstm.num_layers - 1
            sequence, last = ("", self.name("lstm_y_h")) if top else (self.name("lstm_y"), "")
            self.node("LSTM", weights, [sequence, last], hidden_size=lstm.hidden_size)
            x = last if top else self.one("Squeeze", [sequence, self.constant("axes", [1], np.int64)])
        return x

    def last_frames(self, x: str, axis: int, count: int, out: str) -> None:
        """``out`` = the last ``count`` entries of ``x`` along ``axis`` (a shift buffer's next value)."""
        self.node("Slice", [x, self.constant("start", [-count], np.int64), self.constant("end", [_TO_THE_END], np.int64),
                            self.constant("axes", [axis], np.int64)], [out])


# ---------------------------------------------------------------------------------------------- DPI-LSTM


def _dpi_head_weights(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The heads as two matrices: first layers side by side [H, Σh], second block-diagonal [Σh, outputs] with the
    output scales (translation σ/μ; residual rotation σ) folded in. Columns: translation (6), rotation (3 or 4)."""
    heads = [model.position_head, model.attitude_head] if model.dual_branch else [model.joint_head]
    first_w = np.concatenate([_array(h[0].weight) for h in heads]).T
    first_b = np.concatenate([_array(h[0].bias) for h in heads])
    rows = [_array(h[2].weight).T for h in heads]
    second_w = np.zeros((sum(r.shape[0] for r in rows), sum(r.shape[1] for r in rows)), np.float32)
    row = col = 0
    for block in rows:
        second_w[row:row + block.shape[0], col:col + block.shape[1]] = block
        row, col = row + block.shape[0], col + block.shape[1]
    second_b = np.concatenate([_array(h[2].bias) for h in heads])
    translation = len(_array(model.translation_std))
    rotation_scale = _array(model.rotation_std) if model.residual else np.ones(second_w.shape[1] - translation, np.float32)
    scale = np.concatenate([_array(model.translation_std), rotation_scale])
    shift = np.concatenate([_array(model.translation_mean), np.zeros_like(rotation_scale)])
    return first_w, first_b, second_w * scale[None, :], second_b * scale + shift


def dpi_window_step_model(model, outputs: dict[str, int], frames: int | None) -> onnx.ModelProto:
    """DPI-LSTM window form: imu [1, T, 6] and the last W − 1 raw frames → for each of the T frames the heads'
    outputs over the W-frame window ending there (the LSTM from zero state, as ``forward_window``), and the new
    buffer. The windows are gathered at once ([T, W] indices) and run as one LSTM batch of T."""
    b = _GraphBuilder(frames)
    w = model.window_frames
    buffer_in, buffer_out = b.state("window_buffer", [1, w - 1, IMU_CHANNELS])
    joined = b.one("Concat", [buffer_in, IMU_INPUT], axis=1)  # [1, W − 1 + T, 6]
    b.last_frames(joined, 1, w - 1, buffer_out)
    t = b.one("Gather", [b.one("Shape", [IMU_INPUT]), b.constant("frames_axis", 1, np.int64)])
    starts = b.one("Unsqueeze", [b.one("Range", [b.constant("zero", 0, np.int64), t, b.constant("one", 1, np.int64)]),
                                 b.constant("axes", [1], np.int64)])  # [T, 1]
    indices = b.one("Add", [starts, b.constant("window_offsets", np.arange(w)[None, :], np.int64)])  # [T, W]
    frames_2d = b.one("Squeeze", [joined, b.constant("axes", [0], np.int64)])  # [W − 1 + T, 6]
    windows = b.one("Transpose", [b.one("Gather", [frames_2d, indices], axis=0)], perm=[1, 0, 2])  # [W, T, 6]
    std = _array(model.input_std)
    features = b.window_lstm(model.encoder, windows, 1.0 / std, -_array(model.input_mean))  # [1, T, H]
    _dpi_heads(b, model, features, outputs)
    return b.model("dpi_lstm_window_step")


def _dpi_heads(b: _GraphBuilder, model, features: str, outputs: dict[str, int]) -> None:
    """features [1, T, H] → the outputs, as the model's heads compute them."""
    first_w, first_b, second_w, second_b = _dpi_head_weights(model)
    hidden = b.gelu(b.one("Add", [b.one("MatMul", [features, b.constant("heads_w1", first_w)]), b.constant("heads_b1", first_b)]))
    heads = b.one("Add", [b.one("MatMul", [hidden, b.constant("heads_w2", second_w)]), b.constant("heads_b2", second_b)])
    names, widths = list(outputs), list(outputs.values())
    if model.residual:
        b.node("Split", [heads, b.constant("widths", widths, np.int64)], [b.output(n, w) for n, w in outputs.items()], axis=2)
    else:  # absolute: the quaternion normalised to unit length, as quat_normalize does
        *translation, raw_quat = b.node("Split", [heads, b.constant("widths", widths, np.int64)],
                                        [b.output(n, w) for n, w in list(outputs.items())[:2]] + [b.name("raw_quat")], axis=2)
        norm = b.one("ReduceL2", [raw_quat], axes=[2], keepdims=1)  # opset 17: axes an attribute
        b.node("Div", [raw_quat, norm], [b.output(names[2], widths[2])])


# ---------------------------------------------------------------------------------------------- sequence graphs


def without_state(step: onnx.ModelProto, initial_state: dict[str, np.ndarray], graph_name: str) -> onnx.ModelProto:
    """The step as a sequence graph: each state input a constant of its initial value, the state outputs dropped
    with the nodes that only fed them (a whole recording in one call, from the initial state)."""
    graph = step.graph
    constants = {state_input_name(name): value for name, value in initial_state.items()}
    dropped = {state_output_name(name) for name in initial_state}
    outputs = [o for o in graph.output if o.name not in dropped]
    nodes = list(graph.node)
    needed = {o.name for o in outputs}
    kept: list[onnx.NodeProto] = []
    for node in reversed(nodes):  # from the outputs back: a node stays if something kept reads one of its outputs
        if any(out and out in needed for out in node.output):
            kept.append(node)
            needed.update(i for i in node.input if i)
    kept.reverse()
    initializers = [i for i in graph.initializer if i.name in needed]
    initializers += [numpy_helper.from_array(np.asarray(v, np.float32), n) for n, v in constants.items() if n in needed]
    inputs = [i for i in graph.input if i.name not in constants]
    model = helper.make_model(helper.make_graph(kept, graph_name, inputs, outputs, initializers),
                              opset_imports=[helper.make_opsetid("", ONNX_OPSET)], producer_name="imuedge")
    onnx.checker.check_model(model, full_check=True)
    return model
