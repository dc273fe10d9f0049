"""``imuedge quantize``: add an int8 twin of every streaming step to a model directory, with parity figures.

Per operator, what really runs as int8 (measured; docs/architecture.md): static QDQ with uint8 activations and int8
per-channel weights for Conv (the form onnxruntime fuses into QLinearConv on x86 and ARM; MatMul and
Gemm are kept float where measured to hurt, see STATIC_OPS_BY_KIND), calibrated by streaming real recordings through the float step with
the state carried, so the buffers and hidden states the layers see are realistic; then dynamic
quantization of the LSTM (DynamicQuantizeLSTM, int8 weights). State tensors stay float: the
Concat/Slice that carry shift buffers and the LSTM's h/c are not quantized, so no state
round-trips through int8 on every frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx

from imuedge.core.atomic_files import replacing_directory
from imuedge.core.errors import ModelError
from imuedge.core.manifest import FileEntry, FileRole, ModelKind
from imuedge.core.model_directory import ModelDirectory, open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import stream_through
from imuedge.export.golden_vectors import renew_int8_tolerances
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.training_data import model_input

# Measured on the shipped models (15 s runs of `imuedge quantize`, max error vs float over 5,000 frames):
# - gyro models: the MatMul is the calibration Ĉω acting on the raw rate itself; uint8 activations
#   put a 1/256-of-range step on the output (0.06 rad/s max error on the AUV model) → kept float.
#   Conv static: no measurable change (< 1e-7 rad/s).
# - DPI-LSTM: static QDQ on the heads' MatMuls raised the Δv error from 0.014 to 0.77 m/s (the
#   output layer carries the gravity term) → heads kept float; the LSTM holds 92 % of the weights.
# - the calibration alone: one MatMul of the raw rate by Ĉω (≈ I + 0.01): the same uint8-activation step as above
#   on the output, and nine weights to save → nothing quantized; its int8 file is the float graph, said in parity.
STATIC_OPS_BY_KIND = {ModelKind.UGDN: ["Conv"], ModelKind.GYROS_NET: ["Conv"], ModelKind.DPI_LSTM: [],
                      ModelKind.GYRO_CALIBRATION: []}
DYNAMIC_OPS = ["LSTM"]
_CALIBRATION_EVERY_FRAMES = 10  # keep one streamed feed in ten frames as a calibration sample


def int8_file_name(float_name: str) -> str:
    return float_name.replace(".onnx", ".int8.onnx")


def model_inputs(directory: ModelDirectory, data: str | Path, max_frames: int | None, split: str | None = None) -> list[np.ndarray]:
    """Recordings under ``data`` prepared as the model expects (its input conventions), up to ``max_frames`` (None: all).

    With ``split`` ("train"/"test"), only the source checkpoint's recordings of that split are used
    where ``data`` holds any of them (a single file is used as it is)."""
    conv = directory.manifest.input_conventions
    recordings = list(iter_recordings(data))
    names = set(directory.manifest.source_checkpoint.split.get(split, [])) if split else set()
    if names & {r.name for r in recordings}:
        recordings = [r for r in recordings if r.name in names]
    inputs, total = [], 0
    for r in recordings:
        if abs(r.rate_hz - directory.sample_rate_hz) > 0.01 * directory.sample_rate_hz:
            raise ModelError(f"{r.name}: {r.rate_hz:g} Hz, the model runs at {directory.sample_rate_hz:g} Hz")
        x = model_input(r, conv.rest_calibration, conv.rest_window_s).imu.astype(np.float32)
        inputs.append(x if max_frames is None else x[: max_frames - total])
        total += len(inputs[-1])
        if max_frames is not None and total >= max_frames:
            break
    return inputs


def _quantize_step(float_path: Path, int8_path: Path, feeds: list[dict], static_ops: list[str]) -> None:
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_dynamic, quantize_static

    class _Reader(CalibrationDataReader):
        def __init__(self):
            self._it = iter(feeds)

        def get_next(self):
            return next(self._it, None)

    static_path = int8_path.with_suffix(".static.tmp")
    source = float_path
    try:
        if static_ops:  # an empty list would make quantize_static quantize every operator it knows
            quantize_static(str(float_path), str(static_path), _Reader(), quant_format=QuantFormat.QDQ,
                            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, per_channel=True,
                            op_types_to_quantize=static_ops)
            source = static_path
        quantize_dynamic(str(source), str(int8_path), op_types_to_quantize=DYNAMIC_OPS, weight_type=QuantType.QInt8)
    finally:
        static_path.unlink(missing_ok=True)


def output_errors(test: dict[str, np.ndarray], reference: dict[str, np.ndarray], first_frame: int) -> dict[str, dict]:
    """{output: {max_abs, rms}} over frames from ``first_frame`` on."""
    errors = {}
    for name, ref in reference.items():
        diff = test[name][first_frame:].astype(np.float64) - ref[first_frame:len(test[name])]
        errors[name] = {"max_abs": float(np.max(np.abs(diff))), "rms": float(np.sqrt(np.mean(diff**2)))}
    return errors


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {n: np.concatenate([p[n] for p in parts]) for n in parts[0]}


def quantize_model_dir(model_dir: str | Path, calibration_data: str | Path, test_data: str | Path,
                       calibration_frames: int = 20_000, test_frames: int = 20_000) -> dict[str, FileEntry]:
    directory = open_model_directory(model_dir)
    manifest = directory.manifest
    # Calibration feeds are spread over *every* training recording, streamed whole with the state carried: static
    # ranges taken from the first frames only (one slow trial) clipped on faster motion (0.047 rad/s on BROAD).
    calibration = model_inputs(directory, calibration_data, None, "train")
    total_frames = sum(len(x) for x in calibration)
    keep_every = max(_CALIBRATION_EVERY_FRAMES, total_frames // max(1, calibration_frames // _CALIBRATION_EVERY_FRAMES))
    tests = model_inputs(directory, test_data, test_frames, "test")
    static_ops = STATIC_OPS_BY_KIND[manifest.model_kind]
    # the int8 files and the new manifest are written to a copy of the directory swapped in whole: a failure
    # half-way leaves the directory as it was (before, int8 files written ahead of the manifest made it unreadable)
    with replacing_directory(directory.path, keep_existing_files=True) as staging:
        added = {}
        for chunk in manifest.chunk_sizes:
            float_path = directory.step_file(chunk)
            int8_path = staging / int8_file_name(float_path.name)
            float_session = open_session(float_path)
            # dynamic quantization needs no ranges: with no static ops there is nothing to calibrate (streaming the
            # window DPI-LSTM's 810k training frames for nothing took 10 minutes per step file)
            feeds = ([f for x in calibration for f in stream_through(float_session, manifest, x, chunk, keep_every).feeds]
                     if static_ops else [])
            _quantize_step(float_path, int8_path, feeds, static_ops)
            onnx.checker.check_model(str(int8_path), full_check=True)
            int8_session = open_session(int8_path)
            reference = _concat([stream_through(float_session, manifest, x, chunk).outputs for x in tests])
            quantized = _concat([stream_through(int8_session, manifest, x, chunk).outputs for x in tests])
            added[int8_path.name] = FileEntry(
                FileRole.STREAMING_STEP_INT8, chunk_frames=chunk, quantized_from=float_path.name,
                static_qdq_ops=tuple(static_ops), dynamic_ops=tuple(DYNAMIC_OPS),
                size_ratio_vs_float=int8_path.stat().st_size / float_path.stat().st_size,
                parity_vs_float={"frames": int(len(next(iter(reference.values()))) - manifest.warmup_frames),
                                 "outputs": output_errors(quantized, reference, manifest.warmup_frames),
                                 "calibration_data": str(calibration_data), "calibration_frames": calibration_frames,
                                 "calibration_spread_over_frames": total_frames,
                                 "test_data": str(test_data)})
        manifest.with_files(added).write(staging)
    renew_int8_tolerances(directory.path)  # what verify allows each int8 file, measured on the golden frames
    return added
