"""``imuedge bench``: latency of every shipped model's step and of the runtime end to end, measured side by side.

Per model (``models/*/onnx``): per-frame step latency p50/p99/max in PyTorch eager (1 thread), ONNX float
and int8 at T = 1 and chunked (per frame = per call / T), and the onnxruntime floor — a graph with the same
inputs and outputs and no arithmetic; file sizes, parameters, MACs per frame. End to end: the firmware node
(one process) streams a simulated dive or flight over slcan on a pty in real time, ``imuedge run`` (another
process, pinned to one core) runs it; its frame-to-output latency, deadline misses, lost samples, CPU and peak
RSS come from its own recording and ``wait4``.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.export.floor_model import write_floor_model
from imuedge.export.onnx_cost import macs_per_call, parameter_count
from imuedge.runtime.model_directory import open_model_directory, open_session

STEP_CORE, NODE_CORE = 1, 0


def pin_to_core(core: int) -> None:
    if hasattr(os, "sched_setaffinity") and core < os.cpu_count():
        os.sched_setaffinity(0, {core})


def _stats_us(seconds: np.ndarray, frames_per_call: int) -> dict[str, float]:
    us = seconds * 1e6 / frames_per_call
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()),
            "frames_per_call": frames_per_call}


def _time_calls(call, n: int, warmup: int = 50, idle_s: float = 0.0) -> np.ndarray:
    """Seconds per call; with ``idle_s`` the thread sleeps that long before each call, as the runtime does
    between frames (caches and the core go cold: on this VM a step after 2 ms idle costs 3–6× more)."""
    for _ in range(warmup):
        call()
    out = np.empty(n)
    for i in range(n):
        if idle_s:
            time.sleep(idle_s)
        t = time.perf_counter()
        call()
        out[i] = time.perf_counter() - t
    return out


def _onnx_stepper(path, directory, chunk: int):
    session = open_session(path)
    state = directory.initial_state()
    names = list(state)
    n_out = len(directory.manifest["outputs"])
    rng = np.random.default_rng(0)
    feed = {"imu": rng.normal(size=(1, chunk, 6)).astype(np.float32), **state}

    def call():
        result = session.run(None, feed)
        for name, value in zip(names, result[n_out:]):
            feed[name] = value
    return call


def _torch_stepper(model, checkpoint):
    import torch

    torch.set_num_threads(1)
    x = torch.randn(1, 1, 6)
    if checkpoint["kind"] != "dpi_lstm":
        state = [model.initial_state(1)]

        def call():
            with torch.no_grad():
                _, state[0] = model.step(x, state[0])
        return call
    if checkpoint["form"] == "stateful":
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
    from imuedge.train.checkpoint import load_model

    directory = open_model_directory(model_root / "onnx")
    model, checkpoint = load_model(model_root)
    result: dict[str, Any] = {"model_kind": checkpoint["kind"], "form": directory.manifest["form"],
                              "sample_rate_hz": directory.sample_rate_hz, "variants": {}}
    variants = result["variants"]
    variants["pytorch_eager_T1"] = _stats_us(_time_calls(_torch_stepper(model.eval(), checkpoint), max(200, calls // 5)), 1)
    with tempfile.TemporaryDirectory() as tmp:
        for name, entry in directory.manifest["files"].items():
            role = {"streaming_step": "onnx_float", "streaming_step_int8": "onnx_int8"}.get(entry["role"])
            if role is None:
                continue
            chunk = entry["chunk_frames"]
            label = f"{role}_T{chunk}"
            variants[label] = _stats_us(_time_calls(_onnx_stepper(directory.path / name, directory, chunk), calls), chunk)
            variants[label].update({"file_bytes": (directory.path / name).stat().st_size})
            if chunk == 1:
                idle = 1.0 / directory.sample_rate_hz
                variants[f"{label}_after_idle"] = _stats_us(
                    _time_calls(_onnx_stepper(directory.path / name, directory, 1), max(200, calls // 5), idle_s=idle), 1)
            if role == "onnx_float":
                floor = Path(tmp) / f"floor_T{chunk}.onnx"
                write_floor_model(directory.manifest, chunk, floor)
                variants[f"onnx_floor_T{chunk}"] = _stats_us(_time_calls(_onnx_stepper(floor, directory, chunk), calls), chunk)
    step_file = directory.path / "model.onnx"
    result["parameters"] = parameter_count(step_file)
    result["macs_per_frame"] = macs_per_call(step_file)
    v = {k: x["p50_us"] for k, x in variants.items()}
    result["ratios_p50"] = {"eager_over_onnx_float_T1": v["pytorch_eager_T1"] / v["onnx_float_T1"],
                            "onnx_float_T1_over_floor_T1": v["onnx_float_T1"] / v["onnx_floor_T1"]}
    if "onnx_int8_T1" in v:
        result["ratios_p50"]["int8_over_float_T1"] = v["onnx_int8_T1"] / v["onnx_float_T1"]
    return result


def bench_runtime(model_dir: Path, preset: str, minutes: float, work: Path) -> dict[str, Any]:
    """Node → slcan pty → ``imuedge run`` in real time; latency, losses, CPU and RSS of the runtime process."""
    from imuedge.live_session import stream_into_runtime

    run = stream_into_runtime(model_dir, ["--preset", preset, "--minutes", str(minutes)], work, preset,
                              node_core=NODE_CORE, runtime_core=STEP_CORE)  # no recording: figures from the summary
    summary = run["runtime"]
    health = summary["health"]
    return {"preset": preset, "model": str(model_dir), "minutes_of_frames": minutes, "samples": health["samples_ok"],
            "latency_us": summary["latency_us"],
            "deadline_miss": health["deadline_miss"], "lost_samples": health["lost_samples"],
            "total_faults_excluding_end_stale": health["total_faults"] - health["stale"],
            "cpu_percent_of_one_core": summary["loop_cpu_percent_of_one_core"],
            "cpu_percent_including_startup": run["cpu_percent_including_startup"],
            "peak_rss_mb": summary["peak_rss_mb"], "torch_loaded": summary.get("torch_loaded"),
            "note": "CPU % over the loop (from the first read to the last, the rest-calibration catch-up included); "
                    "peak RSS is the runtime process's VmHWM"}


def run_bench(models_dir: str | Path = "models", calls: int = 5000, runtime_minutes: float = 10.0,
              progress=print) -> dict[str, Any]:
    pin_to_core(STEP_CORE)
    models_dir = Path(models_dir)
    result: dict[str, Any] = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                                          "python": platform.python_version(), "pinned_core": STEP_CORE}, "models": {}}
    import onnxruntime

    result["machine"]["onnxruntime"] = onnxruntime.__version__
    for root in sorted(p.parent.parent for p in models_dir.glob("*/onnx/manifest.json")):
        progress(f"bench step: {root.name}")
        result["models"][root.name] = bench_model(root, calls)
    window, stateful = result["models"].get("dpi_lstm_window_sim_uav"), result["models"].get("dpi_lstm_stateful_sim_uav")
    if window and stateful:
        result["dpi_window_over_stateful_per_output_p50"] = (window["variants"]["onnx_float_T1"]["p50_us"]
                                                             / stateful["variants"]["onnx_float_T1"]["p50_us"])
    if runtime_minutes > 0:
        with tempfile.TemporaryDirectory() as tmp:
            result["runtime"] = {}
            for preset, model in (("auv", "ugdn_sim_auv"), ("uav", "dpi_lstm_stateful_sim_uav")):
                progress(f"bench runtime: {preset} ({runtime_minutes:g} min of frames in real time)")
                result["runtime"][preset] = bench_runtime(models_dir / model / "onnx", preset, runtime_minutes, Path(tmp))
    return result


def format_bench(result: dict[str, Any]) -> str:
    lines = [f"machine: {result['machine']}", "", "per-frame step latency, µs (p50 / p99 / max)"]
    for name, m in result["models"].items():
        lines.append(f"{name} ({m['model_kind']}, {m['form']}, {m['parameters']:,} parameters, {m['macs_per_frame']:,} MACs/frame)")
        for label, v in m["variants"].items():
            size = f"  {v['file_bytes'] / 1024:.0f} kB" if "file_bytes" in v else ""
            lines.append(f"  {label:20s} {v['p50_us']:8.1f} {v['p99_us']:8.1f} {v['max_us']:8.1f}{size}")
        lines.append("  ratios (p50): " + ", ".join(f"{k} {x:.2f}" for k, x in m["ratios_p50"].items()))
    if "dpi_window_over_stateful_per_output_p50" in result:
        lines.append(f"DPI-LSTM window / stateful per output (p50, ONNX float T1): {result['dpi_window_over_stateful_per_output_p50']:.1f}x")
    for preset, r in result.get("runtime", {}).items():
        lat = r["latency_us"]
        lines.append(f"runtime {preset}: {r['samples']:,} samples, latency p50 {lat['p50']:.0f} p99 {lat['p99']:.0f} max {lat['max']:.0f} µs, "
                     f"deadline misses {r['deadline_miss']}, lost {r['lost_samples']}, CPU {r['cpu_percent_of_one_core']:.1f} % of a core, "
                     f"peak RSS {r['peak_rss_mb']:.0f} MB, torch loaded: {r['torch_loaded']}")
    return "\n".join(lines)
