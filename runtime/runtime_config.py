"""``configs/runtime_*.yaml`` → dataclasses. As every imuedge config, an unknown key is an error; here
also every field with a fixed set of values (``Literal``) and every value that would only fail at the
first frame (J1939 axis names, vector lengths, a zero or non-finite quaternion) is checked at load,
with a message naming the key, its value and what is allowed."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

from imuedge.core.attitude_filter import AttitudeConfig
from imuedge.core.config import check_number, load_config
from imuedge.core.errors import ConfigError
from imuedge.core.protocol.can_interfaces import check_can_interface
from imuedge.core.protocol.mavlink_frames import CORRECTED_IMU_ID, SENSOR_IMU_ID
from imuedge.runtime.realtime import RealtimeConfig


def _check_vector(key: str, value, length: int) -> None:
    if len(value) != length or not all(math.isfinite(v) for v in value):
        raise ConfigError(f"{key}: {list(value)!r}, expected {length} finite numbers")


# what a CAN adapter can be set to (the slcan command set S0–S8 and S9 = 83.3 kbit/s, and the classic rates)
CAN_BITRATES = (10_000, 20_000, 50_000, 83_300, 100_000, 125_000, 250_000, 500_000, 750_000, 800_000, 1_000_000)
SLCAN_BITRATES = (10_000, 20_000, 50_000, 83_300, 100_000, 125_000, 250_000, 500_000, 750_000, 1_000_000)


def _check_serial_baud(key: str, value) -> None:
    """A serial rate the port can be set to (pyserial's standard rates): a typo fails here, not as a reconnect loop."""
    import serial

    if isinstance(value, bool) or not isinstance(value, int) or value not in serial.Serial.BAUDRATES:
        raise ConfigError(f"{key}: {value!r}, expected a serial baud rate, one of {list(serial.Serial.BAUDRATES)}")


def _check_range(key: str, value, low: float, high: float, allow_none: bool = True) -> None:
    """A finite number in [low, high] (None where allowed): outside it a run would misbehave rather than fail."""
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not low <= value <= high:
        raise ConfigError(f"{key}: {value!r}, expected a finite number from {low:g} to {high:g}")


def _check_axes(key: str, axes: list[str], allowed: list[str]) -> None:
    if sorted(axes) != sorted(allowed):
        raise ConfigError(f"{key}: {axes!r}, expected the three signals {allowed} (imuedge.dbc) in the IMU's body order")


def _check_signs(key: str, signs: list[float]) -> None:
    if len(signs) != 3 or any(v not in (1.0, -1.0) for v in signs):
        raise ConfigError(f"{key}: {signs!r}, expected three of 1 or -1")


@dataclass
class CanSourceConfig:
    interface: str = "socketcan"  # a python-can interface to a bus on this computer (core/protocol/can_interfaces.py)
    channel: str = "can0"
    bitrate: Optional[int] = None  # None: leave the adapter's setting alone (socketcan sets it with `ip link`)
    protocol: Literal["imuedge", "j1939"] = "imuedge"  # imuedge (protocol/imuedge.dbc) | j1939 (ARI + ACCS)
    j1939_gyro_axes: list[str] = field(default_factory=lambda: ["roll_rate", "pitch_rate", "yaw_rate"])
    j1939_gyro_signs: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    j1939_accel_axes: list[str] = field(default_factory=lambda: ["longitudinal_acc", "lateral_acc", "vertical_acc"])
    j1939_accel_signs: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    options: dict[str, Any] = field(default_factory=dict)  # passed to can.Bus (e.g. sleep_after_open: 0 for slcan)

    def __post_init__(self):
        check_can_interface(self.interface)  # refused at load: never opened, not even once
        from imuedge.core.protocol.can_frames import j1939_axis_names

        rate_axes, accel_axes = j1939_axis_names()
        _check_axes("j1939_gyro_axes", self.j1939_gyro_axes, rate_axes)
        _check_axes("j1939_accel_axes", self.j1939_accel_axes, accel_axes)
        _check_signs("j1939_gyro_signs", self.j1939_gyro_signs)
        _check_signs("j1939_accel_signs", self.j1939_accel_signs)
        allowed = SLCAN_BITRATES if self.interface == "slcan" else CAN_BITRATES
        if self.bitrate is not None and self.bitrate not in allowed:
            raise ConfigError(f"bitrate: {self.bitrate!r}, expected one of {list(allowed)} for {self.interface}")
        if self.interface == "slcan" and "tty_baudrate" in self.options:
            _check_serial_baud("options.tty_baudrate", self.options["tty_baudrate"])


@dataclass
class MavlinkSourceConfig:
    device: str = "/dev/ttyAMA0"
    baud: int = 921600  # 500 Hz HIGHRES_IMU needs ≥ 460,800 baud
    system_id: int = 1
    component_id: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
    imu_id: int = SENSOR_IMU_ID  # HIGHRES_IMU.id of our IMU; another id on the link is another IMU, never taken

    def __post_init__(self):
        _check_serial_baud("baud", self.baud)
        if not 0 <= self.imu_id <= 255 or self.imu_id == CORRECTED_IMU_ID:
            raise ConfigError(f"imu_id: {self.imu_id!r}, expected 0–255 and not {CORRECTED_IMU_ID} "
                              "(the id the runtime sends its corrected rate with)")


@dataclass
class SourceConfig:
    transport: Literal["can", "mavlink"] = "can"
    can: CanSourceConfig = field(default_factory=CanSourceConfig)
    mavlink: MavlinkSourceConfig = field(default_factory=MavlinkSourceConfig)
    # the source's rate is measured over its first rate_window_s (runtime/source_rate.py): off the model's by
    # more than rate_tolerance (a fraction) it is refused, within it its measured period is integrated
    rate_tolerance: float = 0.02
    rate_window_s: float = 2.0

    def __post_init__(self):
        _check_range("rate_tolerance", self.rate_tolerance, 1e-4, 0.5, allow_none=False)
        _check_range("rate_window_s", self.rate_window_s, 0.1, 60.0, allow_none=False)


@dataclass
class EstimatorConfig:
    # auto: what the model directory's manifest says pays on the machine it was quantized on (float where unsaid)
    precision: Literal["auto", "float", "int8"] = "auto"
    rest_calibration: Literal["model", "on", "off"] = "model"  # model: as the model was trained
    initial_quat_wxyz: Optional[list[float]] = None  # None: level from the accelerometer, heading 0
    max_fill_frames: Optional[int] = None  # lost samples held-filled up to this; default the receptive field
    reset_after_gap_s: float = 0.5  # where the receptive field is unbounded (a stateful LSTM)
    deadline_s: Optional[float] = None  # a step slower than this falls back; default 0.8 sample periods
    initial_position_m: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)  # integrate | mahony | vqf, fed by the model's rates

    def __post_init__(self):
        _check_vector("initial_position_m", self.initial_position_m, 3)
        if self.initial_quat_wxyz is not None:
            _check_vector("initial_quat_wxyz", self.initial_quat_wxyz, 4)
            norm = math.sqrt(sum(v * v for v in self.initial_quat_wxyz))
            if abs(norm - 1.0) > 1e-3:
                raise ConfigError(f"initial_quat_wxyz: {self.initial_quat_wxyz!r} has norm {norm:.6g}, expected a unit quaternion")
        # a deadline below 0.1 ms no step meets (every sample falls back); above 10 s it never fires
        _check_range("deadline_s", self.deadline_s, 1e-4, 10.0)
        _check_range("reset_after_gap_s", self.reset_after_gap_s, 1e-3, 3600.0, allow_none=False)
        if self.max_fill_frames is not None and self.max_fill_frames < 0:
            raise ConfigError(f"max_fill_frames: {self.max_fill_frames!r}, expected a count ≥ 0 (0: never hold-fill)")


