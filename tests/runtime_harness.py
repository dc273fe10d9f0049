"""Helpers for the runtime's end-to-end tests: recordings, the loop in a thread, the node in a process,
and the offline reference (PyTorch, as ``imuedge eval`` runs it) on the same wire-quantised inputs."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from imuedge.core.recording_file import read_recording, write_recording
from imuedge.runtime.runtime_config import (
    CanSourceConfig,
    EstimatorConfig,
    LogConfig,
    MavlinkSourceConfig,
    RuntimeConfig,
    SourceConfig,
    StopConfig,
)

REPO = Path(__file__).resolve().parents[1]
SHIPPED_AUV_MODEL = REPO / "models" / "ugdn_sim_auv" / "onnx"


def auv_recording(seconds: float, seed: int = 3):
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario("auv")
    a, b, c = np.random.SeedSequence(seed).spawn(3)
    return simulate_sequence(sc, seconds / 60.0, c, draw_unit(sc.imu(), np.random.default_rng(a)),
                             draw_unit(sc.reference_imu(), np.random.default_rng(b)), f"auv_{seed}")


def runtime_config(model_dir, tmp_path, transport="can", interface="virtual", channel="imuedge-test", idle_exit_s=1.0,
                   realtime=None, **estimator) -> RuntimeConfig:
    can_cfg = CanSourceConfig(interface=interface, channel=str(channel))
    if interface == "slcan":
        can_cfg.options = {"sleep_after_open": 0, "tty_baudrate": 3_000_000}
    return RuntimeConfig(model=str(model_dir),
                         source=SourceConfig(transport=transport, can=can_cfg, mavlink=MavlinkSourceConfig(device=str(channel))),
                         estimator=EstimatorConfig(**estimator), stop=StopConfig(idle_exit_s=idle_exit_s),
                         log=LogConfig(recording=str(tmp_path / "runtime.imurec.npz"), can_log=str(tmp_path / "runtime.blf")),
                         **({"realtime": realtime} if realtime is not None else {}))


class LoopThread:
    """The vehicle loop in a thread of this process (the node may run anywhere)."""

    def __init__(self, cfg: RuntimeConfig):
        from imuedge.runtime.vehicle_loop import VehicleLoop

        self.cfg = cfg
        self.loop = VehicleLoop(cfg)
        self.summary: dict = {}
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        try:
            self.summary = self.loop.run()
        except BaseException as exc:  # noqa: BLE001 — handed to the test thread, which re-raises it
            self.error = exc

    def start(self, wait_connected_s: float = 10.0) -> LoopThread:
        self.thread.start()
        deadline = time.monotonic() + wait_connected_s
        while not self.loop.link.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        assert self.loop.link.connected, "runtime did not connect"
        return self

    def join(self, timeout_s: float = 120.0) -> dict:
        self.thread.join(timeout_s)
        assert not self.thread.is_alive(), "runtime loop did not stop"
        if self.error:
            raise self.error
        return self.summary

    def recording(self):
        return read_recording(self.cfg.log.recording)


def loop_on_slcan_pty(model_dir, tmp_path, realtime=None, **estimator):
    """(adapter, loop): the simulated USB-CAN adapter on a pty (this process plays the node) and the vehicle loop
    in a thread reading it as ``interface: slcan``, started once the loop has opened the port."""
    from imuedge.firmware_sim.slcan_adapter import SlcanAdapter

    tmp_path.mkdir(parents=True, exist_ok=True)
    link = tmp_path / "slcan"
    adapter = SlcanAdapter(link)
    loop = LoopThread(runtime_config(model_dir, tmp_path, interface="slcan", channel=link, realtime=realtime, **estimator))
    starter = threading.Thread(target=loop.start)  # start() waits for the connection, which needs the adapter polled
    starter.start()
    assert adapter.wait_open(20.0)
    starter.join()
    return adapter, loop


def start_node(args: list[str], link: Path | None = None) -> subprocess.Popen:
    """``imuedge sim stream …`` in its own process; waits for its pty link to appear."""
    proc = subprocess.Popen([sys.executable, "-m", "imuedge.cli", "sim", "stream", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    if link is not None:
        deadline = time.monotonic() + 30
        while not link.exists() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        assert link.exists(), f"node never created {link}"
    return proc


def wired(recording, transport: str):
    from imuedge.firmware_sim.stream import wire_mag_uT, wire_values

    gyr, acc = wire_values(recording, transport)
    return dataclasses.replace(recording, gyr_rad_s=gyr, acc_m_s2=acc, mag_uT=wire_mag_uT(recording, transport))


def offline_rates(model_dir: Path, recording) -> np.ndarray:
    """The source checkpoint's corrected rates over the whole recording, as ``imuedge eval`` computes them."""
    from imuedge.core.model_directory import open_model_directory
    from imuedge.export.parity import source_model
    from imuedge.train.gyro.inference import corrected_rates_rad_s

    model, checkpoint = source_model(open_model_directory(model_dir))
    return corrected_rates_rad_s(model, recording, checkpoint["inputs"]["rest_calibration"],
                                 checkpoint["inputs"].get("rest_window_s", 2.0))


def save(recording, path: Path) -> Path:
    return write_recording(recording, path)
