"""Where a T = 1 step's time goes inside onnxruntime: its own profiler (``SessionOptions.enable_profiling``) over
back-to-back steps on IOBinding (``core/stateful_step.py``, as the runtime steps), kernel time summed by operator
type, beside the whole call and the floor (the same inputs and outputs, no arithmetic). What is left between the
kernels and the call is the session's own per-call cost; what fewer nodes could save is bounded by the non-LSTM
kernels plus their share of that.

Usage: python scripts/step_node_profile.py models/NAME/onnx [STEPS]
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from imuedge.core.call_timing import time_calls
from imuedge.core.model_directory import open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import StatefulStep
from imuedge.export.floor_model import write_floor_model


def timed_calls_us(step: StatefulStep, calls: int) -> float:
    return float(np.mean(time_calls(step.run, calls, warmup=200)) * 1e6)


def main() -> None:
    model = Path(sys.argv[1])
    calls = int(sys.argv[2]) if len(sys.argv) > 2 else 3000
    directory = open_model_directory(model)
    plain_us = timed_calls_us(StatefulStep(open_session(directory.step_file(1)), directory.manifest), calls)
    with tempfile.TemporaryDirectory() as tmp:
        def profiled(options, _ort):
            options.enable_profiling = True
            options.profile_file_prefix = str(Path(tmp) / "step")

        session = open_session(directory.step_file(1), profiled)
        step = StatefulStep(session, directory.manifest)
        profiled_us = timed_calls_us(step, calls)
        events = json.loads(Path(session.end_profiling()).read_text())
    by_op: dict[str, float] = defaultdict(float)
    runs = 0
    for e in events:
        if e.get("cat") == "Session" and e.get("name") == "model_run":
            runs += 1
        elif e.get("cat") == "Node" and e.get("name", "").endswith("_kernel_time"):
            by_op[e["args"]["op_name"]] += e["dur"]
    per_run = {op: us / runs for op, us in sorted(by_op.items(), key=lambda kv: -kv[1])}
    kernels = sum(per_run.values())
    nodes = sum(1 for e in events if e.get("cat") == "Node" and e.get("name", "").endswith("_kernel_time")) / runs
    with tempfile.TemporaryDirectory() as tmp:  # the bench's floor graph, stepped the same way
        write_floor_model(directory.manifest, 1, Path(tmp) / "floor.onnx")
        floor_us = timed_calls_us(StatefulStep(open_session(Path(tmp) / "floor.onnx"), directory.manifest), calls)
    print(f"{model}: {nodes:.0f} nodes run per step (after onnxruntime's graph optimisation)")
    print(f"  whole call, mean {plain_us:.1f} µs (profiling on: {profiled_us:.1f}); floor {floor_us:.1f} µs")
    print(f"  kernels {kernels:.1f} µs per step: " + ", ".join(f"{op} {us:.1f}" for op, us in per_run.items()))
    heavy = per_run.get("LSTM", 0.0) + per_run.get("Conv", 0.0)
    print(f"  LSTM + Conv kernels {heavy:.1f} µs; every other kernel {kernels - heavy:.1f} µs; "
          f"call minus kernels {profiled_us - kernels:.1f} µs")

if __name__ == "__main__":
    main()
