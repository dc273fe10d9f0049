"""Graph-level fusions of a step graph, for the shapes branching models take (DPI-LSTM's position and attitude heads
reading one encoder). Each rule keeps every value the same to the last bit; what changes is the number of nodes a
call runs, which at T = 1 costs about as much as the arithmetic (export/compact_step.py):

- **sibling MatMuls**: MatMuls of one input by constant weights (each with its constant bias Add) become one MatMul
  of the weights side by side, one Add and a Split into the original tensors;
- **one chain for every part**: where every part of a Split goes through the same element-wise chain (GELU's
  Div, Erf, Add, Mul, Mul with the same constants), the chain runs once on the whole tensor and the Split moves
  after it;
- **a MatMul of a part is a MatMul of the whole**: where every part of a Split is read only by MatMuls with
  constant weights, each reads the whole tensor through weights padded with zero rows (x + 0·w is exact), so the
  Split goes and the MatMuls become siblings;
- **a Split of a part** is one Split into every piece.

Applied until nothing changes; nodes and initializers nothing reads are removed.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import onnx
from onnx import helper, numpy_helper

ELEMENTWISE = {"Add", "Sub", "Mul", "Div", "Erf", "Tanh", "Sigmoid", "Relu", "LeakyRelu", "Elu", "Softplus", "Neg"}


class _Graph:
    """The builder's nodes and initializers, with the lookups the rules need."""

    def __init__(self, builder):
        self.b = builder
        self.kept = {o.name for o in builder.outputs + builder.state_outputs}

    def constant(self, name: str) -> np.ndarray | None:
        tensor = self.b.initializer(name)
        return None if tensor is None else numpy_helper.to_array(tensor)

    def readers(self, name: str) -> list[onnx.NodeProto]:
        return [n for n in self.b.nodes if name in n.input]

    def producer(self, name: str) -> onnx.NodeProto | None:
        return next((n for n in self.b.nodes if name in n.output), None)

    def only_reader(self, name: str) -> onnx.NodeProto | None:
        readers = self.readers(name)
        return readers[0] if len(readers) == 1 and name not in self.kept else None

    def replace(self, old: list[onnx.NodeProto], new: list[onnx.NodeProto]) -> None:
        """``new`` in place of the first of ``old`` (they read only what was there before it), the rest of ``old`` gone."""
        at = min(self.b.nodes.index(n) for n in old)
        for n in old:
            self.b.nodes.remove(n)
        self.b.nodes[at:at] = new

    def split(self, source: str, widths: list[int], outputs: list[str]) -> onnx.NodeProto:
        return helper.make_node("Split", [source, self.b.constant("widths", widths, np.int64)], outputs, axis=-1)

    def split_widths(self, node: onnx.NodeProto) -> list[int] | None:
        """The widths of a Split along the last axis (None for any other Split)."""
        axis = next((helper.get_attribute_value(a) for a in node.attribute if a.name == "axis"), 0)
        if node.op_type != "Split" or axis not in (-1, 2) or len(node.input) < 2:
            return None
        widths = self.constant(node.input[1])
        return None if widths is None else [int(w) for w in widths]


def _sibling_matmuls(g: _Graph) -> bool:
    groups: dict[str, list[onnx.NodeProto]] = defaultdict(list)
    for node in g.b.nodes:
        weights = g.constant(node.input[1]) if node.op_type == "MatMul" else None
        if weights is not None and weights.ndim == 2 and g.constant(node.input[0]) is None:
            groups[node.input[0]].append(node)
    for source, matmuls in groups.items():
        if len(matmuls) < 2:
            continue
        weights, biases, outputs, old = [], [], [], []
        for m in matmuls:
            w = g.constant(m.input[1])
            add = g.only_reader(m.output[0])
            bias = None
            if add is not None and add.op_type == "Add":
                other = add.input[1] if add.input[0] == m.output[0] else add.input[0]
                bias = g.constant(other)
                bias = bias if bias is not None and bias.shape == (w.shape[1],) else None
            weights.append(w)
            biases.append(bias if bias is not None else np.zeros(w.shape[1], w.dtype))
            outputs.append(add.output[0] if bias is not None else m.output[0])
            old += [m, add] if bias is not None else [m]
        product = g.b.name("matmul")
        new = [helper.make_node("MatMul", [source, g.b.constant("weights", np.concatenate(weights, axis=1))], [product])]
        if any(np.any(b) for b in biases):
            summed = g.b.name("add")
            new.append(helper.make_node("Add", [product, g.b.constant("bias", np.concatenate(biases))], [summed]))
            product = summed
        new.append(g.split(product, [w.shape[1] for w in weights], outputs))
        g.replace(old, new)
        return True
    return False


