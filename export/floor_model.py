"""The onnxruntime floor for a model directory: a graph with exactly the step's inputs and outputs (names,
shapes, dtypes) that does no arithmetic — each state passes through, each output is a slice of the frame.
A step's latency against this floor says how much is the model and how much is the call."""

from __future__ import annotations

import onnx
from onnx import TensorProto, helper

from imuedge.export.streaming_onnx import ONNX_OPSET


def write_floor_model(manifest: dict, chunk_frames: int, path) -> None:
    imu = helper.make_tensor_value_info("imu", TensorProto.FLOAT, [1, chunk_frames, 6])
    inputs, outputs, nodes, inits = [imu], [], [], []
    for s in manifest["state"]:
        inputs.append(helper.make_tensor_value_info(f"{s['name']}_in", TensorProto.FLOAT, s["shape"]))
        outputs.append(helper.make_tensor_value_info(f"{s['name']}_out", TensorProto.FLOAT, s["shape"]))
        nodes.append(helper.make_node("Identity", [f"{s['name']}_in"], [f"{s['name']}_out"]))
    model_outputs = []
    for name, spec in manifest["outputs"].items():
        width = spec["shape"][-1]
        starts, ends, axes = f"{name}_starts", f"{name}_ends", f"{name}_axes"
        inits += [helper.make_tensor(starts, TensorProto.INT64, [1], [0]), helper.make_tensor(ends, TensorProto.INT64, [1], [width]),
                  helper.make_tensor(axes, TensorProto.INT64, [1], [2])]
        nodes.append(helper.make_node("Slice", ["imu", starts, ends, axes], [name]))
        model_outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, chunk_frames, width]))
    graph = helper.make_graph(nodes, "floor", inputs, model_outputs + outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)])
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
