"""The one onnxruntime session factory: CPU, one intra-op and one inter-op thread (two threads with
spinning gave multi-ms p99 tails on these 2-core machines; docs/architecture.md), and no CPU memory arena:
for these small per-frame tensors plain allocation was 7 % faster per T = 1 step in two separate runs of
``imuedge bench`` (104 vs 113 µs DPI-LSTM stateful, 107 vs 115 µs UGDN; graph optimisation levels,
memory patterns, denormals-as-zero and spinning bought nothing: README, Benchmarks)."""

from __future__ import annotations

from pathlib import Path

from imuedge.core.errors import ModelError


def open_session(onnx_path: str | Path, configure=None):
    """``configure(options, onnxruntime)``: a change to these settings (the bench measures them so)."""
    import onnxruntime as ort  # imported here: the recording and rotation maths of core/ do not need it

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.enable_cpu_mem_arena = False
    if configure is not None:
        configure(options, ort)
    try:
        return ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 — onnxruntime's load errors have no common base class but Exception
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{onnx_path}: onnxruntime cannot load it ({reason[:300]})") from None
