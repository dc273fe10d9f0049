"""Golden vectors: frames every model directory carries with the PyTorch float model's outputs for them, so
``imuedge verify`` on the vehicle proves that the files and onnxruntime *there* compute what was trained here.

The frames are the model's input (after its input conventions: rest-calibrated where it is), made by the
project's simulator at the model's sample rate — a racing-quadrotor flight from the MPU-9250 error model,
not the training data: BROAD and TUM-VI are not ours to ship, not even in pieces. They hold the three things
a step must get right: a still start (the rest window), fast motion (the flight reaches several rad/s), and a
gap of ``GAP_S`` in which the last frame is repeated, as the runtime fills a short gap. The PyTorch outputs
are the reference for every step file (T = 1, chunked, float, int8); the tolerances are in the manifest's
entry for ``golden.npz``: 1e-5 for float, and for int8 a quality bound (``int8_bounds``) — never the int8 file's
own measured error, so a bad int8 file cannot certify itself.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.atomic_files import replacing_directory
from imuedge.core.errors import ModelError
from imuedge.core.golden_file import GOLDEN_FILE, INPUT_KEY, output_key, read_golden
from imuedge.core.manifest import FileEntry, FileRole
from imuedge.core.model_directory import ModelDirectory, open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import stream_through

GOLDEN_SEED = 20261215
REST_S, FLIGHT_S = 2.0, 8.0  # the rest window is 1 s (REST_WINDOW_S); the quadrotor is at full speed after ~3 s
MIN_FRAMES = 2000  # a slow model (100 Hz) flies longer
GAP_S, GAP_AT = 0.1, 0.7  # 0.1 s held, 70 % of the way through (in fast flight)
FLOAT_TOLERANCE = 1e-5
# the int8 quality bound where the user gives none: a gyro rate within 0.01 rad/s (0.57 °/s) of PyTorch float on
# every golden frame — far above int8 rounding of a good file, far below a broken one (a clipped static range);
# other outputs (DPI-LSTM's increments) within 5 % of their RMS over the golden frames
INT8_GYRO_BOUND_RAD_S = 0.01
INT8_RELATIVE_BOUND = 0.05


def golden_frames(rate_hz: float, rest_calibration: bool, rest_window_s: float,
                  min_frames: int = MIN_FRAMES) -> tuple[np.ndarray, dict[str, Any]]:
    """(frames [N, 6] float32, where the rest, the motion and the gap are) at ``rate_hz``, at least ``min_frames``."""
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario
    from imuedge.train.training_data import model_input

    uav = scenario("uav")
    spec = dataclasses.replace(uav.imu(), rate_hz=rate_hz)
    at_rate = dataclasses.replace(uav, imu=lambda: spec, rest_s=REST_S)
    seeds = np.random.SeedSequence(GOLDEN_SEED)
    unit_seed, flight_seed = seeds.spawn(2)
    unit = draw_unit(spec, np.random.default_rng(unit_seed))
    duration_s = max(REST_S + FLIGHT_S, min_frames / rate_hz)
    recording = simulate_sequence(at_rate, duration_s / 60.0, flight_seed, unit, None, "golden")
    imu = model_input(recording, rest_calibration, rest_window_s).imu.astype(np.float32)
    gap_start, gap_frames = int(GAP_AT * len(imu)), max(1, int(round(GAP_S * rate_hz)))
    imu[gap_start:gap_start + gap_frames] = imu[gap_start - 1]
    spans = {"frames": len(imu), "rest_frames": int(REST_S * rate_hz), "gap_start_frame": gap_start,
             "gap_frames": gap_frames, "peak_rate_rad_s": float(np.abs(imu[:, :3]).max()),
             "source": f"imuedge simulator, uav flight at {rate_hz:g} Hz, seed {GOLDEN_SEED}"}
    return imu, spans


def int8_bounds(reference: dict[str, np.ndarray], given: float | None = None) -> dict[str, float]:
    """{output: the max |int8 − PyTorch float| an int8 step may have on the golden frames}: ``given`` (the user's,
    in the output's units), else ``INT8_GYRO_BOUND_RAD_S`` for a rate and ``INT8_RELATIVE_BOUND`` of the output's
    RMS otherwise; never below the float tolerance."""
    if given is not None:
        return {o: max(FLOAT_TOLERANCE, float(given)) for o in reference}
    return {o: max(FLOAT_TOLERANCE, INT8_GYRO_BOUND_RAD_S if o.endswith("_rad_s")
                   else INT8_RELATIVE_BOUND * float(np.sqrt(np.mean(np.square(v, dtype=np.float64)))))
            for o, v in reference.items()}


def golden_errors(path: Path, manifest, imu: np.ndarray, reference: dict[str, np.ndarray], chunk: int) -> dict[str, float]:
    """{output: max |step − PyTorch float|} of the step file at ``path`` over the golden frames (after warm-up)."""
    outputs = stream_through(open_session(path), manifest, imu, chunk).outputs
    first = manifest.warmup_frames
    return {o: float(np.max(np.abs(v[first:] - reference[o][first:len(v)]))) for o, v in outputs.items()}


def outside_bound(errors: dict[str, float], bounds: dict[str, float]) -> dict[str, float]:
    """The outputs whose error is not within their bound (NaN is outside)."""
    return {o: e for o, e in errors.items() if not e <= bounds[o]}


def int8_errors(directory: ModelDirectory, imu: np.ndarray, reference: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """{int8 file: {output: max |int8 − PyTorch float| on the golden frames}}."""
    return {name: golden_errors(directory.path / name, directory.manifest, imu, reference, entry.chunk_frames)
            for name, entry in directory.manifest.files.items() if entry.role is FileRole.STREAMING_STEP_INT8}


def int8_tolerances(directory: ModelDirectory, imu: np.ndarray, reference: dict[str, np.ndarray],
                    given: float | None = None) -> dict[str, dict[str, float]]:
    """{int8 file: {output: allowed max |error|}}: the quality bound, the same for every int8 file."""
    bounds = int8_bounds(reference, given)
    return {name: dict(bounds) for name, entry in directory.manifest.files.items() if entry.role is FileRole.STREAMING_STEP_INT8}


def golden_entry(directory: ModelDirectory, imu: np.ndarray, reference: dict[str, np.ndarray],
                 spans: dict[str, Any], int8_bound: float | None = None) -> FileEntry:
    spans = {k: v for k, v in spans.items() if k not in ("float_max_abs", "int8_max_abs", "int8_bound")}
    bound = {"given": int8_bound} if int8_bound is not None else {"default_rate_rad_s": INT8_GYRO_BOUND_RAD_S,
                                                                   "default_relative_to_rms": INT8_RELATIVE_BOUND}
    return FileEntry(FileRole.GOLDEN, note="model-input frames and the PyTorch float outputs for them (imuedge verify)",
                     golden={**spans, "float_max_abs": FLOAT_TOLERANCE, "int8_bound": bound,
                             "int8_max_abs": int8_tolerances(directory, imu, reference, int8_bound)})


def renew_int8_tolerances(model_dir: str | Path, int8_bound: float | None = None) -> FileEntry | None:
    """After ``imuedge quantize`` replaced the int8 files: each held to the quality bound on the golden frames (the
    frames and PyTorch outputs stay as exported; no torch needed); ModelError naming a file outside it. None where
    there are no golden vectors."""
    directory = open_model_directory(model_dir)
    golden = read_golden(directory)
    if golden is None:
        return None
    imu, reference, record = golden
    if int8_bound is None:
        int8_bound = (record.get("int8_bound") or {}).get("given")
    entry = golden_entry(directory, imu, reference, record, int8_bound)
    for name, errors in int8_errors(directory, imu, reference).items():
        allowed = entry.golden["int8_max_abs"][name]
        outside = outside_bound(errors, allowed)
        if outside:
            o, e = next(iter(outside.items()))
            raise ModelError(f"{name}: {o} is {e:.3g} off PyTorch float on the golden frames, outside the int8 quality bound "
                             f"{allowed[o]:.3g}: not kept as the int8 step (give --int8-tolerance-rad-s to set the bound)")
    name = next(n for n, e in directory.manifest.files.items() if e.role is FileRole.GOLDEN)
    with replacing_directory(directory.path, keep_existing_files=True) as staging:
        directory.manifest.with_files({name: entry}).write(staging)
    return entry


def write_golden_vectors(model_dir: str | Path, checkpoint_dir: str | Path | None = None) -> FileEntry:
    """Add (or renew) ``golden.npz`` in a model directory and list it in the manifest; the directory is
    swapped in whole, so a failure leaves it as it was."""
    from imuedge.export.parity import pytorch_outputs, source_model
    from imuedge.train.checkpoint_description import describe_checkpoint

    directory = open_model_directory(model_dir)
    manifest = directory.manifest
    model, checkpoint_dict = source_model(directory, checkpoint_dir)
    checkpoint = describe_checkpoint(checkpoint_dict)
    conventions = manifest.input_conventions
    imu, spans = golden_frames(manifest.sample_rate_hz, conventions.rest_calibration, conventions.rest_window_s)
    reference = {name: value.astype(np.float32) for name, value in pytorch_outputs(model, checkpoint, imu).items()}
    entry = golden_entry(directory, imu, reference, spans)
    with replacing_directory(directory.path, keep_existing_files=True) as staging:
        np.savez(staging / GOLDEN_FILE, **{INPUT_KEY: imu}, **{output_key(n): v for n, v in reference.items()})
        manifest.with_files({GOLDEN_FILE: entry}).write(staging)
    return entry
