"""The step part of ``imuedge bench``: latency of every shipped model's step, measured side by side.

Per model (``models/*/onnx``): per-frame step latency p50/p99/max in PyTorch eager (1 thread), ONNX float
and int8 at T = 1 and chunked (per frame = per call / T), and the onnxruntime floor — a graph with the same
inputs and outputs and no arithmetic; file sizes, parameters, MACs per frame. The end-to-end part (node and
runtime in real time) is ``imuedge.live_bench``.
"""

from __future__ import annotations

import os
import platform
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.call_timing import time_calls
from imuedge.core.manifest import FileRole, ModelForm, ModelKind
from imuedge.core.model_directory import open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import StatefulStep
from imuedge.export.floor_model import write_floor_model
from imuedge.export.onnx_cost import macs_per_call, parameter_count

STEP_CORE, NODE_CORE = 1, 0


def pin_to_core(core: int) -> None:
    if hasattr(os, "sched_setaffinity") and core < os.cpu_count():
        os.sched_setaffinity(0, {core})


def _stats_us(seconds: np.ndarray, frames_per_call: int) -> dict[str, float]:
    us = seconds * 1e6 / frames_per_call
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()),
            "frames_per_call": frames_per_call}


def _onnx_stepper(path, directory, chunk: int, session=None):
    step = StatefulStep(session or open_session(path), directory.manifest, chunk)
    step.frames[:] = np.random.default_rng(0).normal(size=step.frames.shape)
    return step.run


def _session_run_stepper(path, directory):
    """The step as it was before IOBinding: ``session.run`` with a feed dict, the state rebound from its results."""
    session = open_session(path)
    manifest = directory.manifest
    feed = {"imu": np.random.default_rng(0).normal(size=(1, 1, 6)).astype(np.float32), **manifest.initial_state()}
    n_out, names = len(manifest.output_names), list(manifest.initial_state())

    def call():
        result = session.run(None, feed)
        for name, value in zip(names, result[n_out:]):
            feed[name] = value
    return call


# onnxruntime session settings measured against open_session's (ORT_ENABLE_ALL, no CPU arena, one thread each)
SESSION_VARIANTS = {
    "graph_basic": lambda o, ort: setattr(o, "graph_optimization_level", ort.GraphOptimizationLevel.ORT_ENABLE_BASIC),
    "graph_extended": lambda o, ort: setattr(o, "graph_optimization_level", ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED),
    "cpu_arena_on": lambda o, ort: setattr(o, "enable_cpu_mem_arena", True),
    "no_mem_pattern": lambda o, ort: setattr(o, "enable_mem_pattern", False),
    "denormal_as_zero": lambda o, ort: o.add_session_config_entry("session.set_denormal_as_zero", "1"),
    "no_spinning": lambda o, ort: o.add_session_config_entry("session.intra_op.allow_spinning", "0"),
}


def _session_with(path, variant: str):
    return open_session(path, SESSION_VARIANTS[variant])


def bench_session_options(models_dir: Path, calls: int, models=("dpi_lstm_stateful_sim_uav", "ugdn_sim_auv")) -> dict:
    """p50 µs of the float T = 1 step under each session setting, interleaved with the default in one run."""
    out: dict[str, dict[str, float]] = {}
    for name in models:
        if not (models_dir / name / "onnx" / "manifest.json").is_file():  # a --models folder of the user's own
            continue
        directory = open_model_directory(models_dir / name / "onnx")
        path = directory.step_file(1)
        row = {"default": float(np.percentile(time_calls(_onnx_stepper(path, directory, 1), calls), 50) * 1e6)}
        for variant in SESSION_VARIANTS:
            stepper = _onnx_stepper(path, directory, 1, session=_session_with(path, variant))
            row[variant] = float(np.percentile(time_calls(stepper, calls), 50) * 1e6)
        row["default_again"] = float(np.percentile(time_calls(_onnx_stepper(path, directory, 1), calls), 50) * 1e6)
        out[name] = row
    return out


def _torch_stepper(model, checkpoint):
    import torch

    torch.set_num_threads(1)
    x = torch.randn(1, 1, 6)
    if not hasattr(model, "step") and checkpoint["kind"] != ModelKind.DPI_LSTM:
        # a class of the model contract has only its whole-sequence forward: one frame of it is the eager cost
        def call():
            with torch.no_grad():
                model(x)
        return call
    if checkpoint["kind"] != ModelKind.DPI_LSTM:
        state = [model.initial_state(1)]

        def call():
            with torch.no_grad():
                _, state[0] = model.step(x, state[0])
        return call
    if checkpoint["form"] == ModelForm.STATEFUL:
        hc = [model.initial_state(1)]

        def call():
            with torch.no_grad():
                *_, hc[0] = model.forward_sequence(x, hc[0])
        return call
    window = torch.randn(1, model.window_frames, 6)

    def call():
        with torch.no_grad():
            model.forward_window(window)
    return call


