"""``imuedge quantize``: add an int8 twin of every streaming step to a model directory, with parity figures and
the precision the runtime should use by default.

Which node kinds become int8 is measured, not fixed per model kind (``export/int8_selection.py``): every set of
the quantizable kinds the graph holds is quantized from onnxruntime's pre-processed graph, timed at T = 1
beside the float step and scored by the downstream metric on the test frames; the manifest's
``precision_choice`` records the candidates, the choice and why. Static QDQ ranges are calibrated by streaming
real recordings through the float step with the state carried, so the buffers and hidden states the layers see
are realistic. State tensors stay float: the Concat/Slice that carry shift buffers and the LSTM's h/c are not
quantized, so no state round-trips through int8 on every frame.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx

from imuedge.core.atomic_files import replacing_directory
from imuedge.core.errors import ModelError
from imuedge.core.golden_file import read_golden
from imuedge.core.manifest import FileEntry, FileRole
from imuedge.core.model_directory import ModelDirectory, open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.progress import Progress
from imuedge.core.recording import Recording
from imuedge.core.stateful_step import stream_through
from imuedge.export.golden_vectors import golden_errors, int8_bounds, outside_bound, renew_int8_tolerances
from imuedge.export.int8_selection import (
    Candidate,
    candidate_op_sets,
    choose,
    describe,
    float_only_kinds,
    preprocessed,
    quantize_step,
    score_candidates,
)
from imuedge.export.model_card import write_model_card
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.training_data import ModelInput, model_input

_CALIBRATION_EVERY_FRAMES = 10  # keep one streamed feed in ten frames as a calibration sample


def int8_file_name(float_name: str) -> str:
    return float_name.replace(".onnx", ".int8.onnx")


def prepared_recordings(directory: ModelDirectory, data: str | Path, max_frames: int | None, split: str | None = None
                        ) -> list[tuple[Recording, ModelInput]]:
    """(recording, its model input) under ``data``, prepared as the model expects (its input conventions), cut so
    that they hold ``max_frames`` in all (None: whole).

    With ``split`` ("train"/"test"), only the source checkpoint's recordings of that split are used
    where ``data`` holds any of them (a single file is used as it is)."""
    conv = directory.manifest.input_conventions
    recordings = list(iter_recordings(data))
    names = set(directory.manifest.source_checkpoint.split.get(split, [])) if split else set()
    if names & {r.name for r in recordings}:
        recordings = [r for r in recordings if r.name in names]
    prepared, total = [], 0
    for r in recordings:
        if abs(r.rate_hz - directory.sample_rate_hz) > 0.01 * directory.sample_rate_hz:
            raise ModelError(f"{r.name}: {r.rate_hz:g} Hz, the model runs at {directory.sample_rate_hz:g} Hz")
        head = r if max_frames is None else r.head(max_frames - total)
        prepared.append((head, model_input(head, conv.rest_calibration, conv.rest_window_s)))
        total += head.n_samples
        if max_frames is not None and total >= max_frames:
            break
    return prepared


def model_inputs(directory: ModelDirectory, data: str | Path, max_frames: int | None, split: str | None = None) -> list[np.ndarray]:
    """The model inputs of ``prepared_recordings``, float32 (N, 6)."""
    return [given.imu.astype(np.float32) for _, given in prepared_recordings(directory, data, max_frames, split)]


def output_errors(test: dict[str, np.ndarray], reference: dict[str, np.ndarray], first_frame: int) -> dict[str, dict]:
    """{output: {max_abs, rms}} over frames from ``first_frame`` on."""
    errors = {}
    for name, ref in reference.items():
        diff = test[name][first_frame:].astype(np.float64) - ref[first_frame:len(test[name])]
        errors[name] = {"max_abs": float(np.max(np.abs(diff))), "rms": float(np.sqrt(np.mean(diff**2)))}
    return errors


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {n: np.concatenate([p[n] for p in parts]) for n in parts[0]}


def _metric_of(directory: ModelDirectory, tests: list[tuple[Recording, ModelInput]]):
    """(metric name, file → mean downstream metric over ``tests`` streamed through that T = 1 step file)."""
    from imuedge.export.parity import downstream_metric, downstream_metric_name

    manifest = directory.manifest

    def metric(path: Path) -> float:
        session = open_session(path)
        values = []
        for recording, given in tests:
            outputs = stream_through(session, manifest, given.imu.astype(np.float32), 1).outputs
            values.append(downstream_metric(manifest.is_dpi, manifest.increment_window_frames, recording, given, outputs))
        return float(np.mean(values))
    return downstream_metric_name(manifest.is_dpi), metric


def quantize_model_dir(model_dir: str | Path, calibration_data: str | Path, test_data: str | Path,
                       calibration_frames: int = 20_000, test_frames: int = 20_000, report=print,
                       int8_tolerance: float | None = None) -> dict[str, FileEntry]:
    """``int8_tolerance``: the quality bound each int8 step is held to on the golden frames (in the outputs' units;
    default ``golden_vectors.int8_bounds``)."""
    directory = open_model_directory(model_dir)
    manifest = directory.manifest
    if int8_tolerance is not None and not int8_tolerance > 0:
        raise ModelError(f"--int8-tolerance-rad-s {int8_tolerance}: expected a bound > 0")
    for kind, why in float_only_kinds(directory.step_file(1)).items():
        report(f"{kind}: float only in every int8 file ({why})")
    # Calibration feeds are spread over *every* training recording, streamed whole with the state carried: static
    # ranges taken from the first frames only (one slow trial) clipped on faster motion (0.047 rad/s on BROAD).
    calibration = model_inputs(directory, calibration_data, None, "train")
    total_frames = sum(len(x) for x in calibration)
    keep_every = max(_CALIBRATION_EVERY_FRAMES, total_frames // max(1, calibration_frames // _CALIBRATION_EVERY_FRAMES))
    tests = prepared_recordings(directory, test_data, test_frames, "test")
    test_inputs = [given.imu.astype(np.float32) for _, given in tests]
    feeds_by_chunk: dict[int, list[dict]] = {}

    def feeds_for(chunk: int, static_ops) -> list[dict]:
        # dynamic quantization needs no ranges: with no static ops there is nothing to calibrate (streaming the
        # window DPI-LSTM's 810k training frames for nothing took 10 minutes per step file)
        if not static_ops:
            return []
        if chunk not in feeds_by_chunk:
            session = open_session(directory.step_file(chunk))
            feeds_by_chunk[chunk] = [f for x in calibration for f in stream_through(session, manifest, x, chunk, keep_every).feeds]
        return feeds_by_chunk[chunk]

    # the int8 files and the new manifest are written to a copy of the directory swapped in whole: a failure
    # half-way leaves the directory as it was (before, int8 files written ahead of the manifest made it unreadable)
    with tempfile.TemporaryDirectory() as scratch, replacing_directory(directory.path, keep_existing_files=True) as staging:
        work = Path(scratch)
        sources = {chunk: preprocessed(directory.step_file(chunk), work) for chunk in manifest.chunk_sizes}
        op_sets = candidate_op_sets(directory.step_file(1))
        candidates = []
        with Progress("quantize: int8 candidates built", total=len(op_sets)) as progress:
            for i, (static, dynamic) in enumerate(op_sets):
                candidates.append(Candidate(static, dynamic, quantize_step(sources[1], work / f"candidate{i}.onnx",
                                                                           feeds_for(1, static), static, dynamic)))
                progress.advance("+".join((*static, *dynamic)) or "nothing quantized")
        metric_name, metric_of = _metric_of(directory, tests)
        print(f"quantize: timing and scoring {len(candidates)} candidates against float", file=sys.stderr, flush=True)
        float_us, float_metric = score_candidates(directory, directory.step_file(1), candidates, metric_of)
        golden = read_golden(directory)
        bounds = int8_bounds(golden[1], int8_tolerance if int8_tolerance is not None else
                             ((golden[2].get("int8_bound") or {}).get("given"))) if golden else None
        for c in candidates:  # a node set outside the quality bound does not qualify, however fast
            c.within_bound = golden is None or not outside_bound(golden_errors(c.path, manifest, golden[0], golden[1], 1), bounds)
        chosen, choice = choose(float_us, float_metric, metric_name, candidates)
        for line in describe(choice):
            report(line)
        added = {}
        for chunk in manifest.chunk_sizes:
            print(f"quantize: writing and checking the int8 step of T = {chunk}", file=sys.stderr, flush=True)
            float_path = directory.step_file(chunk)
            # nothing quantized: the float file itself (the pre-processed graph carries its shapes, twice the size)
            int8_path = quantize_step(sources[chunk] if chosen.static_ops or chosen.dynamic_ops else float_path,
                                      staging / int8_file_name(float_path.name), feeds_for(chunk, chosen.static_ops),
                                      chosen.static_ops, chosen.dynamic_ops)
            onnx.checker.check_model(str(int8_path), full_check=True)
            if golden is not None:  # checked before the swap: a file outside the bound never enters the directory
                outside = outside_bound(golden_errors(int8_path, manifest, golden[0], golden[1], chunk), bounds)
                if outside:
                    o, e = next(iter(outside.items()))
                    raise ModelError(f"{int8_path.name}: {o} is {e:.3g} off PyTorch float on the golden frames, outside the "
                                     f"int8 quality bound {bounds[o]:.3g}; the directory is left as it was")
            float_session, int8_session = open_session(float_path), open_session(int8_path)
            reference = _concat([stream_through(float_session, manifest, x, chunk).outputs for x in test_inputs])
            quantized = _concat([stream_through(int8_session, manifest, x, chunk).outputs for x in test_inputs])
            added[int8_path.name] = FileEntry(
                FileRole.STREAMING_STEP_INT8, chunk_frames=chunk, quantized_from=float_path.name,
                note="quantized from onnxruntime's pre-processed graph (quant_pre_process)",
                static_qdq_ops=chosen.static_ops, dynamic_ops=chosen.dynamic_ops,
                size_ratio_vs_float=int8_path.stat().st_size / float_path.stat().st_size,
                parity_vs_float={"frames": int(len(next(iter(reference.values()))) - manifest.warmup_frames),
                                 "outputs": output_errors(quantized, reference, manifest.warmup_frames),
                                 "calibration_data": str(calibration_data), "calibration_frames": calibration_frames,
                                 "calibration_spread_over_frames": total_frames,
                                 "test_data": str(test_data)})
        dataclasses.replace(manifest.with_files(added), precision_choice=choice).write(staging)
    renew_int8_tolerances(directory.path, int8_tolerance)  # each int8 file held to the quality bound on the golden frames
    write_model_card(directory.path)  # its precision line is the new choice
    return added
