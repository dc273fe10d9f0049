"""``imuedge parity``: the exported models against the PyTorch float model they came from.

PyTorch (the source checkpoint, BatchNorm unfolded, eval mode) runs offline over whole recordings;
every ONNX file of the model directory runs through onnxruntime with one intra-op thread: the
streaming steps (float and int8, T = 1 and chunked) frame by frame / chunk by chunk with carried
state, the full-sequence model in one call. Reported per output: max and RMS error against PyTorch
over every valid frame (after ``warmup_frames``), and the change in the downstream metric —
AOE of the integrated corrected rate for gyro models, position RMSE of the composed increments
(5-s segments, as ``imuedge eval``) for DPI-LSTM.

Recordings are the checkpoint's test split under ``--data`` (as ``imuedge eval``), each cut to a
whole number of every chunk size so every variant covers the same frames.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_INPUT, FileRole, ModelForm, ModelKind
from imuedge.core.model_directory import ModelDirectory, open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.recording import Recording
from imuedge.core.stateful_step import stream_through
from imuedge.core.window_increments import RESIDUAL_OUTPUTS, apply_corrections
from imuedge.export.dpi_onnx import dpi_graph, dpi_output_names
from imuedge.export.quantize import output_errors
from imuedge.train.checkpoint import load_model
from imuedge.train.checkpoint_description import CheckpointDescription, describe_checkpoint
from imuedge.train.dpi.data import reference_velocity_m_s
from imuedge.train.dpi.pose_evaluation import DEFAULT_SEGMENT_S, compose_in_segments
from imuedge.train.evaluate_trained_models import LoadedModel, select_recordings
from imuedge.train.evaluation.classical_baselines import integrate_from_reference
from imuedge.train.evaluation.metrics import orientation_errors_deg, position_metrics_m
from imuedge.train.evaluation.preintegration import Increments, imu_increments
from imuedge.train.training_data import ModelInput, model_input

REFERENCE = "pytorch"
MIN_FRAMES = 20_000
_WINDOW_BLOCK_FRAMES = 8192  # window-form DPI offline: windows computed in blocks to bound memory


def source_checkpoint(directory: ModelDirectory) -> Path:
    """The checkpoint the directory was exported from (relative to the directory first, then as recorded)."""
    source = directory.manifest.source_checkpoint
    candidates = [directory.path / source.path_from_this_directory, Path(source.path)]
    for path in candidates:
        if (path / "checkpoint.pt").is_file():
            return path.resolve()
    raise ModelError(f"{directory.path}: source checkpoint not found at {[str(c) for c in candidates]}")


def source_model(directory: ModelDirectory, checkpoint_path: str | Path | None = None) -> tuple[torch.nn.Module, dict]:
    """The PyTorch model the directory's steps were exported from: the checkpoint as trained, its calibration alone,
    or the identity (the pipeline it ships says which) — the reference for golden vectors and parity."""
    from imuedge.export.pipeline_choice import SHIPPABLE
    from imuedge.train.models.gyro_calibration import GyroCalibration

    manifest = directory.manifest
    model, checkpoint = load_model(checkpoint_path or source_checkpoint(directory), as_kind=manifest.model_kind.value)
    shipped = SHIPPABLE.get(manifest.pipeline.name) if manifest.pipeline else None
    if shipped is not None and shipped.form == "identity":
        model = GyroCalibration().eval()
    return model, checkpoint


def _split_dpi(model, translation: torch.Tensor, rotation: torch.Tensor) -> dict[str, np.ndarray]:
    t, r = translation[0].double().numpy(), rotation[0].double().numpy()
    return dict(zip(dpi_output_names(model), (t[:, :3], t[:, 3:], r)))


@torch.no_grad()
def pytorch_outputs(model, checkpoint: CheckpointDescription, imu: np.ndarray) -> dict[str, np.ndarray]:
    x = torch.from_numpy(imu.astype(np.float32)).unsqueeze(0)
    if checkpoint.kind is not ModelKind.DPI_LSTM:
        return {"gyr_corrected_rad_s": model(x)[0].double().numpy()}
    if checkpoint.form is ModelForm.STATEFUL:
        translation, rotation, _, _ = model.forward_sequence(x)
        return _split_dpi(model, translation, rotation)
    return _in_overlapping_blocks(lambda block: {k: v[0].double().numpy() for k, v in zip(
        dpi_output_names(model), dpi_graph(model, "window", "sequence").module(block))},
        x, model.window_frames - 1)


def _in_overlapping_blocks(run, x, overlap: int) -> dict[str, np.ndarray]:
    """Window-form outputs depend on the last W frames only: run blocks with W − 1 frames of lead-in."""
    n, parts = x.shape[1], []
    for start in range(0, n, _WINDOW_BLOCK_FRAMES):
        lead = min(start, overlap)
        out = run(x[:, start - lead:min(start + _WINDOW_BLOCK_FRAMES, n)])
        parts.append({k: v[lead:] for k, v in out.items()})
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _onnx_sequence_outputs(session, directory: ModelDirectory, imu: np.ndarray) -> dict[str, np.ndarray]:
    names = directory.manifest.output_names

    def run(block):
        return dict(zip(names, [v[0] for v in session.run(None, {IMU_INPUT: np.ascontiguousarray(block, np.float32)})]))

    if directory.manifest.form is ModelForm.WINDOW:
        return _in_overlapping_blocks(run, imu[None], directory.manifest.warmup_frames)
    return run(imu[None])


def onnx_variants(directory: ModelDirectory) -> dict[str, tuple[str, int | None]]:
    """{label: (file, chunk frames or None for the sequence model)} for every ONNX file of the directory."""
    labels = {FileRole.STREAMING_STEP: "onnx_float_T{}", FileRole.STREAMING_STEP_INT8: "onnx_int8_T{}"}
    variants = {}
    for name, entry in directory.manifest.files.items():
        if entry.role in labels:
            variants[labels[entry.role].format(entry.chunk_frames)] = (name, entry.chunk_frames)
        elif entry.role is FileRole.SEQUENCE:
            variants["onnx_float_sequence"] = (name, None)
    return variants


def gyro_aoe_deg(recording: Recording, rates_rad_s: np.ndarray) -> float:
    q = integrate_from_reference(recording, rates_rad_s.astype(np.float64), recording.first_valid_index())
    return orientation_errors_deg(q, recording.quat_ref, recording.eval_mask & recording.ref_valid)["aoe_deg"]


def _window_increments(recording: Recording, given: ModelInput, outputs: dict[str, np.ndarray], ends: np.ndarray,
                       window_frames: int) -> Increments:
    """The increments of the windows ending at ``ends`` from the outputs at frames ``ends − 1`` (which cover
    frames k − W … k − 1): as they are, or a residual model's corrections applied to plain preintegration."""
    rows = ends - 1
    if "delta_quat_wxyz" in outputs:
        quat = outputs["delta_quat_wxyz"][rows].astype(np.float64)
        return Increments(ends - window_frames, ends, recording.t_s[ends] - recording.t_s[ends - window_frames],
                          quat / np.linalg.norm(quat, axis=1, keepdims=True), outputs["delta_v_m_s"][rows].astype(np.float64),
                          outputs["delta_p_m"][rows].astype(np.float64))
    imu = given.imu.astype(np.float32).astype(np.float64)  # the float32 frames the model saw
    plain = imu_increments(recording.t_s, imu[:, :3], imu[:, 3:] - given.specific_force_bias_m_s2, ends - window_frames, ends)
    dq, dv, dp = apply_corrections(plain.dq, plain.dv_m_s, plain.dp_m, *(
        outputs[name][rows].astype(np.float64) for name in RESIDUAL_OUTPUTS))
    return Increments(plain.starts, plain.ends, plain.dt_s, dq, dv, dp)


