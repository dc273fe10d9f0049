"""``imuedge export``: checkpoint → model directory (streaming ONNX steps, full-sequence model, manifest.json).

``model.onnx`` is the T = 1 step, ``model.T{n}.onnx`` the chunked steps, ``model.sequence.onnx``
the whole-recording graph (dynamic frame axis, state starting at its initial value) for offline
evaluation, ``golden.npz`` the golden vectors ``imuedge verify`` checks on the vehicle. Every ONNX file
passes ``onnx.checker``. Gyro denoisers and DPI-LSTM (the checkpoint's form, stateful or window) are supported;
a gyro denoiser can also ship its learned calibration alone (``--form calibration``), and with a cross-validation
(``--cv``) the pipeline that scored best there is shipped and named in the manifest (``export.pipeline_choice``).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import sys
from pathlib import Path

import onnx
import onnxruntime
import torch

from imuedge.core.atomic_files import replacing_directory
from imuedge.core.errors import ModelError
from imuedge.core.manifest import (
    GYRO_KINDS,
    MANIFEST_FILE,
    DeployGate,
    FileEntry,
    FileRole,
    IncrementForm,
    InputConventions,
    Manifest,
    ModelForm,
    ModelKind,
    ShippedPipeline,
    SourceCheckpoint,
    StateSpec,
    TensorSpec,
    read_manifest,
)
from imuedge.core.progress import enabled as progress_enabled
from imuedge.export.compact_step import ONNX_OPSET
from imuedge.export.deploy_gate import deploy_gate
from imuedge.export.dpi_onnx import dpi_graph
from imuedge.export.golden_vectors import write_golden_vectors
from imuedge.export.model_card import write_model_card
from imuedge.export.module_check import check_frames, check_graphs_against_module, what_it_learned
from imuedge.export.pipeline_choice import choose_pipeline, read_cv
from imuedge.export.streaming_onnx import Graph, gyro_graph, write_onnx
from imuedge.train.checkpoint import load_model
from imuedge.train.checkpoint_description import CheckpointDescription, describe_checkpoint

DEFAULT_CHUNKS = (1, 10)
SEQUENCE_FILE = "model.sequence.onnx"
_SEQUENCE_TRACE_FRAMES = 64


def step_file_name(chunk: int) -> str:
    return "model.onnx" if chunk == 1 else f"model.T{chunk}.onnx"


def _graph(model, checkpoint: CheckpointDescription, role: str) -> Graph:
    if checkpoint.kind.corrects_gyro:
        return gyro_graph(model, role)
    return dpi_graph(model, checkpoint.form.value, role)


def _write_checked(graph: Graph, path: Path, frames: int, dynamic: bool = False) -> None:
    write_onnx(graph, path, frames, dynamic)
    onnx.checker.check_model(str(path), full_check=True)


def _receptive_field_frames(step: Graph, model, checkpoint: CheckpointDescription) -> int | None:
    """Frames an output depends on, measured from the converted graph; None where it is unbounded (a recurrent layer)."""
    if checkpoint.kind is ModelKind.DPI_LSTM:
        return model.window_frames if checkpoint.form is ModelForm.WINDOW else None
    return step.receptive_field_frames


def _source(model_path: Path, out: Path, checkpoint: CheckpointDescription, model) -> SourceCheckpoint:
    from imuedge.train.models.contract import model_identity

    identity = model_identity(model)
    return SourceCheckpoint(path=str(model_path), path_from_this_directory=os.path.relpath(model_path.resolve(), out.resolve()),
                            git_commit=checkpoint.git_commit, command=checkpoint.command, metrics=checkpoint.test_metrics,
                            parameters=checkpoint.parameters, split={k: list(v) for k, v in checkpoint.split.items()},
                            model_class=identity["model_class"], model_class_sha256=identity["model_class_sha256"])


EXPORT_FORMS = ("model", "calibration", "diagonal")  # without a cross-validation; with one, its "identity" rows too


def _model_of_form(model, checkpoint: CheckpointDescription, form: str):
    """The checkpoint as trained, its learned calibration alone (network off), the diagonal of that calibration (a
    per-axis scale), or the identity Ĉω = I."""
    from imuedge.train.models.gyro_calibration import GyroCalibration

    if form == "model" or (form == "calibration" and checkpoint.kind is ModelKind.GYRO_CALIBRATION):
        return model
    if form == "identity" and checkpoint.kind in GYRO_KINDS:
        return GyroCalibration().eval()
    if not hasattr(model, "calibration_matrix"):
        raise ModelError(f"--form {form}: only a model with a learned calibration Ĉω has one to ship, not "
                         f"{checkpoint.kind.value}")
    return GyroCalibration.from_denoiser(model, diagonal=form == "diagonal")


def _cv_settings_check(cv: dict, cv_path: str | Path, checkpoint: CheckpointDescription, row: str,
                       settings_differ: bool) -> list[str]:
    """The training settings in which the cross-validation differs from the checkpoint (a learned row's figure is
    the CV's trainings', not this checkpoint's): refused unless ``settings_differ``, then recorded."""
    from imuedge.train.cross_validation import settings_differences

    if cv.get("resolved_config") is None:
        differences = ["the cross-validation records no settings (a cv.json written before it kept them)"]
    else:
        differences = settings_differences(cv["resolved_config"], checkpoint.config)
    if differences and not settings_differ:
        shown = "; ".join(differences[:5]) + (f"; and {len(differences) - 5} more" if len(differences) > 5 else "")
        raise ModelError(f"{cv_path}: its trainings' settings differ from the checkpoint's ({shown}), so its figure for "
                         f"{row} is not this checkpoint's; cross-validate the checkpoint's config, or pass "
                         "--cv-settings-differ to export anyway (recorded in the manifest)")
    return differences


def _choose(checkpoint: CheckpointDescription, form: str | None, cv_path: str | Path | None, allow_worse: bool,
            magnetometer: bool = True, cv_settings_differ: bool = False) -> tuple[str, bool, ShippedPipeline | None, DeployGate]:
    """(form, rest-calibrated input, the pipeline record, the gate): by cross-validation where one is given."""
    rest_calibration = checkpoint.inputs.rest_calibration
    if cv_path is not None:
        if checkpoint.kind not in GYRO_KINDS:
            raise ModelError("--cv chooses among gyro pipelines; a DPI-LSTM checkpoint is judged on its test split")
        cv = read_cv(cv_path)
        row, shipped, pipeline, gate = choose_pipeline(cv, str(cv_path), checkpoint.kind.value, form, allow_worse,
                                                       magnetometer)
        if shipped.learned:  # the classical rows do not depend on the trainings' settings
            differences = _cv_settings_check(cv, cv_path, checkpoint, row, cv_settings_differ)
            if differences:
                pipeline = dataclasses.replace(pipeline, chosen_by={**pipeline.chosen_by, "settings_differ": differences})
        rest = rest_calibration if shipped.rest_calibration is None else shipped.rest_calibration
        return shipped.form, rest, pipeline, gate
    form = form or "model"
    if form not in EXPORT_FORMS:
        raise ModelError(f"--form {form!r} without --cv: expected one of {list(EXPORT_FORMS)}")
    if form == "model":
        return form, rest_calibration, None, deploy_gate(checkpoint, allow_worse)
    if not allow_worse:  # the checkpoint's test metric is the network's: nothing here judges the calibration alone
        raise ModelError(f"--form {form}: the checkpoint records no metric of its calibration alone; give the "
                         "cross-validation that scored it (--cv CV.json), or export with --allow-worse (recorded)")
    pipeline = ShippedPipeline("model_ccal_only+vqf" if form == "calibration" else "model_cdiag_only+vqf", "vqf", None)
    return form, rest_calibration, pipeline, DeployGate("none", None, "none", None, passes=False, exported_anyway=True)


def _say(text: str) -> None:
    if progress_enabled():
        print(f"export: {text}", file=sys.stderr, flush=True)


def export_model_dir(model_path: str | Path, out_dir: str | Path, chunks: tuple[int, ...] = DEFAULT_CHUNKS,
                     allow_worse: bool = False, form: str | None = None, cv_path: str | Path | None = None,
                     magnetometer: bool = True, cv_settings_differ: bool = False) -> Manifest:
    """``form``: "model" (as trained), "calibration" (its Ĉω alone); with ``cv_path`` (a cv.json) the best
    pipeline of that cross-validation is shipped (of ``form`` where given; with a magnetometer's 9D pipelines among
    the candidates unless ``magnetometer`` is False) and recorded in the manifest."""
    model, checkpoint_dict = load_model(model_path)
    checkpoint = describe_checkpoint(checkpoint_dict, str(model_path))
    if 1 not in chunks:
        raise ModelError("chunk sizes must include 1 (model.onnx, the step the runtime loads by default)")
    # before writing anything: a refused model leaves no directory
    form, rest_calibration, pipeline, gate = _choose(checkpoint, form, cv_path, allow_worse, magnetometer,
                                                     cv_settings_differ)
    model = _model_of_form(model, checkpoint, form)
    out = Path(out_dir)
    # built beside the target and swapped in whole: a failure leaves the previous model directory as it was
    _say(f"converting {model_path} ({checkpoint.kind.value}, {form}) to streaming step graphs")
    step, sequence = _graph(model, checkpoint, "step"), _graph(model, checkpoint, "sequence")
    # checked against the module before anything is written: a refused conversion leaves no directory
    _say(f"checking every graph against the module (steps of T = {', '.join(map(str, sorted(chunks)))} and the sequence)")
    check_graphs_against_module(step, sequence, chunks, checkpoint.inputs.rate_hz)
    learned = what_it_learned(model, check_frames(checkpoint.inputs.rate_hz)) if ModelKind(model.kind).corrects_gyro else None
    with replacing_directory(out) as staging:
        files = {}
        for chunk in chunks:
            _write_checked(step, staging / step_file_name(chunk), chunk)
            files[step_file_name(chunk)] = FileEntry(FileRole.STREAMING_STEP, chunk_frames=chunk)
        _write_checked(sequence, staging / SEQUENCE_FILE, _SEQUENCE_TRACE_FRAMES, dynamic=True)
        files[SEQUENCE_FILE] = FileEntry(FileRole.SEQUENCE, note="whole recording in one call, no state inputs (initial state)")
        kind = ModelKind(model.kind)
        manifest = Manifest(
            model_kind=kind,
            form=checkpoint.form,
            sample_rate_hz=checkpoint.inputs.rate_hz,
            outputs={n: TensorSpec((1, "T", w)) for n, w in step.outputs.items()},
            state=tuple(StateSpec(n, tuple(s.shape)) for n, s in step.state.items()),
            warmup_frames=step.warmup_frames,
            increment_window_frames=model.window_frames if kind is ModelKind.DPI_LSTM else None,
            increment_form=(IncrementForm.RESIDUAL if model.residual else IncrementForm.ABSOLUTE) if kind is ModelKind.DPI_LSTM else None,
            chunk_sizes=tuple(sorted(chunks)),
            receptive_field_frames=_receptive_field_frames(step, model, checkpoint),
            input_conventions=InputConventions(rest_calibration, checkpoint.inputs.rest_window_s),
            source_checkpoint=_source(Path(model_path), out, checkpoint, model),
            exported_with={"torch": torch.__version__, "onnx": onnx.__version__, "onnxruntime": onnxruntime.__version__,
                           "opset": ONNX_OPSET, "python": platform.python_version()},
            files=files,
            deploy_gate=gate,
            pipeline=pipeline,
            learned=learned,
        )
        manifest.write(staging)
    # after the swap: the golden vectors are computed from the directory as the runtime will open it
    _say("writing the golden vectors (the module's outputs on simulated frames, for imuedge verify)")
    write_golden_vectors(out, model_path)
    if str(checkpoint.git_commit or "").endswith("+dirty"):  # said where it is read, and on the card
        print(f"imuedge export: {model_path} was trained from a checkout with uncommitted changes ({checkpoint.git_commit}): "
              "its code is not a commit; retrain from a clean checkout before shipping it", file=sys.stderr)
    write_model_card(out)
    return read_manifest(out / MANIFEST_FILE)
