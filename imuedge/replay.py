"""``imuedge replay``: a recording through the vehicle runtime as fast as it goes — the model directory's own
pipeline (its precision, its attitude stage) unless the config says otherwise, the real decoder on an in-process
CAN bus (python-can's ``virtual`` interface), the run's recording written as ``imuedge run`` writes it. To see
what the vehicle would have computed on a log, and, in the aarch64 stage, to hold the vehicle install's
outputs to this machine's. No wall clock is involved: the model's deadline is lifted (a replay under emulation
is slow; every step is the model's, never a fallback) unless the config sets one."""

from __future__ import annotations

import os
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from imuedge.core.attitude_filter import AttitudeConfig
from imuedge.core.errors import ConfigError
from imuedge.core.model_directory import open_model_directory
from imuedge.core.recording_file import read_recording
from imuedge.runtime.attitude_stage_support import filter_of
from imuedge.runtime.runtime_config import CanSourceConfig, RuntimeConfig

REPLAY_DEADLINE_S = 10.0  # the most the config takes: no step falls back for its time (emulated steps take ~0.4 s)


def shipped_attitude_config(manifest, attitude: AttitudeConfig) -> AttitudeConfig:
    """The attitude stage the model directory's pipeline was chosen with (``attitude`` where it ships none)."""
    if manifest.pipeline is None:
        return attitude
    name = manifest.pipeline.attitude_filter
    return replace(attitude, filter=filter_of(name), vqf_bias_estimation=name.endswith("+bias_estimation"))


def replay_config(cfg: RuntimeConfig, use_shipped_pipeline: bool) -> RuntimeConfig:
    """``cfg`` on an in-process CAN bus of its own, stopping when the replay's frames are all read."""
    channel = f"imuedge-replay-{os.getpid()}-{time.monotonic_ns()}"
    estimator = cfg.estimator
    if use_shipped_pipeline:
        estimator = replace(estimator, attitude=shipped_attitude_config(open_model_directory(cfg.model).manifest,
                                                                        estimator.attitude))
    if estimator.deadline_s is None:
        estimator = replace(estimator, deadline_s=REPLAY_DEADLINE_S)
    source = replace(cfg.source, transport="can", can=CanSourceConfig(interface="virtual", channel=channel))
    stop = replace(cfg.stop, idle_exit_s=cfg.stop.idle_exit_s or 2.0)
    return replace(cfg, source=source, estimator=estimator, stop=stop)


def replay(cfg: RuntimeConfig, recording_path: str | Path, max_samples: int | None = None,
           use_shipped_pipeline: bool = True) -> dict[str, Any]:
    """The run's summary (as ``imuedge run`` prints it) with ``replay`` (what was replayed)."""
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording
    from imuedge.runtime.vehicle_loop import VehicleLoop

    recording = read_recording(recording_path)
    if max_samples is not None:
        if max_samples < 1:
            raise ConfigError(f"--max-samples {max_samples}: expected ≥ 1")
        recording = recording.head(min(max_samples, recording.n_samples))
    cfg = replay_config(cfg, use_shipped_pipeline)
    loop = VehicleLoop(cfg)
    result: dict[str, Any] = {}

    def run() -> None:
        try:
            result["summary"] = loop.run()
        except BaseException as exc:  # noqa: BLE001 — re-raised in the caller's thread
            result["error"] = exc

    thread = threading.Thread(target=run, name="imuedge-replay-loop", daemon=True)
    thread.start()
    while not loop.link.connected and thread.is_alive():
        time.sleep(0.01)
    bus = can.Bus(interface="virtual", channel=cfg.source.can.channel)
    try:
        stats = stream_recording(recording, CanSink(bus), speed=0)
    finally:
        thread.join()
        bus.shutdown()
    if "error" in result:
        raise result["error"]
    summary = result["summary"]
    summary["model"], summary["precision"] = str(cfg.model), loop.estimator.precision
    summary["replay"] = {"recording": str(recording_path), "samples_sent": recording.n_samples,
                         "frames_sent": stats.frames_sent, "attitude_filter": cfg.estimator.attitude.filter,
                         "vqf_bias_estimation": cfg.estimator.attitude.vqf_bias_estimation}
    return summary
