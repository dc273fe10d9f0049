"""``imuedge export``: checkpoint → model directory (streaming ONNX steps + manifest.json).

Gyro denoisers (UGDN, Gyros-Net) for now; ``model.onnx`` is the T = 1 step, ``model.T{n}.onnx``
the chunked steps. Every file passes ``onnx.checker``. DPI-LSTM, the full-sequence model and
int8 quantization are the rest of issue 5.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import onnx
import onnxruntime
import torch

from imuedge.errors import ModelError
from imuedge.export.manifest import write_manifest
from imuedge.export.streaming_onnx import ONNX_OPSET, export_gyro_step
from imuedge.train.checkpoint import load_model

GYRO_KINDS = ("ugdn", "gyros_net")
DEFAULT_CHUNKS = (1, 10)


def _file_name(chunk: int) -> str:
    return "model.onnx" if chunk == 1 else f"model.T{chunk}.onnx"


def export_model_dir(model_path: str | Path, out_dir: str | Path, chunks: tuple[int, ...] = DEFAULT_CHUNKS) -> dict[str, Any]:
    model, checkpoint = load_model(model_path)
    if checkpoint["kind"] not in GYRO_KINDS:
        raise ModelError(f"{model_path}: exporting {checkpoint['kind']!r} is not implemented yet (gyro models only)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files, io = {}, None
    for chunk in chunks:
        name = _file_name(chunk)
        io = export_gyro_step(model, out / name, chunk)
        onnx.checker.check_model(str(out / name), full_check=True)
        files[name] = {"role": "streaming_step", "chunk_frames": chunk}
    state = [{"name": n, "shape": s, "dtype": "float32", "initial_value": 0.0} for n, s in io["state_shapes"].items()]
    body = {
        "model_kind": checkpoint["kind"],
        "sample_rate_hz": checkpoint["inputs"]["rate_hz"],
        "inputs": {"imu": {"shape": [1, "T", 6], "dtype": "float32", "units": "gyr rad/s (3), acc m/s^2 (3)"}},
        "outputs": {"gyr_corrected_rad_s": {"shape": [1, "T", 3], "dtype": "float32", "units": "rad/s"}},
        "state": state,
        "state_io": "each state tensor X is fed as X_in and returned as X_out",
        "chunk_sizes": list(chunks),
        "receptive_field_frames": checkpoint["inputs"]["receptive_field_frames"],
        "input_conventions": {"rest_calibration": checkpoint["inputs"]["rest_calibration"],
                              "rest_window_s": checkpoint["inputs"].get("rest_window_s", 2.0)},
        "source_checkpoint": {"path": str(model_path), "git_commit": checkpoint["git_commit"],
                              "command": checkpoint["command"], "metrics": checkpoint["metrics"]["test"]},
        "exported_with": {"torch": torch.__version__, "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__,
                          "opset": ONNX_OPSET, "python": platform.python_version()},
        "files": files,
    }
    write_manifest(out, body)
    return body
