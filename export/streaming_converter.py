"""The streaming converter: an ordinary causal PyTorch module (imu [B, T, 6] → outputs [B, T, width]) rewritten
as the step graphs the vehicle runs — T = 1, a fixed chunk, or a symbolic T — with every state tensor explicit.

Why by hand: torch's ONNX exporters write what the offline ``forward`` does (a padded whole sequence); neither
turns a left-padded convolution into a shift buffer or an LSTM's zero start into carried h/c. kws_streaming does
it per Keras layer and icefall has authors write ``streaming_forward``; here one streaming rule per layer type
works on the module's own traced graph (torch.fx), so a user's model needs no streaming code of its own.

How: the module is traced with torch.fx (its ``torch.nn`` layers stay whole, so a refusal can name the layer's
path in the model), then run twice on real frames of two lengths: a tensor whose size grows with T has a frame
axis, one that does not depend on the IMU is a constant (evaluated, not converted), and a number read from a
shape that changes with T is refused. Every tensor with a frame axis is tracked with how many frames before the
current chunk it holds (``past``: a left pad makes a shift buffer, a convolution consumes ``(k−1)·d``) and how
many after it the offline module would have (``future``: right padding, removed again only by a trailing slice).
A step cannot hold the future, so a layer that would need it is refused, naming how many frames it looks ahead.

Compact graphs: linear maps over channels (Linear, a matrix product, channel slices and concatenation, scaling,
shifts, sums of them) stay symbolic until a nonlinear layer needs their value, so a chain of them is one MatMul
(the output Ĉω·ω + s·ω̃ of a gyro denoiser is one MatMul of [imu, ω̃]); an affine map in front of an LSTM or GRU is
folded into its input weights; BatchNorm is folded into the convolution before it; each LSTM layer's h and c
are state tensors of their own in ONNX's layout; at T = 1 the layer's Y_h is both its output and the next input.

Nothing is dropped: a node the converter has no rule for is refused (``NotStreamable``) before a file is written.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import onnx
import torch
import torch.fx as fx
from onnx import helper, numpy_helper
from torch import nn
from torch.nn import functional as F

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_INPUT
from imuedge.export.compact_step import _GraphBuilder, rnn_gate_order
from imuedge.export.graph_fusion import fuse
from imuedge.train.models.contract import probe_imu

_TO_THE_END = np.iinfo(np.int64).max
_PROBE_FRAMES = (24, 32)  # two lengths: what grows with T has a frame axis
_UNBOUNDED = math.inf  # receptive field through a recurrent layer


class NotStreamable(ModelError):
    """The module holds something a streaming step cannot compute; the message names its path, type and why."""


# ---------------------------------------------------------------------------------------------- values


@dataclass(frozen=True)
class Stream:
    """A tensor with a frame axis, as the step graph holds it: ``layout`` names its three axes (B batch, T frames,
    C channels); it holds ``past`` frames before the current chunk; the offline module would hold ``future`` more
    after it (a step has none of those). ``history`` is how many frames back its values reach (inf: recurrent)."""

    name: str
    layout: str
    channels: int
    past: int = 0
    future: int = 0
    history: float = 0

    @property
    def time_axis(self) -> int:
        return self.layout.index("T")

    @property
    def channel_axis(self) -> int:
        return self.layout.index("C")


@dataclass
class Affine:
    """Σ sourceᵢ · Wᵢ + bias over the channel axis of channel-last streams of one alignment, not yet built."""

    terms: list[tuple[Stream, np.ndarray]]  # W [C_source, C_out]
    bias: np.ndarray  # [C_out]

    @property
    def channels(self) -> int:
        return int(self.bias.shape[0])

    @property
    def first(self) -> Stream:
        return self.terms[0][0]

    def scaled(self, scale: np.ndarray) -> Affine:
        return Affine([(s, w * scale[None, :]) for s, w in self.terms], self.bias * scale)

    def shifted(self, shift: np.ndarray) -> Affine:
        return Affine(list(self.terms), self.bias + shift)

    def mapped(self, matrix: np.ndarray) -> Affine:
        return Affine([(s, w @ matrix) for s, w in self.terms], self.bias @ matrix)


@dataclass
class RnnResult:
    """What an LSTM/GRU call returns: the output sequence (index 0); its final state (index 1) is refused if read."""

    output: Stream
    where: str


@dataclass(frozen=True)
class StateTensor:
    name: str
    shape: tuple[int, ...]


def _affine_of(stream: Stream) -> Affine:
    return Affine([(stream, np.eye(stream.channels, dtype=np.float64))], np.zeros(stream.channels))


def _aligned(a: Stream, b: Stream) -> bool:
    return (a.past, a.future, a.layout) == (b.past, b.future, b.layout)


# ---------------------------------------------------------------------------------------------- tracing


def _layer_path(node: fx.Node) -> tuple[str, str]:
    """(path of the layer in the model, its type) for a refusal message."""
    if node.op == "call_module":
        return str(node.target), ""
    stack = node.meta.get("nn_module_stack") or {}
    if stack:
        path, kind = list(stack.values())[-1]
        return str(path), getattr(kind, "__name__", str(kind))
    return "", ""


def _what(node: fx.Node, modules: dict[str, nn.Module]) -> str:
    if node.op == "call_module":
        return f"{node.target} ({type(modules[str(node.target)]).__name__})"
    target = node.target if isinstance(node.target, str) else getattr(node.target, "__name__", str(node.target))
    path, kind = _layer_path(node)
    inside = f"{path} ({kind}): " if path else "forward: "
    return f"{inside}{'.' if node.op == 'call_method' else ''}{target}"


def _refuse(node: fx.Node, modules: dict[str, nn.Module], why: str) -> NotStreamable:
    return NotStreamable(f"{_what(node, modules)}: {why}")


class _Recorder(fx.Interpreter):
    def __init__(self, module: fx.GraphModule):
        super().__init__(module)
        self.values: dict[fx.Node, Any] = {}

    def run_node(self, n: fx.Node) -> Any:
        value = super().run_node(n)
        self.values[n] = value
        return value


@dataclass
class TracedModule:
    """The fx graph of a module and, per node, its value on two probe lengths and whether it depends on the IMU."""

    graph: fx.GraphModule
    modules: dict[str, nn.Module]
    values: dict[int, dict[fx.Node, Any]]
    from_imu: set[fx.Node]
    output_widths: list[int]


def trace(module: nn.Module) -> TracedModule:
    module = module.eval()
    name = type(getattr(module, "net", module)).__name__
    try:
        graph = fx.symbolic_trace(module)
    except Exception as exc:  # noqa: BLE001 - fx raises many kinds; the user needs its words and the class
        raise NotStreamable(f"{name}: torch.fx cannot trace its forward ({type(exc).__name__}: "
                            f"{str(exc).splitlines()[0] if str(exc) else ''}); the converter needs a forward without "
                            "Python control flow on tensor values") from None
    modules = dict(graph.named_modules())
    placeholders = [n for n in graph.graph.nodes if n.op == "placeholder"]
    if len(placeholders) != 1:
        raise NotStreamable(f"{name}.forward takes {[p.target for p in placeholders]}: the model contract "
                            "is one input, imu [B, T, 6]")
    values = {}
    for frames in _PROBE_FRAMES:
        recorder = _Recorder(graph)
        with torch.no_grad():
            try:
                recorder.run(probe_imu(frames))
            except Exception as exc:  # noqa: BLE001
                first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                raise NotStreamable(f"{name}: forward fails on imu [1, {frames}, 6] ({type(exc).__name__}: {first_line})") from None
        values[frames] = recorder.values
    from_imu = set(placeholders)
    for node in graph.graph.nodes:
        if any(a in from_imu for a in node.all_input_nodes):
            from_imu.add(node)
    out_node = next(n for n in graph.graph.nodes if n.op == "output")
    outputs = values[_PROBE_FRAMES[0]][out_node]
    outputs = list(outputs) if isinstance(outputs, (tuple, list)) else [outputs]
    widths = []
    for index, out in enumerate(outputs):
        if not isinstance(out, torch.Tensor) or out.dim() != 3 or out.shape[:2] != (1, _PROBE_FRAMES[0]):
            shape = list(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
            raise NotStreamable(f"{name}: output {index} is {shape} for imu [1, {_PROBE_FRAMES[0]}, 6]; "
                                "the model contract is [B, T, width] with T the input's frames")
        widths.append(int(out.shape[2]))
    return TracedModule(graph, modules, values, from_imu, widths)


def frame_axis(traced: TracedModule, node: fx.Node) -> tuple[int | None, int]:
    """(the axis whose size grows with T, its size − T) of a tensor node; (None, 0) where no axis does."""
    a, b = (traced.values[f][node] for f in _PROBE_FRAMES)
    grows = [i for i in range(a.dim()) if a.shape[i] - _PROBE_FRAMES[0] == b.shape[i] - _PROBE_FRAMES[1]
             and a.shape[i] != b.shape[i]]
    return (grows[0], int(a.shape[grows[0]]) - _PROBE_FRAMES[0]) if len(grows) == 1 else (None, 0)


# ---------------------------------------------------------------------------------------------- causality


@torch.no_grad()
def lookahead_frames(module: nn.Module, frames: int = 512, probes: int = 6) -> int:
    """How many frames ahead the module looks, measured: frame t of a probe recording changed, the earliest output
    that changes is t − k. 0 for a causal module."""
    module = module.eval()
    imu = probe_imu(frames, seed=1)
    base = _first_output(module(imu))
    worst = 0
    for t in np.linspace(frames // 4, frames - 2, probes).astype(int):
        changed = imu.clone()
        changed[0, t] += 0.5
        diff = (_first_output(module(changed)) - base).abs().amax(dim=(0, 2))
        moved = torch.nonzero(diff > 1e-6 * (1.0 + base.abs().amax())).flatten()
        if len(moved):
            worst = max(worst, int(t) - int(moved[0]))
    return worst


def _first_output(out) -> torch.Tensor:
    return torch.cat([o for o in out], dim=-1) if isinstance(out, (tuple, list)) else out


def check_causal(module: nn.Module) -> None:
    ahead = lookahead_frames(module)
    if ahead > 0:
        name = type(getattr(module, "net", module)).__name__
        raise NotStreamable(f"{name}: output frame t changes when frame t + {ahead} changes: the module "
                            f"looks {ahead} frames ahead, and a streaming step cannot see the future (pad only on the left)")


# ---------------------------------------------------------------------------------------------- the graph


def _array(value) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().double().numpy()
    return np.asarray(value, np.float64)


def _f32(value) -> np.ndarray:
    return np.asarray(value, np.float32)


class _Builder(_GraphBuilder):
    """The step graph being written, with the state tensors it declares and the edits the rules make afterwards
    (BatchNorm folded into a Conv's initializers, an output named)."""

    def __init__(self, frames: int | None):
        super().__init__(frames)
        self.states: list[StateTensor] = []

    def state(self, name: str, shape) -> tuple[str, str]:
        if any(s.name == name for s in self.states):
            raise ModelError(f"two state tensors named {name!r}")
        self.states.append(StateTensor(name, tuple(shape)))
        return super().state(name, list(shape))

    def initializer(self, name: str) -> onnx.TensorProto | None:
        return next((i for i in self.initializers if i.name == name), None)

    def replace_initializer(self, name: str, value: np.ndarray) -> None:
        for index, tensor in enumerate(self.initializers):
            if tensor.name == name:
                self.initializers[index] = numpy_helper.from_array(_f32(value), name)

    def model(self, graph_name: str) -> onnx.ModelProto:
        self._fuse_transposes()
        fuse(self)
        return super().model(graph_name)

    def _fuse_transposes(self) -> None:
        """Transpose of a Transpose read by nothing else is one Transpose (the layout changes around a Conv stack and
        an RNN meet there); a Transpose that leaves the order as it is goes."""
        readers: dict[str, int] = {}
        for node in self.nodes:
            for name in node.input:
                readers[name] = readers.get(name, 0) + 1
        graph_outputs = {o.name for o in self.outputs + self.state_outputs}
        producer = {o: node for node in self.nodes for o in node.output}
        for node in list(self.nodes):
            inner = producer.get(node.input[0]) if node.op_type == "Transpose" else None
            if inner is None or inner.op_type != "Transpose" or readers[inner.output[0]] != 1 or inner.output[0] in graph_outputs:
                continue
            first = list(helper.get_attribute_value(inner.attribute[0]))
            second = list(helper.get_attribute_value(node.attribute[0]))
            node.input[0] = inner.input[0]
            del node.attribute[:]
            node.attribute.append(helper.make_attribute("perm", [first[p] for p in second]))
            self.nodes.remove(inner)
        for node in list(self.nodes):
            if node.op_type == "Transpose" and list(helper.get_attribute_value(node.attribute[0])) == list(range(3)) \
                    and node.output[0] not in graph_outputs:
                self.rename(node.output[0], node.input[0])
                self.nodes.remove(node)

    def rename(self, old: str, new: str) -> None:
        for node in self.nodes:
            node.input[:] = [new if i == old else i for i in node.input]
            node.output[:] = [new if o == old else o for o in node.output]


# ---------------------------------------------------------------------------------------------- the rules


_ACTIVATION_MODULES = {nn.ReLU: "relu", nn.GELU: "gelu", nn.SiLU: "silu", nn.Tanh: "tanh", nn.Sigmoid: "sigmoid",
                       nn.LeakyReLU: "leaky_relu", nn.ELU: "elu", nn.Softplus: "softplus"}
_ACTIVATION_FUNCTIONS = {F.relu: "relu", torch.relu: "relu", F.gelu: "gelu", F.silu: "silu", torch.tanh: "tanh",
                         F.tanh: "tanh", torch.sigmoid: "sigmoid", F.sigmoid: "sigmoid", F.leaky_relu: "leaky_relu",
                         F.elu: "elu", F.softplus: "softplus"}
_ACTIVATION_METHODS = {"relu": "relu", "tanh": "tanh", "sigmoid": "sigmoid"}
_PASS_MODULES = (nn.Identity, nn.Dropout)
_PASS_METHODS = {"contiguous", "clone", "float", "detach"}
_BINARY = {operator.add: "add", torch.add: "add", operator.sub: "sub", torch.sub: "sub", operator.mul: "mul",
           torch.mul: "mul", operator.truediv: "div", torch.div: "div", operator.matmul: "matmul", torch.matmul: "matmul"}
_BINARY_METHODS = {"add": "add", "sub": "sub", "mul": "mul", "div": "div", "matmul": "matmul"}
_OVER_FRAMES = {
    nn.GroupNorm: "normalises with statistics over the frame axis (the whole sequence), which a step does not have",
    nn.InstanceNorm1d: "normalises with statistics over the frame axis (the whole sequence), which a step does not have",
    nn.MaxPool1d: "pools over frames", nn.AvgPool1d: "pools over frames", nn.AdaptiveAvgPool1d: "pools over frames",
    nn.AdaptiveMaxPool1d: "pools over frames", nn.LPPool1d: "pools over frames",
    nn.MultiheadAttention: "attends over frames; a streaming step needs a causal mask and a key/value cache, which "
                           "the converter does not build",
    nn.TransformerEncoderLayer: "attends over frames; not streamable without a causal mask and a key/value cache",
    nn.TransformerEncoder: "attends over frames; not streamable without a causal mask and a key/value cache",
    nn.Upsample: "changes the frame rate",
}


class _Converter:
    """One walk over the traced graph, writing one step graph for ``frames`` frames."""

    def __init__(self, traced: TracedModule, frames: int | None, output_names: list[str]):
        self.t = traced
        self.b = _Builder(frames)
        self.output_names = output_names
        self.env: dict[fx.Node, Any] = {}
        self.conv_of: dict[str, tuple[onnx.NodeProto, str, str | None]] = {}  # conv output → (node, weight, bias)
        self.node: fx.Node | None = None
        self.output_history: float = 0

    # -- plumbing
    def refuse(self, why: str) -> NotStreamable:
        return _refuse(self.node, self.t.modules, why)

    def value(self, arg):
        if isinstance(arg, fx.Node):
            return self.env[arg]
        if isinstance(arg, (list, tuple)):
            return type(arg)(self.value(a) for a in arg)
        return arg

    def concrete(self, node: fx.Node):
        return self.t.values[_PROBE_FRAMES[0]][node]

    def run(self) -> onnx.ModelProto:
        for node in self.t.graph.graph.nodes:
            self.node = node
            if node.op == "placeholder":
                self.env[node] = Stream(IMU_INPUT, "BTC", 6)
            elif node.op == "output":
                self.outputs(self.value(node.args[0]))
            elif node not in self.t.from_imu:
                self.env[node] = self.concrete(node)
            elif _is_number_like(self.concrete(node)):
                self.env[node] = self.shape_read(node)
            else:
                self.env[node] = self.convert(node)
                self.check_alignment(node)
        return self.b.model("streaming_step")

    def shape_read(self, node: fx.Node):
        """A number read from a tensor's shape: a constant where it is the same for every T, refused otherwise."""
        a, b = (self.t.values[f][node] for f in _PROBE_FRAMES)
        if a != b:
            raise self.refuse("reads the number of frames (a shape that changes with T); a step's frame count is fixed")
        return a

    def check_alignment(self, node: fx.Node) -> None:
        """The converter's bookkeeping against the module run on real frames: the same frame axis and extra frames."""
        value = self.env[node]
        if not isinstance(value, (Stream, Affine)):
            return
        stream = value if isinstance(value, Stream) else value.first
        axis, extra = frame_axis(self.t, node)
        if axis is None:
            raise self.refuse("its output has no frame axis (it reduces or reshapes over frames)")
        layout = stream.layout
        if axis != layout.index("T") or extra != stream.past + stream.future:
            raise self.refuse(f"the converter's frame bookkeeping (axis {layout.index('T')}, {stream.past + stream.future:+d} "
                              f"frames) disagrees with the module (axis {axis}, {extra:+d} frames)")

    # -- dispatch
    def convert(self, node: fx.Node):
        args, kwargs = self.value(node.args), self.value(node.kwargs)
        if node.op == "call_module":
            return self.module_rule(self.t.modules[str(node.target)], args, kwargs)
        if node.op == "call_function":
            return self.function_rule(node.target, args, kwargs)
        if node.op == "call_method":
            return self.method_rule(str(node.target), args, kwargs)
        raise self.refuse(f"a graph node of kind {node.op} the converter does not know")

    def module_rule(self, module: nn.Module, args, kwargs):
        kind = type(module)
        if isinstance(module, _PASS_MODULES):
            return args[0]
        for base, why in _OVER_FRAMES.items():
            if isinstance(module, base):
                raise self.refuse(why)
        if kind in _ACTIVATION_MODULES:
            return self.activation(_ACTIVATION_MODULES[kind], args[0], _activation_options(module))
        if isinstance(module, nn.Conv1d):
            return self.conv1d(module, args[0])
        if isinstance(module, nn.BatchNorm1d):
            return self.batchnorm(module, args[0])
        if isinstance(module, nn.LayerNorm):
            return self.layernorm(tuple(module.normalized_shape), module.weight, module.bias, module.eps, args[0])
        if isinstance(module, nn.Linear):
            return self.linear(args[0], module.weight, module.bias)
        if isinstance(module, (nn.LSTM, nn.GRU)):
            return self.rnn(module, args[0], args[1] if len(args) > 1 else kwargs.get("hx"))
        if isinstance(module, (nn.ConstantPad1d, nn.ZeroPad1d)):
            return self.pad(args[0], tuple(module.padding), "constant", getattr(module, "value", 0.0))
        raise self.refuse(f"{kind.__name__} is not a layer the streaming converter knows (supported: Conv1d, LSTM, GRU, "
                          "Linear, BatchNorm1d, LayerNorm, ConstantPad1d, activations, Dropout, Identity)")

    def function_rule(self, target, args, kwargs):
        if target in _ACTIVATION_FUNCTIONS:
            return self.activation(_ACTIVATION_FUNCTIONS[target], args[0], _function_options(target, args, kwargs))
        if target in _BINARY:
            return self.binary(_BINARY[target], args[0], args[1])
        if target in (operator.neg, torch.neg):
            return self.binary("mul", args[0], -1.0)
        if target is operator.getitem:
            return self.getitem(args[0], args[1])
        if target in (torch.linalg.norm, torch.norm, torch.linalg.vector_norm):
            return self.l2_norm(args[0], kwargs, args[1:])
        if target is F.pad:
            return self.pad(args[0], tuple(args[1] if len(args) > 1 else kwargs["pad"]), kwargs.get("mode", "constant"),
                            kwargs.get("value", args[3] if len(args) > 3 else None))
        if target is F.linear:
            return self.linear(args[0], args[1], args[2] if len(args) > 2 else kwargs.get("bias"))
        if target is F.layer_norm:
            return self.layernorm(tuple(args[1]), kwargs.get("weight"), kwargs.get("bias"), kwargs.get("eps", 1e-5), args[0])
        if target is F.dropout:  # the module is traced in eval mode: dropout is the identity
            return args[0]
        if target in (torch.cat, torch.concat):
            return self.cat(list(args[0]), kwargs.get("dim", args[1] if len(args) > 1 else 0))
        if target in (torch.transpose,):
            return self.transpose(args[0], args[1], args[2])
        if target in (torch.permute,):
            return self.permute(args[0], args[1])
        if target in (torch.split, torch.chunk):
            return self.split(target.__name__, args[0], args[1], kwargs.get("dim", args[2] if len(args) > 2 else 0))
        if target is getattr:
            raise self.refuse(f"reads .{args[1]} of a tensor that depends on the frames")
        name = getattr(target, "__name__", str(target))
        raise self.refuse(f"{name} is not an operation the streaming converter knows")

    def method_rule(self, method: str, args, kwargs):
        x = args[0]
        if method in _PASS_METHODS:
            return x
        if method in _ACTIVATION_METHODS:
            return self.activation(_ACTIVATION_METHODS[method], x, {})
        if method in _BINARY_METHODS:
            return self.binary(_BINARY_METHODS[method], x, args[1])
        if method == "neg":
            return self.binary("mul", x, -1.0)
        if method == "norm":
            return self.l2_norm(x, kwargs, args[1:])
        if method == "transpose":
            return self.transpose(x, args[1], args[2])
        if method == "permute":
            dims = args[1] if len(args) == 2 and isinstance(args[1], (list, tuple)) else args[1:]
            return self.permute(x, dims)
        if method in ("split", "chunk"):
            return self.split(method, x, args[1], kwargs.get("dim", args[2] if len(args) > 2 else 0))
        if method == "to" and all(a in (torch.float32,) for a in [*args[1:], *kwargs.values()]):
            return x
        raise self.refuse(f"the tensor method .{method}() is not an operation the streaming converter knows")

    # -- streams
    def materialize(self, value) -> Stream:
        """The value as a tensor of the graph (an Affine is built: one MatMul of its sources side by side)."""
        if isinstance(value, Stream):
            return value
        if isinstance(value, RnnResult):
            raise self.refuse("uses an LSTM/GRU's return value as a tensor; take its output sequence (index 0)")
        if not isinstance(value, Affine):
            raise self.refuse(f"expected a tensor with a frame axis, got {type(value).__name__}")
        b, first = self.b, value.first
        history = max(s.history for s, _ in value.terms)
        if len(value.terms) == 1 and _is_selection_free(value.terms[0][1]):
            x, weights = value.terms[0]
            out = x.name
            diagonal = np.diag(weights)
            if not np.allclose(diagonal, 1.0):
                out = b.one("Mul", [out, b.constant("scale", diagonal)])
        else:
            # pass-through terms (a 0/1 selection, e.g. the gyro itself) last: the MatMul sums the small network
            # terms first and adds the large rates once, as PyTorch's own ``gyro + correction`` rounds
            value = Affine(sorted(value.terms, key=lambda t: _is_selection(t[1])), value.bias)
            sources = [s.name for s, _ in value.terms]
            joined = sources[0] if len(sources) == 1 else b.one("Concat", sources, axis=2)
            out = b.one("MatMul", [joined, b.constant("weights", np.concatenate([w for _, w in value.terms]))])
        if np.any(value.bias != 0):
            out = b.one("Add", [out, b.constant("bias", value.bias)])
        if out == first.name:  # the identity map of one source: the source itself
            return first
        return Stream(out, first.layout, value.channels, first.past, first.future, history)

    def affine(self, value) -> Affine:
        if isinstance(value, Affine):
            return value
        stream = self.materialize(value)
        if stream.layout != "BTC":
            raise self.refuse(f"a linear map over channels of a tensor laid out {stream.layout} (channels last expected)")
        return _affine_of(stream)

    def emit_unary(self, op: str, x: Stream, channels: int | None = None, **attributes) -> Stream:
        return Stream(self.b.one(op, [x.name], **attributes), x.layout, channels or x.channels, x.past, x.future, x.history)

    def same_shape(self, x: Stream, name: str) -> Stream:
        return Stream(name, x.layout, x.channels, x.past, x.future, x.history)

    def activation(self, kind: str, x, options: dict) -> Stream:
        x = self.materialize(x)
        b = self.b
        if kind == "relu":
            return self.emit_unary("Relu", x)
        if kind == "tanh":
            return self.emit_unary("Tanh", x)
        if kind == "sigmoid":
            return self.emit_unary("Sigmoid", x)
        if kind == "leaky_relu":
            return self.emit_unary("LeakyRelu", x, alpha=float(options.get("negative_slope", 0.01)))
        if kind == "elu":
            return self.emit_unary("Elu", x, alpha=float(options.get("alpha", 1.0)))
        if kind == "silu":
            return self.same_shape(x, b.one("Mul", [x.name, b.one("Sigmoid", [x.name])]))
        if kind == "softplus":
            beta = float(options.get("beta", 1.0))
            if beta == 1.0:  # PyTorch's threshold (linear above 20) differs from log(1 + eˣ) by < 3e-9
                return self.emit_unary("Softplus", x)
            scaled = b.one("Softplus", [b.one("Mul", [x.name, b.constant("beta", beta)])])
            return self.same_shape(x, b.one("Div", [scaled, b.constant("beta", beta)]))
        if kind == "gelu":
            if options.get("approximate", "none") == "tanh":
                cube = b.one("Mul", [b.one("Mul", [x.name, x.name]), x.name])
                inner = b.one("Mul", [b.one("Add", [x.name, b.one("Mul", [cube, b.constant("c", 0.044715)])]),
                                      b.constant("k", math.sqrt(2.0 / math.pi))])
                one_plus = b.one("Add", [b.one("Tanh", [inner]), b.constant("one", 1.0)])
                return self.same_shape(x, b.one("Mul", [b.one("Mul", [x.name, one_plus]), b.constant("half", 0.5)]))
            return self.same_shape(x, b.gelu(x.name))  # exact (erf), the pattern onnxruntime fuses into one Gelu
        raise self.refuse(f"activation {kind}")

    def binary(self, op: str, x, y):
        x_frames, y_frames = _has_frames(x), _has_frames(y)
        if not x_frames:  # a constant first
            if op in ("add", "mul"):
                return self.binary(op, y, x)
            if op == "sub":
                return self.binary("add", self.binary("mul", y, -1.0), x)
            if op == "matmul":
                raise self.refuse("multiplies a constant matrix by a tensor with a frame axis from the left")
            y_stream = self.materialize(y)
            return self.same_shape(y_stream, self.b.one("Div", [self.b.constant("numerator", _array(x)), y_stream.name]))
        if not y_frames:
            return self.with_constant(op, x, _array(y))
        if op == "matmul":
            raise self.refuse("multiplies two tensors with a frame axis (a product over frames or channels of both)")
        xs, ys = (v.first if isinstance(v, Affine) else self.materialize(v) for v in (x, y))
        if not _aligned(xs, ys):
            raise self.refuse(f"combines tensors of different frame alignment ({xs.layout} past {xs.past} future {xs.future} "
                              f"with {ys.layout} past {ys.past} future {ys.future})")
        if op in ("add", "sub") and xs.layout == "BTC" and _channels(x) == _channels(y):
            right = self.affine(y) if op == "add" else self.affine(y).scaled(-np.ones(_channels(y)))
            left = self.affine(x)
            return _merge_terms(Affine(left.terms + right.terms, left.bias + right.bias))
        xs, ys = self.materialize(x), self.materialize(y)
        onnx_op = {"add": "Add", "sub": "Sub", "mul": "Mul", "div": "Div"}[op]
        channels = max(xs.channels, ys.channels)
        return Stream(self.b.one(onnx_op, [xs.name, ys.name]), xs.layout, channels, xs.past, xs.future, max(xs.history, ys.history))

    def with_constant(self, op: str, x, constant: np.ndarray):
        channels = _channels(x)
        per_channel = _per_channel(constant, channels, self.layout_of(x))
        if op == "matmul":
            if constant.ndim != 2 or constant.shape[0] != channels or self.layout_of(x) != "BTC":
                raise self.refuse(f"a matrix product of a {self.layout_of(x)} tensor with a {list(constant.shape)} constant")
            return self.affine(x).mapped(constant)
        if per_channel is not None and self.layout_of(x) == "BTC":
            affine = self.affine(x)
            if op == "add":
                return affine.shifted(per_channel)
            if op == "sub":
                return affine.shifted(-per_channel)
            if op == "mul":
                return affine.scaled(per_channel)
            return affine.scaled(1.0 / per_channel)
        stream = self.materialize(x)
        onnx_op = {"add": "Add", "sub": "Sub", "mul": "Mul", "div": "Div"}[op]
        if constant.ndim > 3 or not _broadcasts_without_frames(constant, stream):
            raise self.refuse(f"combines a tensor with a constant of shape {list(constant.shape)} along the frame axis")
        return self.same_shape(stream, self.b.one(onnx_op, [stream.name, self.b.constant("constant", constant)]))

    def layout_of(self, value) -> str:
        return value.first.layout if isinstance(value, Affine) else self.materialize(value).layout

    def l2_norm(self, x, kwargs: dict, positional: tuple) -> Stream:
        """The Euclidean norm over channels, kept as an axis of one (a quaternion's length, to normalise it)."""
        order = kwargs.get("ord", kwargs.get("p", positional[0] if positional and not isinstance(positional[0], int) else 2))
        dim = kwargs.get("dim", positional[1] if len(positional) > 1 else None)
        stream = self.materialize(x)
        if order not in (2, None) or dim is None or stream.layout[dim % 3] != "C" or not kwargs.get("keepdim", False):
            raise self.refuse(f"a norm of order {order!r} over dim {dim!r} (keepdim {kwargs.get('keepdim', False)}): only "
                              "the 2-norm over the channel axis with keepdim=True is streamable")
        out = self.b.one("ReduceL2", [stream.name], axes=[stream.channel_axis], keepdims=1)  # opset 17: axes an attribute
        return Stream(out, stream.layout, 1, stream.past, stream.future, stream.history)

    def linear(self, x, weight, bias) -> Affine | Stream:
        w = _array(weight).T
        b = _array(bias) if bias is not None else np.zeros(w.shape[1])
        if self.layout_of(x) == "BTC":
            return self.affine(x).mapped(w).shifted(b)
        stream = self.materialize(x)
        if stream.layout[-1] != "C":
            raise self.refuse(f"applies a Linear layer over the last axis of a {stream.layout} tensor, which is the frame "
                              "axis (it would mix frames, including future ones)")
        out = self.b.one("Add", [self.b.one("MatMul", [stream.name, self.b.constant("linear_w", w)]), self.b.constant("linear_b", b)])
        return Stream(out, stream.layout, w.shape[1], stream.past, stream.future, stream.history)

    def getitem(self, x, index):
        if isinstance(x, RnnResult):
            if index == 0:
                return x.output
            if self.node.users:
                raise self.refuse("reads the final state of an LSTM/GRU run over the whole sequence (a step only "
                                  "carries it); use the output sequence")
            return None
        if isinstance(x, (tuple, list)):
            return x[index]
        rank = 3
        index = index if isinstance(index, tuple) else (index,)
        if any(i is None for i in index) or any(isinstance(i, (int, torch.Tensor)) for i in index):
            raise self.refuse(f"indexes a tensor with a frame axis by {index!r} (only slices are streamable)")
        if Ellipsis in index:
            at = index.index(Ellipsis)
            index = index[:at] + (slice(None),) * (rank - len(index) + 1) + index[at + 1:]
        index = index + (slice(None),) * (rank - len(index))
        layout = self.layout_of(x)
        for axis, part in enumerate(index):
            if part == slice(None):
                continue
            role = layout[axis]
            if role == "B":
                raise self.refuse("slices the batch axis")
            if role == "T":
                x = self.slice_frames(self.materialize(x), part)
            else:
                x = self.slice_channels(x, part)
        return x

    def slice_channels(self, x, part: slice):
        channels = _channels(x)
        keep = list(range(channels))[part]
        if not keep:
            raise self.refuse("slices every channel away")
        if self.layout_of(x) == "BTC":
            selection = np.zeros((channels, len(keep)))
            selection[keep, np.arange(len(keep))] = 1.0
            return self.affine(x).mapped(selection)
        stream = self.materialize(x)
        step = part.step or 1
        if step != 1:
            raise self.refuse("slices channels with a step")
        start = keep[0]
        out = self.b.one("Slice", [stream.name, self.b.constant("start", [start], np.int64),
                                   self.b.constant("end", [start + len(keep)], np.int64),
                                   self.b.constant("axes", [stream.channel_axis], np.int64)])
        return Stream(out, stream.layout, len(keep), stream.past, stream.future, stream.history)

    def slice_frames(self, x: Stream, part: slice) -> Stream:
        """Frames cut from the start come off the history; frames cut from the end off the future."""
        if part.step not in (None, 1):
            raise self.refuse("takes every n-th frame (a stride over frames changes the frame rate)")
        start, stop = part.start or 0, part.stop
        if start < 0 or (stop is not None and stop > 0):
            raise self.refuse(f"slices frames [{part.start}:{part.stop}], which depends on the number of frames")
        drop_end = -stop if stop is not None else 0
        if drop_end > x.future:
            raise self.refuse(f"drops the last {drop_end} frames, {drop_end - x.future} of them current frames (only "
                              f"{x.future} frames of right padding are there to drop)")
        if start > x.past:
            raise self.refuse(f"drops the first {start} frames, more than the {x.past} frames of history it has")
        name = x.name
        if start:
            name = self.b.one("Slice", [name, self.b.constant("start", [start], np.int64),
                                        self.b.constant("end", [_TO_THE_END], np.int64),
                                        self.b.constant("axes", [x.time_axis], np.int64)])
        return Stream(name, x.layout, x.channels, x.past - start, x.future - drop_end, x.history)

    def split(self, how: str, x, size, dim: int):
        layout = self.layout_of(x)
        dim = dim % 3
        if layout[dim] != "C":
            raise self.refuse(f"{how}s along the {'frame' if layout[dim] == 'T' else 'batch'} axis")
        channels = _channels(x)
        if how == "chunk":
            size = math.ceil(channels / size)
        sizes = [size] * (channels // size) + ([channels % size] if channels % size else []) if isinstance(size, int) else list(size)
        parts, start = [], 0
        for s in sizes:
            parts.append(self.slice_channels(x, slice(start, start + s)))
            start += s
        return tuple(parts)

    def cat(self, values: list, dim: int):
        if not all(_has_frames(v) for v in values):
            raise self.refuse("concatenates a constant with a tensor with a frame axis")
        layouts = {self.layout_of(v) for v in values}
        if len(layouts) != 1:
            raise self.refuse(f"concatenates tensors of layouts {sorted(layouts)}")
        layout = layouts.pop()
        if layout[dim % 3] != "C":
            raise self.refuse("joins tensors along the frame axis" if layout[dim % 3] == "T" else "joins along the batch axis")
        firsts = [v.first if isinstance(v, Affine) else self.materialize(v) for v in values]
        if not all(_aligned(firsts[0], f) for f in firsts):
            raise self.refuse("concatenates tensors of different frame alignment")
        if layout == "BTC":
            affines = [self.affine(v) for v in values]
            total = sum(a.channels for a in affines)
            terms, col = [], 0
            for a in affines:
                for s, w in a.terms:
                    block = np.zeros((w.shape[0], total))
                    block[:, col:col + a.channels] = w
                    terms.append((s, block))
                col += a.channels
            return _merge_terms(Affine(terms, np.concatenate([a.bias for a in affines])))
        streams = [self.materialize(v) for v in values]
        out = self.b.one("Concat", [s.name for s in streams], axis=streams[0].channel_axis)
        return Stream(out, layout, sum(s.channels for s in streams), firsts[0].past, firsts[0].future,
                      max(s.history for s in streams))

    def transpose(self, x, a: int, c: int):
        perm = [0, 1, 2]
        perm[a % 3], perm[c % 3] = perm[c % 3], perm[a % 3]
        return self.permute(x, perm)

    def permute(self, x, dims):
        stream = self.materialize(x)
        perm = [d % 3 for d in dims]
        if perm == [0, 1, 2]:
            return stream
        layout = "".join(stream.layout[p] for p in perm)
        return Stream(self.b.one("Transpose", [stream.name], perm=perm), layout, stream.channels, stream.past, stream.future,
                      stream.history)

    # -- layers with frames
    def pad(self, x, pads: tuple, mode: str, value) -> Stream:
        stream = self.materialize(x)
        if mode != "constant" or value not in (None, 0, 0.0):
            raise self.refuse(f"pads with mode {mode!r} value {value!r}; only zeros are streamable (the shift buffer "
                              "starts as zeros)")
        axes = [2 - i for i in range(len(pads) // 2)]  # F.pad's pairs run from the last axis back
        left = right = 0
        for axis, (lo, hi) in zip(axes, zip(pads[0::2], pads[1::2])):
            role = stream.layout[axis]
            if role == "T":
                left, right = lo, hi
            elif lo or hi:
                raise self.refuse(f"pads the {'channel' if role == 'C' else 'batch'} axis")
        if left < 0 or right < 0:
            raise self.refuse("crops frames with a negative pad")
        stream = self.left_buffer(stream, left, "buffer")
        return Stream(stream.name, stream.layout, stream.channels, stream.past, stream.future + right, stream.history)

    def state_name(self, suffix: str) -> str:
        path, _ = _layer_path(self.node)
        stem = (path or self.node.name).replace(".", "_")
        name = f"{stem}_{suffix}"
        taken = {s.name for s in self.b.states}
        index = 1
        while name in taken:
            index += 1
            name = f"{stem}_{suffix}{index}"
        return name

    def left_buffer(self, x: Stream, frames: int, suffix: str) -> Stream:
        """x with ``frames`` more frames of history in front: a shift buffer (zeros at the start, as the offline
        left pad), its next value the frames the next chunk needs."""
        if not frames:
            return x
        b = self.b
        shape = [1, 1, 1]
        shape[x.time_axis] = frames
        shape[x.channel_axis] = x.channels
        buffer_in, buffer_out = b.state(self.state_name(suffix), tuple(shape))
        joined = b.one("Concat", [buffer_in, x.name], axis=x.time_axis)
        # joined holds frames [t0 − past − L, t0 + T); the next chunk needs [t0 + T − past − L, t0 + T − past)
        if b.frames is not None:
            starts, ends = [b.frames], [b.frames + frames]
        else:
            starts, ends = [-(frames + x.past)], [-x.past if x.past else _TO_THE_END]
        b.node("Slice", [joined, b.constant("start", starts, np.int64), b.constant("end", ends, np.int64),
                         b.constant("axes", [x.time_axis], np.int64)], [buffer_out])
        return Stream(joined, x.layout, x.channels, x.past + frames, x.future, x.history)

    def conv1d(self, conv: nn.Conv1d, x) -> Stream:
        stream = self.materialize(x)
        if stream.layout != "BCT":
            raise self.refuse(f"a Conv1d over a {stream.layout} tensor: its frame axis is not the last one")
        if conv.stride[0] != 1:
            raise self.refuse(f"stride {conv.stride[0]}: a stride over frames changes the frame rate")
        span = (conv.kernel_size[0] - 1) * conv.dilation[0]
        if conv.padding == "same":
            left, right = span // 2, span - span // 2
        elif conv.padding == "valid":
            left = right = 0
        else:
            left = right = int(conv.padding[0])
        if (left or right) and conv.padding_mode != "zeros":
            raise self.refuse(f"padding_mode {conv.padding_mode!r}; only zero padding is streamable")
        stream = self.left_buffer(stream, left, "buffer")
        past, future = stream.past - span, stream.future + right
        if past < 0:
            if future > 0:
                raise self.refuse(f"looks {future} frames ahead: kernel {conv.kernel_size[0]}, dilation {conv.dilation[0]} "
                                  f"with padding on both sides (pad only the left by {span}, or slice the last {future} "
                                  "output frames off)")
            raise self.refuse(f"reads {span} frames before each output but is given {stream.past} (pad its input on the "
                              f"left by (k−1)·d = {span})")
        weight = self.b.constant("conv_w", _array(conv.weight))
        bias = self.b.constant("conv_b", _array(conv.bias)) if conv.bias is not None else None
        out = self.b.one("Conv", [stream.name, weight] + ([bias] if bias else []), dilations=[conv.dilation[0]],
                         kernel_shape=[conv.kernel_size[0]], group=conv.groups)
        self.conv_of[out] = (self.b.nodes[-1], weight, bias)
        return Stream(out, "BCT", conv.out_channels, past, future, stream.history + span)

    def batchnorm(self, norm: nn.BatchNorm1d, x) -> Stream:
        stream = self.materialize(x)
        if stream.layout != "BCT":
            raise self.refuse(f"BatchNorm1d over a {stream.layout} tensor normalises its axis 1, which is not channels")
        scale = _array(norm.weight if norm.affine else torch.ones(norm.num_features)) / np.sqrt(_array(norm.running_var) + norm.eps)
        shift = (_array(norm.bias) if norm.affine else 0.0) - _array(norm.running_mean) * scale
        producer = self.node.args[0]
        if stream.name in self.conv_of and isinstance(producer, fx.Node) and len(producer.users) == 1:
            conv_node, weight, bias = self.conv_of.pop(stream.name)  # folded: W' = W·s, b' = b·s + shift
            w = numpy_helper.to_array(self.b.initializer(weight)).astype(np.float64)
            self.b.replace_initializer(weight, w * scale[:, None, None])
            old_bias = numpy_helper.to_array(self.b.initializer(bias)).astype(np.float64) if bias else 0.0
            if bias:
                self.b.replace_initializer(bias, old_bias * scale + shift)
            else:
                conv_node.input.append(self.b.constant("conv_b", shift))
            return stream
        out = self.b.one("Add", [self.b.one("Mul", [stream.name, self.b.constant("bn_scale", scale[:, None])]),
                                 self.b.constant("bn_shift", shift[:, None])])
        return self.same_shape(stream, out)

    def layernorm(self, shape: tuple, weight, bias, eps: float, x) -> Stream:
        stream = self.materialize(x)
        if len(shape) != 1 or stream.layout[-1] != "C" or shape[0] != stream.channels:
            raise self.refuse(f"LayerNorm over {list(shape)} of a {stream.layout} tensor: only over the channels, when "
                              "they are the last axis (over frames it would need the whole sequence)")
        w = _array(weight) if weight is not None else np.ones(stream.channels)
        bb = _array(bias) if bias is not None else np.zeros(stream.channels)
        out = self.b.one("LayerNormalization", [stream.name, self.b.constant("ln_w", w), self.b.constant("ln_b", bb)],
                         axis=-1, epsilon=float(eps))
        return self.same_shape(stream, out)

    def rnn(self, rnn: nn.LSTM | nn.GRU, x, initial) -> RnnResult:
        kind = type(rnn).__name__
        if initial is not None:
            raise self.refuse(f"the {kind} is given an initial state; the step carries its own (zeros at the start)")
        if rnn.bidirectional:
            raise self.refuse(f"a bidirectional {kind} reads the sequence backwards, from the future")
        if getattr(rnn, "proj_size", 0):
            raise self.refuse("an LSTM with proj_size is not supported")
        layout = "BTC" if rnn.batch_first else "TBC"
        source = x.first if isinstance(x, Affine) else self.materialize(x)
        if source.layout != layout:
            raise self.refuse(f"a {kind} with batch_first={rnn.batch_first} over a {source.layout} tensor")
        if source.past or source.future:
            raise self.refuse(f"the {kind} runs over {source.past} frames of history and {source.future} of right padding")
        scale = shift = None
        if isinstance(x, Affine) and len(x.terms) == 1:  # folded into the first layer's input weights
            scale, shift = x.terms[0][1], x.bias
        else:
            source = self.materialize(x)
        b = self.b
        sequence = source.name if (self.b.single or layout == "TBC") else b.one("Transpose", [source.name], perm=[1, 0, 2])
        hidden = rnn.hidden_size
        for layer in range(rnn.num_layers):
            w_input = _array(getattr(rnn, f"weight_ih_l{layer}"))
            b_input = _array(getattr(rnn, f"bias_ih_l{layer}")) if rnn.bias else np.zeros(w_input.shape[0])
            b_hidden = _array(getattr(rnn, f"bias_hh_l{layer}")) if rnn.bias else np.zeros(w_input.shape[0])
            if layer == 0 and scale is not None:  # W(xA + c) = (W Aᵀ... ) x + W c
                b_input = b_input + w_input @ shift
                w_input = w_input @ scale.T
            bias = np.concatenate([rnn_gate_order(b_input, kind), rnn_gate_order(b_hidden, kind)])
            inputs = [sequence, b.constant("W", rnn_gate_order(w_input, kind)[None]),
                      b.constant("R", rnn_gate_order(_array(getattr(rnn, f"weight_hh_l{layer}")), kind)[None]),
                      b.constant("B", bias[None]), ""]
            stem = self.state_name(f"l{layer}")
            h_in, h_out = b.state(f"{stem}_h", (1, 1, hidden))
            y = "" if b.single else b.name("rnn_y")
            if kind == "LSTM":
                c_in, c_out = b.state(f"{stem}_c", (1, 1, hidden))
                b.node("LSTM", [*inputs, h_in, c_in], [y, h_out, c_out], hidden_size=hidden)
            else:
                b.node("GRU", [*inputs, h_in], [y, h_out], hidden_size=hidden, linear_before_reset=1)
            sequence = h_out if b.single else b.one("Squeeze", [y, b.constant("axes", [1], np.int64)])
        out = sequence if (b.single or layout == "TBC") else b.one("Transpose", [sequence], perm=[1, 0, 2])
        return RnnResult(Stream(out, layout, hidden, 0, 0, _UNBOUNDED), str(self.node.target))

    # -- outputs
    def outputs(self, result) -> None:
        values = list(result) if isinstance(result, (tuple, list)) else [result]
        if len(values) != len(self.output_names):
            raise ModelError(f"the module returns {len(values)} outputs, {len(self.output_names)} names given")
        used: set[str] = set()
        for value, name in zip(values, self.output_names):
            if not _has_frames(value):
                raise self.refuse(f"output {name} does not depend on the IMU")
            stream = self.materialize(value)
            if stream.layout != "BTC" or stream.past or stream.future:
                raise self.refuse(f"output {name} is laid out {stream.layout} with {stream.past} frames of history and "
                                  f"{stream.future} of padding; the contract is [B, T, width] for the current frames")
            produced = any(stream.name in n.output for n in self.b.nodes)
            if stream.name in used or not produced or stream.name in {s.name for s in self.b.state_outputs}:
                self.b.node("Identity", [stream.name], [name])
            else:
                self.b.rename(stream.name, name)
            used.add(name)
            self.output_history = max(self.output_history, stream.history)
            self.b.output(name, stream.channels)


def _merge_terms(affine: Affine) -> Affine:
    """One term per source (a source read twice, e.g. both halves of a split, is one block of the MatMul)."""
    merged: dict[str, tuple[Stream, np.ndarray]] = {}
    for source, w in affine.terms:
        if source.name in merged:
            merged[source.name] = (source, merged[source.name][1] + w)
        else:
            merged[source.name] = (source, w)
    return Affine(list(merged.values()), affine.bias)


def _is_number_like(value) -> bool:
    if isinstance(value, (tuple, list, torch.Size)):
        return all(_is_number_like(v) for v in value)
    return isinstance(value, (int, float, bool))


def _is_selection(weights: np.ndarray) -> bool:
    return bool(np.all((weights == 0) | (weights == 1)))


def _is_selection_free(weights: np.ndarray) -> bool:
    """A square diagonal map: built as a Mul (or nothing), not a MatMul."""
    return weights.shape[0] == weights.shape[1] and np.count_nonzero(weights - np.diag(np.diag(weights))) == 0


def _has_frames(value) -> bool:
    return isinstance(value, (Stream, Affine, RnnResult))


def _channels(value) -> int:
    return value.channels if isinstance(value, (Stream, Affine)) else 0


def _per_channel(constant: np.ndarray, channels: int, layout: str) -> np.ndarray | None:
    """The constant as one value per channel of a channel-last tensor, where it broadcasts that way."""
    if constant.size == 1:
        return np.full(channels, float(constant.reshape(-1)[0]))
    if layout == "BTC" and constant.ndim >= 1 and constant.shape[-1] == channels and constant.size == channels:
        return constant.reshape(channels).astype(np.float64)
    return None


def _broadcasts_without_frames(constant: np.ndarray, stream: Stream) -> bool:
    shape = (1,) * (3 - constant.ndim) + tuple(constant.shape)
    return shape[stream.time_axis] == 1 and shape[0] == 1


def _activation_options(module: nn.Module) -> dict:
    return {k: getattr(module, k) for k in ("approximate", "negative_slope", "alpha", "beta", "threshold") if hasattr(module, k)}


def _function_options(target, args, kwargs) -> dict:
    positional = {F.leaky_relu: "negative_slope", F.elu: "alpha", F.softplus: "beta", F.gelu: "approximate"}
    options = dict(kwargs)
    if target in positional and len(args) > 1:
        options[positional[target]] = args[1]
    return options


# ---------------------------------------------------------------------------------------------- the result


@dataclass
class StreamingModule:
    """A module converted: its step graphs for any T, the state they carry, and what was measured of it."""

    module: nn.Module
    traced: TracedModule
    outputs: dict[str, int]
    state: dict[str, np.ndarray] = field(default_factory=dict)
    receptive_field_frames: int | None = None  # None: unbounded (a recurrent layer)

    def build(self, frames: int | None) -> onnx.ModelProto:
        return _Converter(self.traced, frames, list(self.outputs)).run()


def convert(module: nn.Module, output_names: list[str]) -> StreamingModule:
    """Trace ``module``, check it is causal and that every node has a streaming rule (``NotStreamable`` naming the
    first that has none), and return its step graph builder. Nothing is written."""
    traced = trace(module)
    if len(traced.output_widths) != len(output_names):
        raise NotStreamable(f"{type(module).__name__} returns {len(traced.output_widths)} outputs; expected "
                            f"{len(output_names)} ({', '.join(output_names)})")
    probe = _Converter(traced, 1, list(output_names))
    probe.run()  # every node has a rule: a refusal names its layer
    check_causal(module)  # and, measured, nothing looks ahead that the rules did not see
    states = {s.name: np.zeros(s.shape, np.float32) for s in probe.b.states}
    receptive = None if math.isinf(probe.output_history) else int(probe.output_history) + 1
    return StreamingModule(module, traced, dict(zip(output_names, traced.output_widths)), states, receptive)

