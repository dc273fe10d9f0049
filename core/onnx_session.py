"""The one onnxruntime session factory: CPU, one intra-op and one inter-op thread (two threads with
spinning gave multi-ms p99 tails on these 2-core machines; docs/architecture.md)."""

from __future__ import annotations

from pathlib import Path


def open_session(onnx_path: str | Path):
    import onnxruntime as ort  # imported here: the recording and rotation maths of core/ do not need it

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
