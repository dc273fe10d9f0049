"""``imuedge quantize``: add ``model.int8.onnx`` to a model directory, with its parity figures.

Per operator, what really runs as int8 (DESIGN.md): static QDQ with uint8 activations and int8
per-channel weights for Conv (the form onnxruntime fuses into QLinearConv on x86), calibrated by
streaming real recordings through the float step with the state carried, so the buffers the
convolutions see are realistic; then dynamic quantization of the LSTM (DynamicQuantizeLSTM).
State tensors stay float: only Conv and LSTM are quantized, so the Concat/Slice that carry the
shift buffers never round-trip through int8.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.export.manifest import MANIFEST_FILE, write_manifest
from imuedge.runtime.model_directory import ModelDirectory, open_model_directory, open_session
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.training_data import model_input

INT8_FILE = "model.int8.onnx"
_CALIBRATION_STRIDE = 10  # keep every 10th streamed frame as a calibration sample


def _model_inputs(directory: ModelDirectory, data: str | Path, max_frames: int) -> list[np.ndarray]:
    conv = directory.manifest["input_conventions"]
    inputs, total = [], 0
    for r in iter_recordings(data):
        x = model_input(r, conv["rest_calibration"], conv["rest_window_s"]).imu.astype(np.float32)
        inputs.append(x[: max_frames - total])
        total += len(inputs[-1])
        if total >= max_frames:
            break
    return inputs


def stream_rates(session, directory: ModelDirectory, imu: np.ndarray, keep_feeds: bool = False):
    """Stream (N, 6) frames one at a time with carried state → ((N, 3) rates, feeds kept for calibration)."""
    state = directory.initial_state()
    names = list(state)
    rates = np.empty((len(imu), 3), np.float32)
    feeds = []
    for k in range(len(imu)):
        feed = {"imu": imu[None, k:k + 1], **state}
        if keep_feeds and k % _CALIBRATION_STRIDE == 0:
            feeds.append(feed)
        out = session.run(None, feed)
        rates[k] = out[0][0, 0]
        state = dict(zip(names, out[1:]))
    return rates, feeds


def quantize_model_dir(model_dir: str | Path, calibration_data: str | Path, test_data: str | Path,
                       calibration_frames: int = 20_000, test_frames: int = 20_000) -> dict[str, Any]:
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_dynamic, quantize_static

    directory = open_model_directory(model_dir)
    float_session = directory.session(1)
    feeds = []
    for x in _model_inputs(directory, calibration_data, calibration_frames):
        feeds += stream_rates(float_session, directory, x, keep_feeds=True)[1]

    class _Reader(CalibrationDataReader):
        def __init__(self):
            self._it = iter(feeds)

        def get_next(self):
            return next(self._it, None)

    out = Path(model_dir)
    static_path = out / "model.int8.static.tmp.onnx"
    quantize_static(str(directory.step_file(1)), str(static_path), _Reader(), quant_format=QuantFormat.QDQ,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, per_channel=True,
                    op_types_to_quantize=["Conv"])
    quantize_dynamic(str(static_path), str(out / INT8_FILE), op_types_to_quantize=["LSTM"], weight_type=QuantType.QInt8)
    static_path.unlink()

    int8_session = open_session(out / INT8_FILE)
    errors = []
    for x in _model_inputs(directory, test_data, test_frames):
        errors.append(stream_rates(int8_session, directory, x)[0] - stream_rates(float_session, directory, x)[0])
    error = np.concatenate(errors)
    parity = {"frames": int(len(error)), "max_abs_rate_error_rad_s": float(np.max(np.abs(error))),
              "rms_rate_error_rad_s": float(np.sqrt(np.mean(error**2))), "calibration_frames": calibration_frames,
              "calibration_data": str(calibration_data), "test_data": str(test_data)}
    manifest = json.loads((out / MANIFEST_FILE).read_text())
    manifest.pop("schema_version")
    manifest["files"][INT8_FILE] = {"role": "streaming_step_int8", "chunk_frames": 1, "parity_vs_float": parity,
                                    "size_ratio_vs_float": (out / INT8_FILE).stat().st_size / directory.step_file(1).stat().st_size}
    for entry in manifest["files"].values():
        entry.pop("sha256", None)
    write_manifest(out, manifest)
    return manifest["files"][INT8_FILE]