def dpi_position_rmse_m(recording: Recording, given: ModelInput, outputs: dict[str, np.ndarray], window_frames: int) -> float:
    """Position RMSE (per axis, the DPI-LSTM tables' figure) of the increments composed in 5-s segments at
    window ends, exactly as ``imuedge eval`` scores it (``given``: the model input the outputs came from)."""
    k0 = max(recording.first_valid_index(), window_frames)
    ends = np.arange(k0 + window_frames, recording.n_samples, window_frames)
    inc = _window_increments(recording, given, outputs, ends, window_frames)
    velocity = recording.vel_ref_m_s if recording.vel_ref_m_s is not None else reference_velocity_m_s(recording)
    per_segment = max(1, int(round(DEFAULT_SEGMENT_S * recording.rate_hz / window_frames)))
    _, p = compose_in_segments(recording, velocity, inc, per_segment)
    mask = recording.ref_valid[ends] & recording.eval_mask[ends]
    return position_metrics_m(p, recording.pos_ref_m[ends], mask)["rmse"]


def downstream_metric(is_dpi: bool, window_frames: int, recording: Recording, given: ModelInput,
                      outputs: dict[str, np.ndarray]) -> float:
    """What a step's outputs are scored by downstream: DPI-LSTM's position RMSE (m), a gyro model's AOE (°)."""
    if is_dpi:
        return dpi_position_rmse_m(recording, given, outputs, window_frames)
    return gyro_aoe_deg(recording, outputs["gyr_corrected_rad_s"])


def downstream_metric_name(is_dpi: bool) -> str:
    return "position_rmse_m" if is_dpi else "aoe_deg"


