"""``imuedge export``: checkpoint → model directory (streaming ONNX steps, full-sequence model, manifest.json).

``model.onnx`` is the T = 1 step, ``model.T{n}.onnx`` the chunked steps, ``model.sequence.onnx``
the whole-recording graph (dynamic frame axis, state starting at its initial value) for offline
evaluation. Every file passes ``onnx.checker``. Gyro denoisers and DPI-LSTM (the checkpoint's form,
stateful or window) are supported.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import onnx
import onnxruntime
import torch

from imuedge.errors import ModelError
from imuedge.export.dpi_onnx import dpi_graph
from imuedge.export.manifest import write_manifest
from imuedge.export.streaming_onnx import IMU_INPUT, ONNX_OPSET, Graph, gyro_graph, trace_to_onnx
from imuedge.train.checkpoint import load_model

GYRO_KINDS = ("ugdn", "gyros_net")
DEFAULT_CHUNKS = (1, 10)
SEQUENCE_FILE = "model.sequence.onnx"
_SEQUENCE_TRACE_FRAMES = 64


def step_file_name(chunk: int) -> str:
    return "model.onnx" if chunk == 1 else f"model.T{chunk}.onnx"


def _graph(model, checkpoint: dict, role: str) -> Graph:
    if checkpoint["kind"] in GYRO_KINDS:
        return gyro_graph(model, role)
    if checkpoint["kind"] == "dpi_lstm":
        return dpi_graph(model, checkpoint["form"], role)
    raise ModelError(f"exporting {checkpoint['kind']!r} is not supported")


def _write_checked(graph: Graph, path: Path, frames: int, dynamic: bool = False) -> None:
    trace_to_onnx(graph, path, frames, dynamic)
    onnx.checker.check_model(str(path), full_check=True)


def _receptive_field_frames(model, checkpoint: dict) -> int | None:
    """Frames an output depends on; None where it is unbounded (an LSTM carrying state)."""
    if checkpoint["kind"] == "dpi_lstm":
        return model.window_frames if checkpoint["form"] == "window" else None
    return checkpoint["inputs"]["receptive_field_frames"]


def _source(model_path: Path, out: Path, checkpoint: dict) -> dict:
    return {"path": str(model_path), "path_from_this_directory": os.path.relpath(model_path.resolve(), out.resolve()),
            "git_commit": checkpoint["git_commit"], "command": checkpoint["command"],
            "metrics": checkpoint["metrics"]["test"], "parameters": checkpoint.get("parameters"),
            "split": {k: list(v) for k, v in checkpoint["split"].items()}}


def export_model_dir(model_path: str | Path, out_dir: str | Path, chunks: tuple[int, ...] = DEFAULT_CHUNKS) -> dict[str, Any]:
    model, checkpoint = load_model(model_path)
    if 1 not in chunks:
        raise ModelError("chunk sizes must include 1 (model.onnx, the step the runtime loads by default)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    step = _graph(model, checkpoint, "step")
    files = {}
    for chunk in chunks:
        _write_checked(step, out / step_file_name(chunk), chunk)
        files[step_file_name(chunk)] = {"role": "streaming_step", "chunk_frames": chunk}
    _write_checked(_graph(model, checkpoint, "sequence"), out / SEQUENCE_FILE, _SEQUENCE_TRACE_FRAMES, dynamic=True)
    files[SEQUENCE_FILE] = {"role": "sequence", "note": "whole recording in one call, no state inputs (initial state)"}
    body = {
        "model_kind": checkpoint["kind"],
        "form": checkpoint.get("form", "streaming"),
        "sample_rate_hz": checkpoint["inputs"]["rate_hz"],
        "inputs": {IMU_INPUT: {"shape": [1, "T", 6], "dtype": "float32", "units": "gyr rad/s (3), acc m/s^2 (3), body frame"}},
        "outputs": {n: {"shape": [1, "T", w], "dtype": "float32"} for n, w in step.outputs.items()},
        "state": [{"name": n, "shape": list(s.shape), "dtype": "float32", "initial_value": 0.0} for n, s in step.state.items()],
        "state_io": "each state tensor X is fed as X_in and returned as X_out",
        "warmup_frames": step.warmup_frames,
        **({"increment_window_frames": model.window_frames} if checkpoint["kind"] == "dpi_lstm" else {}),
        "chunk_sizes": sorted(chunks),
        "receptive_field_frames": _receptive_field_frames(model, checkpoint),
        "input_conventions": {"rest_calibration": checkpoint["inputs"]["rest_calibration"],
                              "rest_window_s": checkpoint["inputs"].get("rest_window_s", 2.0)},
        "source_checkpoint": _source(Path(model_path), out, checkpoint),
        "exported_with": {"torch": torch.__version__, "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__,
                          "opset": ONNX_OPSET, "python": platform.python_version()},
        "files": files,
    }
    write_manifest(out, body)
    return body
