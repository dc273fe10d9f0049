"""The onnxruntime floor for a model directory: a graph with exactly the step's inputs and outputs (names,
shapes, dtypes) that does no arithmetic — each state passes through, each output is a slice of the frame.
A step's latency against this floor says how much is the model and how much is the call."""

from __future__ import annotations

import onnx
from onnx import TensorProto, helper

from imuedge.core.manifest import IMU_CHANNELS, IMU_INPUT, Manifest
from imuedge.export.compact_step import ONNX_OPSET


def write_floor_model(manifest: Manifest, chunk_frames: int, path) -> None:
    imu = helper.make_tensor_value_info(IMU_INPUT, TensorProto.FLOAT, [1, chunk_frames, IMU_CHANNELS])
    inputs, outputs, nodes, inits = [imu], [], [], []
    for s in manifest.state:
        inputs.append(helper.make_tensor_value_info(s.input_name, TensorProto.FLOAT, list(s.shape)))
        outputs.append(helper.make_tensor_value_info(s.output_name, TensorProto.FLOAT, list(s.shape)))
        nodes.append(helper.make_node("Identity", [s.input_name], [s.output_name]))
    model_outputs = []
    for name, spec in manifest.outputs.items():
        width = spec.width
        starts, ends, axes = f"{name}_starts", f"{name}_ends", f"{name}_axes"
        inits += [helper.make_tensor(starts, TensorProto.INT64, [1], [0]), helper.make_tensor(ends, TensorProto.INT64, [1], [width]),
                  helper.make_tensor(axes, TensorProto.INT64, [1], [2])]
        nodes.append(helper.make_node("Slice", [IMU_INPUT, starts, ends, axes], [name]))
        model_outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, chunk_frames, width]))
    graph = helper.make_graph(nodes, "floor", inputs, model_outputs + outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)])
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
