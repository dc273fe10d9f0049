"""``configs/runtime_*.yaml`` → dataclasses (unknown keys are errors, as every imuedge config)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from imuedge.config import load_config


@dataclass
class CanSourceConfig:
    interface: str = "socketcan"  # any python-can interface: socketcan, slcan, pcan, kvaser, virtual …
    channel: str = "can0"
    bitrate: Optional[int] = None  # None: leave the adapter's setting alone (socketcan sets it with `ip link`)
    protocol: str = "imuedge"  # imuedge (protocol/imuedge.dbc) | j1939 (ARI + ACCS)
    j1939_gyro_axes: list[str] = field(default_factory=lambda: ["roll_rate", "pitch_rate", "yaw_rate"])
    j1939_gyro_signs: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    j1939_accel_axes: list[str] = field(default_factory=lambda: ["longitudinal_acc", "lateral_acc", "vertical_acc"])
    j1939_accel_signs: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    options: dict[str, Any] = field(default_factory=dict)  # passed to can.Bus (e.g. sleep_after_open: 0 for slcan)


@dataclass
class MavlinkSourceConfig:
    device: str = "/dev/ttyAMA0"
    baud: int = 921600  # 500 Hz HIGHRES_IMU needs ≥ 460,800 baud
    system_id: int = 1
    component_id: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER


@dataclass
class SourceConfig:
    transport: str = "can"  # can | mavlink
    can: CanSourceConfig = field(default_factory=CanSourceConfig)
    mavlink: MavlinkSourceConfig = field(default_factory=MavlinkSourceConfig)


@dataclass
class EstimatorConfig:
    precision: str = "float"  # float | int8
    rest_calibration: str = "model"  # model (as the model was trained) | on | off
    initial_quat_wxyz: Optional[list[float]] = None  # None: level from the accelerometer, heading 0
    max_fill_frames: Optional[int] = None  # lost samples held-filled up to this; default the receptive field
    reset_after_gap_s: float = 0.5  # where the receptive field is unbounded (a stateful LSTM)
    deadline_s: Optional[float] = None  # a step slower than this falls back; default 0.8 sample periods
    initial_position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class OutputConfig:
    send: bool = True
    health_rate_hz: float = 10.0


@dataclass
class LogConfig:
    can_log: Optional[str] = None  # every frame in and out, through python-can's writer (.blf, .asc, .log)
    recording: Optional[str] = None  # inputs and outputs in the project format (.imurec.npz)


@dataclass
class StopConfig:
    max_samples: Optional[int] = None
    duration_s: Optional[float] = None
    idle_exit_s: Optional[float] = None  # stop after this long with no frame (tests, replays)


@dataclass
class RuntimeConfig:
    model: str
    source: SourceConfig = field(default_factory=SourceConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    outputs: OutputConfig = field(default_factory=OutputConfig)
    log: LogConfig = field(default_factory=LogConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    stale_after_s: float = 0.1
    reconnect_min_s: float = 0.05
    reconnect_max_s: float = 2.0


def load_runtime_config(path: str | Path, overrides: list[str] | None = None) -> RuntimeConfig:
    return load_config(path, RuntimeConfig, overrides)