@dataclass
class OutputConfig:
    send: bool = True
    health_rate_hz: float = 10.0

    def __post_init__(self):
        _check_range("health_rate_hz", self.health_rate_hz, 0.01, 1000.0, allow_none=False)


@dataclass
class LogConfig:
    can_log: Optional[str] = None  # every frame in and out, through python-can's writer (.blf, .asc, .log)
    recording: Optional[str] = None  # inputs and outputs in the project format (.imurec.npz)
    mcap: Optional[str] = None  # the same, and the health, streamed as MCAP for Foxglove / PlotJuggler (needs recording)
    status: Optional[str] = None  # a JSON file of the health counters, rewritten every status_every_s
    status_every_s: float = 1.0
    keep_runs: int = 20  # earlier runs kept beside these paths (runtime/run_logs.py); the oldest recovered go first

    def __post_init__(self):
        _check_range("status_every_s", self.status_every_s, 0.01, 3600.0, allow_none=False)
        if isinstance(self.keep_runs, bool) or not isinstance(self.keep_runs, int) or not 0 <= self.keep_runs <= 100_000:
            raise ConfigError(f"keep_runs: {self.keep_runs!r}, expected a whole number of earlier runs from 0 to 100000")
        if self.mcap is not None and self.recording is None:
            raise ConfigError("mcap needs log.recording: the MCAP is written from the recording's chunks")
        self._check_paths()

    def _check_paths(self) -> None:
        """Each log its own file: two logs on one path would overwrite each other (the recording's journal
        included); a directory where a file is named would fail only at the end of the run."""
        named = {key: getattr(self, key) for key in ("can_log", "recording", "mcap", "status") if getattr(self, key)}
        if self.recording:
            from imuedge.core.recording_journal import journal_path_for

            named["recording's journal"] = str(journal_path_for(Path(self.recording)))
        seen: dict[Path, str] = {}
        for key, value in named.items():
            path = Path(value).expanduser().resolve()
            if path in seen:
                raise ConfigError(f"{key}: {value!r} is the same file as {seen[path]}; give each log its own path")
            seen[path] = key
            if path.is_dir():
                raise ConfigError(f"{key}: {value!r} is a directory; name the file to write")
        if self.can_log:
            from can.io.logger import MESSAGE_WRITERS

            suffix = Path(self.can_log).suffix.lower()
            if suffix not in MESSAGE_WRITERS:
                raise ConfigError(f"can_log: {self.can_log!r}: python-can writes no {suffix or 'suffix-less'} log; one of "
                                  f"{sorted(MESSAGE_WRITERS)}")


