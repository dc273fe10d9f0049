"""``imuedge verify --model DIR``: on the vehicle, before the first run — do this machine's onnxruntime and these
files compute what was trained?

The directory is opened as the runtime opens it (the manifest's own sha256, the sha256 of every file: a
changed byte is refused naming the file). Its golden vectors (``golden.npz``: model-input frames with the
PyTorch float outputs for them) are streamed through every step file — T = 1 and chunked, float and int8 —
with the state carried, as the runtime steps. Each output is compared with PyTorch's over the valid frames
(after ``warmup_frames``): float within the recorded ``float_max_abs`` (1e-5), int8 within the tolerance
recorded for that file at quantization. Each call is timed (p50 / p99 on this machine). One verdict; any
failure names the file and the output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.errors import ModelError
from imuedge.core.golden_file import read_golden
from imuedge.core.manifest import FileRole
from imuedge.core.model_directory import ModelDirectory, open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import stream_through
from imuedge.runtime.attitude_stage_support import attitude_stage_backend, pipeline_problem

_PRECISION = {FileRole.STREAMING_STEP: "float", FileRole.STREAMING_STEP_INT8: "int8"}


def _stream(directory: ModelDirectory, name: str, imu: np.ndarray, chunk: int, timed: bool, make_step=None
            ) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """({output: [frames, width]}, µs per call or None) for ``imu`` streamed through one step file, state carried;
    ``make_step(path, manifest, chunk_frames)``: the step to stream through (default Python's IOBinding one)."""
    path = directory.path / name
    if make_step is not None:
        step = make_step(path, directory.manifest, chunk)
        streamed = stream_through(None, directory.manifest, imu, chunk, timed=timed, step=step)
    else:
        streamed = stream_through(open_session(path), directory.manifest, imu, chunk, timed=timed, where=str(path))
    return streamed.outputs, streamed.call_us if timed else None


def _tolerances(name: str, role: FileRole, record: dict[str, Any], outputs: list[str]) -> dict[str, float]:
    if role is FileRole.STREAMING_STEP:
        return {o: float(record["float_max_abs"]) for o in outputs}
    recorded = record.get("int8_max_abs", {}).get(name)
    if recorded is None or set(recorded) != set(outputs):
        raise ModelError(f"{name}: no int8 tolerance recorded for it in the golden entry (re-run `imuedge quantize`, "
                         "which records one)")
    return {o: float(recorded[o]) for o in outputs}


def _check_file(directory: ModelDirectory, name: str, golden, timed: bool = True, make_step=None) -> dict[str, Any]:
    """One step file streamed through the golden frames and compared with PyTorch's outputs (after warm-up);
    ``timed``: each call's time too (verify's figures; the runtime's start check has no use for them)."""
    imu, reference, record = golden
    entry = directory.manifest.files[name]
    warmup = directory.manifest.warmup_frames
    tolerance = _tolerances(name, entry.role, record, directory.manifest.output_names)
    outputs, call_us = _stream(directory, name, imu, entry.chunk_frames, timed, make_step)
    errors = {o: float(np.max(np.abs(v[warmup:].astype(np.float64) - reference[o][warmup:len(v)])))
              for o, v in outputs.items()}
    failed = [o for o, e in errors.items() if not e <= tolerance[o]]  # NaN fails
    row = {"file": name, "precision": _PRECISION[entry.role], "chunk_frames": entry.chunk_frames,
           "frames": len(next(iter(outputs.values()))) - warmup, "max_abs_error": errors,
           "tolerance": tolerance, "passed": not failed, "failed_outputs": failed, "outputs": outputs}
    if call_us is not None:
        row.update(call_p50_us=float(np.percentile(call_us, 50)), call_p99_us=float(np.percentile(call_us, 99)))
    return row


def _read_golden_or_refuse(directory: ModelDirectory):
    golden = read_golden(directory)
    if golden is None:
        raise ModelError(f"{directory.path}: no golden vectors in the manifest (re-export with `imuedge export`, or add "
                         "them with `imuedge golden --model DIR`)")
    return golden


def verify_model(model_dir: str | Path, outputs_to: str | Path | None = None, max_frames: int | None = None) -> dict[str, Any]:
    """The report; ``passed`` is the verdict. ModelError when the directory cannot be trusted at all (a file
    altered or missing, no golden vectors). ``outputs_to``: every file's outputs saved as ``.npz`` (to compare
    one machine's with another's). ``max_frames``: only the first frames (under emulation, where a step costs
    100× more; the reference of a prefix is the prefix of the reference, the state starting where it starts)."""
    directory = open_model_directory(model_dir)
    imu, reference, record = _read_golden_or_refuse(directory)
    if max_frames is not None:
        imu = imu[:max_frames]
    rows, saved = [], {}
    for name, entry in directory.manifest.files.items():
        if entry.role in _PRECISION:
            row = _check_file(directory, name, (imu, reference, record))
            saved.update({f"{name}:{o}": v for o, v in row.pop("outputs").items()})
            rows.append(row)
    if outputs_to is not None:
        np.savez(outputs_to, **saved)
    pipeline = _pipeline_row(directory.manifest)
    return {"model": str(directory.path), "model_kind": directory.manifest.model_kind.value, "golden": record,
            "frames_checked": len(imu), "files": rows, "pipeline": pipeline,
            "passed": bool(rows) and all(r["passed"] for r in rows) and (pipeline is None or pipeline["problem"] is None),
            "warnings": list((directory.manifest.learned or {}).get("warnings", []))}


def _pipeline_row(manifest) -> dict[str, Any] | None:
    """The shipped pipeline's attitude stage and what runs it on this install (problem: why nothing can)."""
    if manifest.pipeline is None:
        return None
    backend, _ = attitude_stage_backend(manifest.pipeline.attitude_filter)
    return {"name": manifest.pipeline.name, "attitude_filter": manifest.pipeline.attitude_filter, "runs_with": backend,
            "problem": pipeline_problem(manifest)}


# Frames past the warm-up the runtime checks at start: enough for any wrong graph or weights to show (a model
# trained otherwise differs from the first frames on), few enough to cost ~0.1 s here and seconds under emulation
START_CHECK_FRAMES = 400


def check_step_files_at_start(directory: ModelDirectory, precision: str, make_step=None) -> list[dict[str, Any]]:
    """The rows of the step files ``imuedge run`` will use (T = 1 and chunked, this precision) on the first golden
    frames; ModelError naming the file and output when one does not compute what PyTorch computed — a
    directory whose hashes were renewed over other weights or graphs is refused here, not flown. ``make_step``:
    the run's own step maker (``runtime/model_stepper.py``), so what is checked is what flies."""
    imu, reference, record = _read_golden_or_refuse(directory)
    prefix = (imu[:directory.manifest.warmup_frames + START_CHECK_FRAMES], reference, record)
    role = FileRole.step_for(precision)
    rows = []
    for name, entry in directory.manifest.files.items():
        if entry.role is role:
            row = _check_file(directory, name, prefix, timed=False, make_step=make_step)
            row.pop("outputs")
            if not row["passed"]:
                worst = max(row["failed_outputs"], key=lambda o: row["max_abs_error"][o] / row["tolerance"][o])
                raise ModelError(f"{directory.path / name}: does not compute its golden vectors ({worst} off by "
                                 f"{row['max_abs_error'][worst]:.3g} > {row['tolerance'][worst]:.1g}): not the model the "
                                 "manifest describes, or this machine's onnxruntime differs (`imuedge verify` for all files)")
            rows.append(row)
    return rows


def format_verify(report: dict[str, Any]) -> str:
    g = report["golden"]
    checked = "" if report["frames_checked"] == g.get("frames") else f", the first {report['frames_checked']} checked"
    lines = [f"{report['model']} ({report['model_kind']}): golden vectors {g.get('frames')} frames{checked} "
             f"(rest {g.get('rest_frames')}, gap of {g.get('gap_frames')} at {g.get('gap_start_frame')}, "
             f"peak {g.get('peak_rate_rad_s', float('nan')):.1f} rad/s)"]
    for r in report["files"]:
        errors = ", ".join(f"{o} {e:.2e} ≤ {r['tolerance'][o]:.1e}" if o not in r["failed_outputs"]
                           else f"{o} {e:.2e} > {r['tolerance'][o]:.1e} FAILED" for o, e in r["max_abs_error"].items())
        lines.append(f"  {'ok  ' if r['passed'] else 'FAIL'} {r['file']:22s} {r['precision']:5s} T{r['chunk_frames']:<3d} "
                     f"step p50 {r['call_p50_us']:8.1f} µs p99 {r['call_p99_us']:8.1f} µs  max |error| vs PyTorch: {errors}")
    failed = [r["file"] for r in report["files"] if not r["passed"]]
    p = report.get("pipeline")
    if p is not None and p["problem"] is None:
        lines.append(f"  ok   pipeline {p['name']}: attitude filter {p['attitude_filter']} runs with {p['runs_with']}")
    lines += [f"note: {w}" for w in report.get("warnings", [])]
    if p is not None and p["problem"] is not None:
        lines.append(f"REFUSED: {p['problem']} — do not deploy this model on this machine")
    elif report["passed"]:
        lines.append("VERIFIED: every step file computes what PyTorch computed, on this machine"
                     + ("" if p is None else ", and its pipeline's attitude stage runs here"))
    else:
        lines.append(f"FAILED: {', '.join(failed) or 'no step files'} — do not deploy this model on this machine")
    return "\n".join(lines)
