"""Why the model step costs more in the loop than back to back: the T = 1 step (the compiled path's, through
onnxruntime's C API) timed right after each thing the loop does between two steps — nothing (back to back), the
Python work of a sample (about 60 µs of small numpy and float operations), a pass over 4 MB of other data (the
data caches flushed), sleeping 0.1, 0.5 or 2 ms (what the loop does between frames: at 500 Hz it sleeps ~1.7 ms),
sleeping 2 ms and then the Python work (the loop's case), spinning 2 ms instead of sleeping (busy-poll), sleeping
10 ms (a 100 Hz loop's wait), and sleeping with a warm-up step 0.3 ms before the frame (``realtime.warm_step_us``).
Median and 90th percentile of each, and the median's ratio to back to back. Pinned to one core.

    python scripts/step_warmth.py [--model models/dpi_lstm_stateful_sim_uav/onnx] [--precision auto] [--steps 1500]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from imuedge.core.model_directory import open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.runtime.native.library import load_library
from imuedge.runtime.native.ort_step import NativeStatefulStep

_scratch = np.zeros(4 << 20, np.uint8)
_small, _quat = np.zeros(3), np.zeros(4)


def _python_work() -> None:
    """About what a sample's Python costs around the step: small array copies, float conversions, list building."""
    for _ in range(12):
        _small[:] = _quat[:3]
        np.subtract(_small, 1.0, out=_small)
        float(_small[0])
        _quat.tolist()
        sum([1.0, 2.0, 3.0])
        bool(np.isfinite(_small).all())


_warm_us: list[float] = []  # what each warm-up step cost (the "warm step" cases)


def _sleep_then_warm(period_s: float, lead_s: float, step) -> None:
    """Asleep for most of a period, then the step once on the same input (its result discarded, as the compiled
    loop's ``realtime.warm_step_us`` does), then asleep until the frame."""
    time.sleep(period_s - lead_s)
    started = time.perf_counter_ns()
    step.run()
    _warm_us.append((time.perf_counter_ns() - started) / 1e3)
    time.sleep(lead_s)


def _spin(seconds: float) -> None:
    until = time.perf_counter() + seconds
    while time.perf_counter() < until:
        pass


BETWEEN = {
    "back to back": lambda: None,
    "Python work": _python_work,
    "4 MB of other data": lambda: _scratch.fill(1),
    "sleep 0.1 ms": lambda: time.sleep(0.0001),
    "sleep 0.5 ms": lambda: time.sleep(0.0005),
    "sleep 2 ms": lambda: time.sleep(0.002),
    "sleep 2 ms + Python work": lambda: (time.sleep(0.002), _python_work()),
    "spin 2 ms": lambda: _spin(0.002),
    "sleep 10 ms": lambda: time.sleep(0.010),
    "sleep 10 ms + Python work": lambda: (time.sleep(0.010), _python_work()),
}
WARM_CASES = {  # name: (period, lead): a warm-up step this long before the frame
    "sleep 10 ms, warm step 0.3 ms before": (0.010, 0.0003),
    "sleep 2 ms, warm step 0.3 ms before": (0.002, 0.0003),
}


def _timed(step, between, steps: int) -> np.ndarray:
    took = np.empty(steps)
    for k in range(steps):
        between()
        started = time.perf_counter_ns()
        step.run()
        took[k] = (time.perf_counter_ns() - started) / 1e3
    return took


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="models/dpi_lstm_stateful_sim_uav/onnx")
    parser.add_argument("--precision", default="auto", help="float, int8 or auto (the manifest's choice)")
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--core", type=int, default=1)
    args = parser.parse_args(argv)
    lib, where = load_library()
    if lib is None:
        print(f"no compiled library: {where}", file=sys.stderr)
        return 1
    if args.core < os.cpu_count():
        os.sched_setaffinity(0, {args.core})
    directory = open_model_directory(args.model)
    precision = directory.manifest.resolve_precision(args.precision)
    path = directory.step_file(1, precision)
    step = NativeStatefulStep(lib, path, open_session(path), directory.manifest, 1, str(path))
    _timed(step, BETWEEN["back to back"], 200)  # warm up
    cases = {**BETWEEN, **{name: (lambda p=p, lead=lead: _sleep_then_warm(p, lead, step))
                           for name, (p, lead) in WARM_CASES.items()}}
    took = {name: [] for name in cases}
    warm = {name: [] for name in WARM_CASES}
    for _ in range(3):  # interleaved rounds: drift on a shared machine falls on every case
        for name, between in cases.items():
            _warm_us.clear()
            took[name].append(_timed(step, between, args.steps // 3))
            if name in warm:
                warm[name].append(np.array(_warm_us))
    base = np.median(np.concatenate(took["back to back"]))
    print(f"{args.model} {precision.value}, T = 1 step through onnxruntime's C API, core {args.core}, "
          f"{args.steps} steps each ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    for name, parts in took.items():
        values = np.concatenate(parts)
        median = np.median(values)
        print(f"  after {name:38s} median {median:7.1f} µs  p90 {np.percentile(values, 90):7.1f} µs  "
              f"{median / base:5.2f}× back to back")
        if name in warm:
            spent = np.concatenate(warm[name]) + values
            print(f"  {'':6s}{'(the warm-up step + the step)':38s} median {np.median(spent):7.1f} µs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