def _recording_parity(model, checkpoint: CheckpointDescription, directory, sessions, recording: Recording) -> dict[str, Any]:
    conventions = directory.manifest.input_conventions
    given = model_input(recording, conventions.rest_calibration, conventions.rest_window_s)
    imu = given.imu.astype(np.float32)
    outputs = {REFERENCE: pytorch_outputs(model, checkpoint, imu)}
    for label, (session, chunk) in sessions.items():
        outputs[label] = (_onnx_sequence_outputs(session, directory, imu) if chunk is None
                          else stream_through(session, directory.manifest, imu, chunk).outputs)
    warmup = directory.manifest.warmup_frames
    errors = {label: output_errors(out, outputs[REFERENCE], warmup) for label, out in outputs.items() if label != REFERENCE}
    is_dpi = checkpoint.kind is ModelKind.DPI_LSTM
    metric = {label: downstream_metric(is_dpi, getattr(model, "window_frames", 0), recording, given, out)
              for label, out in outputs.items()}
    return {"recording": recording.name, "frames": recording.n_samples - warmup, "errors": errors, "metric": metric}


def _aggregate(rows: list[dict], labels: list[str], metric_name: str) -> dict[str, Any]:
    frames = np.array([r["frames"] for r in rows], float)
    summary = {}
    for label in labels:
        per_output = {}
        for name in rows[0]["errors"][label]:
            per_output[name] = {
                "max_abs": max(r["errors"][label][name]["max_abs"] for r in rows),
                "rms": float(np.sqrt(np.sum(frames * [r["errors"][label][name]["rms"] ** 2 for r in rows]) / frames.sum()))}
        summary[label] = {"errors": per_output}
    means = {label: float(np.mean([r["metric"][label] for r in rows])) for label in [REFERENCE, *labels]}
    float_onnx = means.get("onnx_float_T1")
    for label in labels:
        summary[label][metric_name] = means[label]
        summary[label]["relative_change_vs_pytorch"] = (means[label] - means[REFERENCE]) / means[REFERENCE]
        if float_onnx:
            summary[label]["relative_change_vs_onnx_float_T1"] = (means[label] - float_onnx) / float_onnx
    return {"variants": summary, REFERENCE: {metric_name: means[REFERENCE]}, "frames": int(frames.sum())}


def parity_report(model_dir: str | Path, data: str | Path, split: str = "test", max_frames_per_recording: int | None = None,
                  progress=None) -> dict[str, Any]:
    directory = open_model_directory(model_dir)
    checkpoint_path = source_checkpoint(directory)
    model, checkpoint_dict = source_model(directory, checkpoint_path)
    checkpoint = describe_checkpoint(checkpoint_dict, str(checkpoint_path))
    recordings = select_recordings([LoadedModel("model", model, checkpoint_dict)], str(data), split)
    variants = onnx_variants(directory)
    sessions = {label: (open_session(directory.path / file), chunk) for label, (file, chunk) in variants.items()}
    whole = math.lcm(*[c for _, c in sessions.values() if c])
    rows = []
    for r in recordings:
        n = min(r.n_samples, max_frames_per_recording or r.n_samples)
        if progress:
            progress(r.name, n)
        rows.append(_recording_parity(model, checkpoint, directory, sessions, r.head(n - n % whole)))
    metric_name = downstream_metric_name(checkpoint.kind is ModelKind.DPI_LSTM)
    result = _aggregate(rows, list(variants), metric_name)
    result.update({"model_dir": str(model_dir), "source_checkpoint": str(checkpoint_path), "data": str(data),
                   "split": split, "metric": metric_name, "recordings": rows,
                   "model_kind": directory.manifest.model_kind.value, "form": directory.manifest.form.value,
                   "files": {label: file for label, (file, _) in variants.items()},
                   "enough_frames": int(sum(r["frames"] for r in rows)) >= MIN_FRAMES})
    return result


def format_parity_report(result: dict[str, Any]) -> str:
    metric = result["metric"]
    lines = [f"parity of {result['model_dir']} ({result['model_kind']}, {result['form']}) against PyTorch "
             f"{result['source_checkpoint']} on {len(result['recordings'])} {result['split']} recordings, "
             f"{result['frames']:,} frames" + ("" if result["enough_frames"] else f" (fewer than {MIN_FRAMES:,})"),
             f"  {REFERENCE:22s} {metric} {result[REFERENCE][metric]:.4f}"]
    for label, v in result["variants"].items():
        errors = ", ".join(f"{n} max {e['max_abs']:.2e} rms {e['rms']:.2e}" for n, e in v["errors"].items())
        lines.append(f"  {label:22s} {metric} {v[metric]:.4f} ({v['relative_change_vs_pytorch']:+.2%} vs pytorch)  {errors}")
    return "\n".join(lines)