def _check_positive(key: str, value, allow_none: bool = True) -> None:
    """A count or duration that must be a finite number > 0 (None: not set, where that is allowed)."""
    check_number(key, value, 0.0, allow_none=allow_none)


@dataclass
class StopConfig:
    max_samples: Optional[int] = None
    duration_s: Optional[float] = None
    idle_exit_s: Optional[float] = None  # stop after this long with no frame (tests, replays)

    def __post_init__(self):
        for key in ("max_samples", "duration_s", "idle_exit_s"):
            _check_positive(key, getattr(self, key))


@dataclass
class RuntimeConfig:
    model: str
    source: SourceConfig = field(default_factory=SourceConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    outputs: OutputConfig = field(default_factory=OutputConfig)
    log: LogConfig = field(default_factory=LogConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    realtime: RealtimeConfig = field(default_factory=RealtimeConfig)
    stale_after_s: float = 0.1
    # auto: the compiled per-sample path where it covers the source and is built, else pure Python (runtime/native/)
    sample_path: Literal["auto", "native", "python"] = "auto"
    reconnect_min_s: float = 0.05
    reconnect_max_s: float = 2.0

    def __post_init__(self):
        for key in ("stale_after_s", "reconnect_min_s", "reconnect_max_s"):
            _check_range(key, getattr(self, key), 1e-3, 3600.0, allow_none=False)
        if self.reconnect_max_s < self.reconnect_min_s:
            raise ConfigError(f"reconnect_max_s: {self.reconnect_max_s!r}, expected ≥ reconnect_min_s ({self.reconnect_min_s!r})")


def load_runtime_config(path: str | Path, overrides: list[str] | None = None) -> RuntimeConfig:
    return load_config(path, RuntimeConfig, overrides)
