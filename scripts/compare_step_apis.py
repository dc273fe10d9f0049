"""The T = 1 model step through onnxruntime's C API (the compiled path's) against Python's IOBinding (the
reference), on this machine: for every model directory given, float and int8, the same random frames through
both with the state carried — whether every output is the same bits, and each API's µs a step back to back.
Exit status 1 if any step differs. The aarch64 CI stage runs it in the arm64 root with the bundle's library.

    python scripts/compare_step_apis.py models/*/onnx [--steps 2000] [--timing-rounds 3]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from imuedge.core.model_directory import open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import StatefulStep
from imuedge.runtime.native.library import load_library
from imuedge.runtime.native.ort_step import NativeStatefulStep, onnxruntime_c_library


def _us_per_step(step, steps: int) -> float:
    started = time.perf_counter()
    for _ in range(steps):
        step.run()
    return (time.perf_counter() - started) / steps * 1e6


def compare(lib, model: str, precision: str, steps: int, timing_rounds: int) -> bool:
    directory = open_model_directory(model)
    path = directory.step_file(1, precision)
    reference = StatefulStep(open_session(path), directory.manifest, 1, str(path))
    native = NativeStatefulStep(lib, path, open_session(path), directory.manifest, 1, str(path))
    frames = np.random.default_rng(11).normal(0.0, [0.5, 0.5, 0.5, 3.0, 3.0, 9.8], size=(steps, 6)).astype(np.float32)
    differing = 0
    for frame in frames:
        for expected, got in zip(reference.run(frame[None, None]), native.run(frame[None, None])):
            differing += not np.array_equal(expected, got)
    timings = {name: [] for name in ("IOBinding", "C API")}
    for _ in range(timing_rounds):  # interleaved, so drift on a shared machine falls on both
        timings["IOBinding"].append(_us_per_step(reference, steps))
        timings["C API"].append(_us_per_step(native, steps))
    io, c = (min(v) for v in timings.values())
    print(f"{model} {precision}: {steps} steps, {'same bits' if not differing else f'{differing} outputs DIFFER'}; "
          f"back to back IOBinding {io:.1f} µs, C API {c:.1f} µs ({c / io:.2f}×)")
    native.close()
    return differing == 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--timing-rounds", type=int, default=3, help="rounds of each API timed, interleaved; the best counts")
    args = parser.parse_args(argv)
    lib, where = load_library()
    runtime, runtime_where = onnxruntime_c_library()
    if lib is None or runtime is None:
        print(f"no C step here: {where if lib is None else runtime_where}", file=sys.stderr)
        return 1
    print(f"compiled library {where}; onnxruntime C library {runtime_where}")
    ok = True
    for model in args.models:
        manifest = open_model_directory(model).manifest
        for precision in ("float", "int8"):
            if manifest.step_file_name(precision, 1) is not None:
                ok &= compare(lib, model, precision, args.steps, args.timing_rounds)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