def bench_model(model_root: Path, calls: int) -> dict[str, Any]:
    from imuedge.export.parity import source_model

    directory = open_model_directory(model_root / "onnx")
    model, checkpoint = source_model(directory, model_root)
    import json

    from imuedge.export.model_card import what_it_ships

    manifest = json.loads((directory.path / "manifest.json").read_text())
    # the step's own kind (an identity directory is a gyro_calibration step, whatever its checkpoint's family)
    result: dict[str, Any] = {"model_kind": directory.manifest.model_kind.value, "checkpoint_kind": checkpoint["kind"],
                              "ships": what_it_ships(manifest), "form": directory.manifest.form.value,
                              "sample_rate_hz": directory.sample_rate_hz, "variants": {}}
    variants = result["variants"]
    variants["pytorch_eager_T1"] = _stats_us(time_calls(_torch_stepper(model.eval(), checkpoint), max(200, calls // 5)), 1)
    with tempfile.TemporaryDirectory() as tmp:
        for name, entry in directory.manifest.files.items():
            role = {FileRole.STREAMING_STEP: "onnx_float", FileRole.STREAMING_STEP_INT8: "onnx_int8"}.get(entry.role)
            if role is None:
                continue
            chunk = entry.chunk_frames
            label = f"{role}_T{chunk}"
            variants[label] = _stats_us(time_calls(_onnx_stepper(directory.path / name, directory, chunk), calls), chunk)
            variants[label].update({"file_bytes": (directory.path / name).stat().st_size})
            if chunk == 1:
                idle = 1.0 / directory.sample_rate_hz
                path = directory.path / name
                variants[f"{label}_after_idle"] = _stats_us(
                    time_calls(_onnx_stepper(path, directory, 1), max(200, calls // 5), idle_s=idle), 1)
                variants[f"{label}_after_busy_idle"] = _stats_us(
                    time_calls(_onnx_stepper(path, directory, 1), max(200, calls // 5), idle_s=idle, spin=True), 1)
                if role == "onnx_float":
                    variants[f"{label}_session_run"] = _stats_us(time_calls(_session_run_stepper(path, directory), calls), 1)
            if role == "onnx_float":
                floor = Path(tmp) / f"floor_T{chunk}.onnx"
                write_floor_model(directory.manifest, chunk, floor)
                variants[f"onnx_floor_T{chunk}"] = _stats_us(time_calls(_onnx_stepper(floor, directory, chunk), calls), chunk)
    step_file = directory.step_file(1)
    result["parameters"] = parameter_count(step_file)
    result["macs_per_frame"] = macs_per_call(step_file)
    v = {k: x["p50_us"] for k, x in variants.items()}
    result["ratios_p50"] = {"eager_over_onnx_float_T1": v["pytorch_eager_T1"] / v["onnx_float_T1"],
                            "onnx_float_T1_over_floor_T1": v["onnx_float_T1"] / v["onnx_floor_T1"]}
    if "onnx_int8_T1" in v:
        result["ratios_p50"]["int8_over_float_T1"] = v["onnx_int8_T1"] / v["onnx_float_T1"]
    result["ratios_p50"]["after_idle_over_back_to_back"] = v["onnx_float_T1_after_idle"] / v["onnx_float_T1"]
    result["ratios_p50"]["after_busy_idle_over_back_to_back"] = v["onnx_float_T1_after_busy_idle"] / v["onnx_float_T1"]
    result["ratios_p50"]["session_run_over_iobinding"] = v["onnx_float_T1_session_run"] / v["onnx_float_T1"]
    return result


def bench_models(models_dir: str | Path = "models", calls: int = 5000, progress=print) -> dict[str, Any]:
    """Step latency of every model directory under ``models_dir`` (``*/onnx``), on a pinned core."""
    pin_to_core(STEP_CORE)
    import onnxruntime

    result: dict[str, Any] = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                                          "python": platform.python_version(), "pinned_core": STEP_CORE,
                                          "onnxruntime": onnxruntime.__version__}, "models": {}}
    for root in sorted(p.parent.parent for p in Path(models_dir).glob("*/onnx/manifest.json")):
        progress(f"bench step: {root.name}")
        result["models"][root.name] = bench_model(root, calls)
    progress("bench step: onnxruntime session settings")
    result["session_options_p50_us"] = bench_session_options(Path(models_dir), calls)
    window, stateful = result["models"].get("dpi_lstm_window_sim_uav"), result["models"].get("dpi_lstm_stateful_sim_uav")
    if window and stateful:
        result["dpi_window_over_stateful_per_output_p50"] = (window["variants"]["onnx_float_T1"]["p50_us"]
                                                             / stateful["variants"]["onnx_float_T1"]["p50_us"])
    return result