def _region(g: _Graph, start: str) -> tuple[list[onnx.NodeProto], list[str]] | None:
    """The element-wise nodes reading ``start`` (and each other, and scalar constants), and the tensors leaving them."""
    inside, tensors, frontier = [], {start}, [start]
    while frontier:
        name = frontier.pop()
        for node in g.readers(name):
            if node in inside or node.op_type not in ELEMENTWISE:
                continue
            if all(i in tensors or (g.constant(i) is not None and g.constant(i).size == 1) for i in node.input):
                inside.append(node)
                tensors.update(node.output)
                frontier += list(node.output)
    inside.sort(key=g.b.nodes.index)
    exits = [t for t in tensors if t in g.kept or any(r not in inside for r in g.readers(t))]
    return (inside, exits) if inside else None


def _signature(g: _Graph, start: str, nodes: list[onnx.NodeProto]) -> tuple:
    produced = {o: i for i, n in enumerate(nodes) for o in n.output}

    def operand(name: str):
        if name == start:
            return ("start",)
        if name in produced:
            return ("node", produced[name])
        return ("constant", float(g.constant(name).reshape(-1)[0]))
    return tuple((n.op_type, tuple(operand(i) for i in n.input), tuple(a.SerializeToString() for a in n.attribute))
                 for n in nodes)


def _one_chain_for_every_part(g: _Graph) -> bool:
    for split in list(g.b.nodes):
        widths = g.split_widths(split)
        if widths is None or any(o in g.kept for o in split.output):
            continue
        regions = [_region(g, o) for o in split.output]
        if any(r is None or len(r[1]) != 1 for r in regions):
            continue
        if any(any(reader not in r[0] for reader in g.readers(o)) for o, r in zip(split.output, regions)):
            continue
        signatures = {_signature(g, o, r[0]) for o, r in zip(split.output, regions)}
        if len(signatures) != 1:
            continue
        nodes, (exit_name,) = regions[0]
        renamed = {split.output[0]: split.input[0]}
        chain = []
        for node in nodes:
            outputs = [g.b.name(node.op_type.lower()) for _ in node.output]
            renamed.update(zip(node.output, outputs))
            copy = helper.make_node(node.op_type, [renamed.get(i, i) for i in node.input], outputs)
            copy.attribute.extend(node.attribute)
            chain.append(copy)
        chain.append(g.split(renamed[exit_name], widths, [r[1][0] for r in regions]))
        g.replace([split, *[n for r in regions for n in r[0]]], chain)
        return True
    return False


def _matmul_of_the_whole(g: _Graph) -> bool:
    for split in list(g.b.nodes):
        widths = g.split_widths(split)
        if widths is None or any(o in g.kept for o in split.output):
            continue
        readers = [(part, r) for part, o in enumerate(split.output) for r in g.readers(o)]
        if not readers or any(r.op_type != "MatMul" or r.input[0] != split.output[part] or g.constant(r.input[1]) is None
                              for part, r in readers):
            continue
        starts = np.concatenate([[0], np.cumsum(widths)])
        for part, matmul in readers:
            w = g.constant(matmul.input[1])
            padded = np.zeros((starts[-1], w.shape[1]), w.dtype)
            padded[starts[part]:starts[part + 1]] = w
            matmul.input[0] = split.input[0]
            matmul.input[1] = g.b.constant("weights", padded)
        g.b.nodes.remove(split)
        return True
    return False


def _split_of_a_part(g: _Graph) -> bool:
    """A part of a Split split again along the same axis: one Split into every piece."""
    for inner in list(g.b.nodes):
        inner_widths = g.split_widths(inner)
        outer = g.producer(inner.input[0]) if inner_widths else None
        outer_widths = g.split_widths(outer) if outer is not None else None
        if outer_widths is None or g.only_reader(inner.input[0]) is not inner:
            continue
        part = list(outer.output).index(inner.input[0])
        widths = outer_widths[:part] + inner_widths + outer_widths[part + 1:]
        outputs = list(outer.output[:part]) + list(inner.output) + list(outer.output[part + 1:])
        g.replace([outer, inner], [g.split(outer.input[0], widths, outputs)])
        return True
    return False


def _remove_unread(g: _Graph) -> None:
    changed = True
    while changed:
        read = {i for n in g.b.nodes for i in n.input} | g.kept
        unread = [n for n in g.b.nodes if not any(o and o in read for o in n.output)]
        changed = bool(unread)
        for n in unread:
            g.b.nodes.remove(n)
    read = {i for n in g.b.nodes for i in n.input}
    g.b.initializers[:] = [t for t in g.b.initializers if t.name in read]


def fuse(builder) -> None:
    """Apply the rules to the builder's graph until none applies."""
    g = _Graph(builder)
    while _sibling_matmuls(g) or _one_chain_for_every_part(g) or _matmul_of_the_whole(g) or _split_of_a_part(g):
        _remove_unread(g)
    _remove_unread(g)
