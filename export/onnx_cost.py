"""What one streaming step costs on paper: parameters and multiply-accumulates per frame, read off the ONNX graph
(Conv, LSTM, Gemm, MatMul — the operators that carry the arithmetic of these models)."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import numpy_helper, shape_inference


def _shape(value_info) -> list[int]:
    return [d.dim_value for d in value_info.type.tensor_type.shape.dim]


def macs_per_call(path) -> int:
    model = shape_inference.infer_shapes(onnx.load(str(path)))
    g = model.graph
    shapes = {v.name: _shape(v) for v in [*g.input, *g.value_info, *g.output]}
    inits = {i.name: numpy_helper.to_array(i).shape for i in g.initializer}
    shapes.update({k: list(v) for k, v in inits.items()})
    total = 0
    for node in g.node:
        if node.op_type == "Conv":
            w, out = shapes[node.input[1]], shapes.get(node.output[0], [])
            total += int(np.prod(out)) * int(np.prod(w[1:]))
        elif node.op_type == "LSTM":
            w, r, x = shapes[node.input[1]], shapes[node.input[2]], shapes.get(node.input[0], [])
            steps, batch = (x[0], x[1]) if len(x) == 3 else (1, 1)
            total += steps * batch * (int(np.prod(w[1:])) + int(np.prod(r[1:])))
        elif node.op_type in ("Gemm", "MatMul"):
            a, b = shapes.get(node.input[0], []), shapes.get(node.input[1], [])
            if a and b:
                total += int(np.prod(a)) * b[-1]
    return total


def parameter_count(path) -> int:
    return int(sum(np.prod(i.dims) for i in onnx.load(str(path)).graph.initializer))
