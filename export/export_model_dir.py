"""``imuedge export``: checkpoint → model directory (streaming ONNX steps, full-sequence model, manifest.json).

``model.onnx`` is the T = 1 step, ``model.T{n}.onnx`` the chunked steps, ``model.sequence.onnx``
the whole-recording graph (dynamic frame axis, state starting at its initial value) for offline
evaluation, ``golden.npz`` the golden vectors ``imuedge verify`` checks on the vehicle. Every ONNX file
passes ``onnx.checker``. Gyro denoisers and DPI-LSTM (the checkpoint's form, stateful or window) are supported.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

import onnx
import onnxruntime
import torch

from imuedge.core.atomic_files import replacing_directory
from imuedge.core.errors import ModelError
from imuedge.core.manifest import (
    MANIFEST_FILE,
    FileEntry,
    FileRole,
    IncrementForm,
    InputConventions,
    Manifest,
    ModelForm,
    ModelKind,
    SourceCheckpoint,
    StateSpec,
    TensorSpec,
    read_manifest,
)
from imuedge.core.rest_calibration import REST_WINDOW_S
from imuedge.export.deploy_gate import deploy_gate
from imuedge.export.dpi_onnx import dpi_graph
from imuedge.export.golden_vectors import write_golden_vectors
from imuedge.export.streaming_onnx import ONNX_OPSET, Graph, gyro_graph, write_onnx
from imuedge.train.checkpoint import load_model

DEFAULT_CHUNKS = (1, 10)
SEQUENCE_FILE = "model.sequence.onnx"
_SEQUENCE_TRACE_FRAMES = 64


def step_file_name(chunk: int) -> str:
    return "model.onnx" if chunk == 1 else f"model.T{chunk}.onnx"


def _graph(model, checkpoint: dict, role: str) -> Graph:
    try:
        kind = ModelKind(checkpoint["kind"])
    except ValueError:
        raise ModelError(f"exporting {checkpoint['kind']!r} is not supported (kinds: {[k.value for k in ModelKind]})") from None
    if kind.corrects_gyro:
        return gyro_graph(model, role)
    return dpi_graph(model, checkpoint["form"], role)


def _write_checked(graph: Graph, path: Path, frames: int, dynamic: bool = False) -> None:
    write_onnx(graph, path, frames, dynamic)
    onnx.checker.check_model(str(path), full_check=True)


def _receptive_field_frames(model, checkpoint: dict) -> int | None:
    """Frames an output depends on; None where it is unbounded (an LSTM carrying state)."""
    if checkpoint["kind"] == ModelKind.DPI_LSTM:
        return model.window_frames if checkpoint["form"] == ModelForm.WINDOW else None
    return checkpoint["inputs"]["receptive_field_frames"]


def _source(model_path: Path, out: Path, checkpoint: dict) -> SourceCheckpoint:
    return SourceCheckpoint(path=str(model_path), path_from_this_directory=os.path.relpath(model_path.resolve(), out.resolve()),
                            git_commit=checkpoint["git_commit"], command=checkpoint["command"],
                            metrics=checkpoint["metrics"]["test"], parameters=checkpoint.get("parameters"),
                            split={k: list(v) for k, v in checkpoint["split"].items()})


def export_model_dir(model_path: str | Path, out_dir: str | Path, chunks: tuple[int, ...] = DEFAULT_CHUNKS,
                     allow_worse: bool = False) -> Manifest:
    model, checkpoint = load_model(model_path)
    if 1 not in chunks:
        raise ModelError("chunk sizes must include 1 (model.onnx, the step the runtime loads by default)")
    gate = deploy_gate(checkpoint, allow_worse)  # before writing anything: a refused model leaves no directory
    out = Path(out_dir)
    # built beside the target and swapped in whole: a failure leaves the previous model directory as it was
    with replacing_directory(out) as staging:
        step = _graph(model, checkpoint, "step")
        files = {}
        for chunk in chunks:
            _write_checked(step, staging / step_file_name(chunk), chunk)
            files[step_file_name(chunk)] = FileEntry(FileRole.STREAMING_STEP, chunk_frames=chunk)
        _write_checked(_graph(model, checkpoint, "sequence"), staging / SEQUENCE_FILE, _SEQUENCE_TRACE_FRAMES, dynamic=True)
        files[SEQUENCE_FILE] = FileEntry(FileRole.SEQUENCE, note="whole recording in one call, no state inputs (initial state)")
        kind = ModelKind(checkpoint["kind"])
        manifest = Manifest(
            model_kind=kind,
            form=ModelForm(checkpoint.get("form", ModelForm.STREAMING)),
            sample_rate_hz=float(checkpoint["inputs"]["rate_hz"]),
            outputs={n: TensorSpec((1, "T", w)) for n, w in step.outputs.items()},
            state=tuple(StateSpec(n, tuple(s.shape)) for n, s in step.state.items()),
            warmup_frames=step.warmup_frames,
            increment_window_frames=model.window_frames if kind is ModelKind.DPI_LSTM else None,
            increment_form=(IncrementForm.RESIDUAL if model.residual else IncrementForm.ABSOLUTE) if kind is ModelKind.DPI_LSTM else None,
            chunk_sizes=tuple(sorted(chunks)),
            receptive_field_frames=_receptive_field_frames(model, checkpoint),
            input_conventions=InputConventions(bool(checkpoint["inputs"]["rest_calibration"]),
                                               float(checkpoint["inputs"].get("rest_window_s", REST_WINDOW_S))),
            source_checkpoint=_source(Path(model_path), out, checkpoint),
            exported_with={"torch": torch.__version__, "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__,
                           "opset": ONNX_OPSET, "python": platform.python_version()},
            files=files,
            deploy_gate=gate,
        )
        manifest.write(staging)
    # after the swap: the golden vectors are computed from the directory as the runtime will open it
    write_golden_vectors(out, model_path)
    return read_manifest(out / MANIFEST_FILE)
