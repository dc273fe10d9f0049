"""The vehicle loop's CPU per sample with no waiting: the simulated USB-CAN adapter (a pty) and ``VehicleLoop`` in one
thread, each sample's slcan lines written, read, decoded, stepped, encoded and sent back-to-back. No sleeping, no
second process: what the Python path itself costs, stage by stage (``runtime/stage_clock.py``), for an A/B of a change
in the same minute (``git stash`` or a worktree for the other side). Not a latency figure: ``imuedge bench`` is.

Usage: python scripts/loop_cpu_tight.py [MODEL_DIR] [SAMPLES] [--profile] [--sample-path=auto|native|python]
         (needs data/sim_uav: imuedge sim generate)
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

from imuedge.firmware_sim.slcan_adapter import SlcanAdapter, slcan_line
from imuedge.firmware_sim.stream import CanSink
from imuedge.runtime.runtime_config import CanSourceConfig, EstimatorConfig, LogConfig, RuntimeConfig, SourceConfig
from imuedge.runtime.stage_clock import STAGES
from imuedge.runtime.vehicle_loop import VehicleLoop
from imuedge.train.datasets.load import iter_recordings

WARM_SAMPLES = 3000  # the rest calibration and the first steps, not timed


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    model = args[0] if args else "models/dpi_lstm_stateful_sim_uav/onnx"
    samples = int(args[1]) if len(args) > 1 else 20000
    recording = next(iter(iter_recordings("data/sim_uav")))
    link = Path(tempfile.mkdtemp()) / "slcan"
    adapter = SlcanAdapter(link)
    can = CanSourceConfig(interface="slcan", channel=str(link), options={"sleep_after_open": 0, "tty_baudrate": 3_000_000})
    path = next((a.split("=", 1)[1] for a in sys.argv if a.startswith("--sample-path=")), "auto")
    loop = VehicleLoop(RuntimeConfig(model=model, source=SourceConfig(transport="can", can=can), sample_path=path,
                                     estimator=EstimatorConfig(deadline_s=1.0), log=LogConfig(recording=None, can_log=None)))
    loop.link.recv(0.0)  # opens the port; the adapter waits for the host's "O"
    adapter.wait_open(5.0)
    sink = CanSink(adapter)
    lines = [b"".join(slcan_line(f) for f in sink.sample_frames(k, recording.t_s[k], recording.gyr_rad_s[k], recording.acc_m_s2[k]))
             for k in range(min(recording.n_samples, WARM_SAMPLES + samples))]

    counts = loop.health.counts

    def run(first: int, last: int) -> None:
        for k in range(first, last):
            adapter.link.write(lines[k % len(lines)])
            done = counts["samples_ok"] + 1
            # until the sample is taken: one item on the compiled path, IMU_GYRO + IMU_ACCEL on Python's
            for _ in range(4):
                item = loop._receive(0.01)
                if item is not None:
                    loop._handle(item, time.perf_counter())
                if counts["samples_ok"] >= done:
                    break
            adapter.link.read_available()  # the outputs, dropped

    run(0, WARM_SAMPLES)
    loop.stages.ns = [0] * len(STAGES)
    started_cpu, started = time.thread_time(), time.perf_counter()
    profile = cProfile.Profile() if "--profile" in sys.argv else None
    if profile:
        profile.enable()
    run(WARM_SAMPLES, WARM_SAMPLES + samples)
    if profile:
        profile.disable()
        pstats.Stats(profile).sort_stats("tottime").print_stats(25)
    cpu_us = 1e6 * (time.thread_time() - started_cpu) / samples
    stages = {name: ns / 1e3 / samples for name, ns in zip(STAGES, loop.stages.ns)}
    wall_us = 1e6 * (time.perf_counter() - started) / samples
    print(f"{model} ({loop.link.sample_path['used']} sample path): {samples} samples, CPU {cpu_us:.1f} µs per sample (wall {wall_us:.1f}); "
          + ", ".join(f"{k} {v:.1f}" for k, v in stages.items()) + f", rest of the loop {cpu_us - sum(stages.values()):.1f}")
    loop.link.close()
    adapter.close()


if __name__ == "__main__":
    main()
