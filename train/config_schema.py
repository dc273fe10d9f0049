"""Training configs (YAML → dataclasses; an unknown key is an error — see imuedge.core.config).

Two tasks: ``gyro`` (UGDN, Gyros-Net: corrected rates under the rotation-increment loss) and
``dpi`` (DPI-LSTM and its ablations: preintegrated pose under data + physics losses).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

from imuedge.core.config import check_number, file_key
from imuedge.core.errors import ConfigError
from imuedge.core.sensor_limits import WIDEST_IMU, SensorLimits


def _check(obj, low: float, *keys: str, above: bool = True, high: float | None = None) -> None:
    """Each of ``keys`` (None allowed: not set) a finite number > low (≥ low with ``above=False``), < high if given."""
    for key in keys:
        check_number(key, getattr(obj, key), low, above, high)


@dataclass
class DataConfig:
    path: str  # folder of recordings (BROAD, TUM-VI, EuRoC, or .imurec.npz with split.json)
    train: list[str] = field(default_factory=list)  # name prefixes; empty → split.json "train"
    test: list[str] = field(default_factory=list)  # name prefixes; empty → split.json "test"
    validation: list[str] = field(default_factory=list)  # taken out of train; picks the best step (early stopping)
    # > 0: early stopping validates on the last fraction of *every* training recording instead (trained on the rest):
    # each power-up and each motion of the training set is seen by validation (what `imuedge cv` uses)
    validation_segment_fraction: float = 0.0
    rate_hz: float | None = None  # resample first (anti-aliased)
    rest_calibration: bool = True  # subtract the start-up rest bias from the gyro input
    rest_window_s: float = 2.0  # how much of the start-up rest to average (a docked AUV has 20 s)
    # the IMU's full scale: a recording beyond it is refused (a corrupt file or another sensor)
    gyro_limit_rad_s: float = WIDEST_IMU.gyro_rad_s
    accel_limit_m_s2: float = WIDEST_IMU.accel_m_s2

    def __post_init__(self):
        _check(self, 0, "rate_hz", "rest_window_s", "gyro_limit_rad_s", "accel_limit_m_s2")
        if not 0.0 <= self.validation_segment_fraction < 0.9:
            raise ConfigError(f"validation_segment_fraction: {self.validation_segment_fraction!r}, expected 0 (off) "
                              "to below 0.9")
        if self.validation_segment_fraction and self.validation:
            raise ConfigError("data: validation recordings and validation_segment_fraction both given; choose one")

    def sensor_limits(self) -> SensorLimits:
        return SensorLimits(self.gyro_limit_rad_s, self.accel_limit_m_s2)


@dataclass
class AugmentConfig:
    gyro_noise_std_rad_s: float = 0.0
    acc_noise_std_m_s2: float = 0.0
    gyro_bias_std_rad_s: float = 0.0  # constant per training crop
    gyro_scale_std: float = 0.0  # per crop: a new scale error per axis (relative), as another power-up would have
    gyro_misalignment_std_rad: float = 0.0  # per crop: small off-diagonal (cross-axis) terms
    acc_bias_std_m_s2: float = 0.0

    def __post_init__(self):
        _check(self, 0, *self.__dataclass_fields__, above=False)


def resolve_class_path(class_path: str, base: str | Path | None = None) -> str:
    """A model class named "pkg.module:Class" (unchanged) or "path/to/file.py:Class" (made absolute against
    ``base``, else the working directory, so worker processes and later commands find the same file)."""
    where, sep, name = str(class_path).rpartition(":")
    if not sep or not where or not name:
        raise ConfigError(f"class: {class_path!r}, expected 'package.module:Class' or 'path/to/file.py:Class'")
    if where.endswith(".py"):
        path = Path(where).expanduser()
        if not path.is_absolute():
            path = (Path(base) if base else Path.cwd()) / path
        return f"{path.resolve()}:{name}"
    return class_path


SHIPPED_GYRO_CLASSES = {  # ``kind:`` is shorthand for the class; its architecture goes under ``args``
    "ugdn": "imuedge.train.models.gyro_denoiser:Ugdn",
    "gyros_net": "imuedge.train.models.gyro_denoiser:GyrosNet",
    "gyro_calibration": "imuedge.train.models.gyro_calibration:GyroCalibration",
}


@dataclass
class GyroModelConfig:
    """One of the shipped kinds (``kind``; their architecture under ``args``: channels, kernel, dilations,
    activation, norm, lstm_layers, lstm_hidden) or any class of the model contract (``class`` and ``args``; its
    ``output`` a correction added to the gyro or the corrected rate itself: docs/bring_your_own_model.md)."""

    kind: Optional[Literal["ugdn", "gyros_net", "gyro_calibration"]] = None  # core.manifest.GYRO_KINDS
    class_path: Optional[str] = field(default=None, metadata=file_key("class"))  # "pkg.module:Class" | "file.py:Class"
    args: dict[str, Any] = field(default_factory=dict)
    output: Literal["correction", "rates"] = "correction"  # a class's output; the shipped kinds output rates
    dropout: float = 0.1  # the shipped denoisers'
    correction_scale_rad_s: float = 0.05  # the shipped denoisers'

    def __post_init__(self):
        _check(self, 0, "dropout", above=False, high=1)
        _check(self, 0, "correction_scale_rad_s")
        if (self.kind is None) == (self.class_path is None):
            raise ConfigError("model: give exactly one of kind (ugdn, gyros_net, gyro_calibration) and class "
                              f"('pkg.module:Class' or 'file.py:Class'); got kind {self.kind!r}, class {self.class_path!r}")
        if self.class_path is not None:
            self.class_path = resolve_class_path(self.class_path)

    @property
    def model_kind(self) -> str:
        """The checkpoint's kind: a shipped kind, or gyro_network for a class of the contract."""
        return self.kind or "gyro_network"


@dataclass
class GyroLossConfig:
    scales_frames: list[int] = field(default_factory=lambda: [16, 32])  # rotation increments (powers of 2)
    huber_delta_rad: float = 0.005
    loss_scale: float = 1.0e6  # Brossard's w: keeps the loss gradient above Adam's coupled weight decay
    # weight of the rotation the network correction's mean integrates to over a crop (rad²): a constant ω̃ is a
    # turn-on bias of the training power-ups, which does not transfer to another power-up; 0 = off
    correction_mean_weight: float = 0.0

    def __post_init__(self):
        _check(self, 0, "huber_delta_rad", "loss_scale")
        _check(self, 0, "correction_mean_weight", above=False)
        if not self.scales_frames or not all(isinstance(f, int) and f > 0 for f in self.scales_frames):
            raise ConfigError(f"scales_frames: {self.scales_frames!r}, expected positive integers")


@dataclass
class OptimConfig:
    steps: int = 600
    lr: float = 0.01
    weight_decay: float = 0.1
    restart_period_steps: int = 100  # cosine warm restarts, period doubling
    min_lr: float = 1.0e-3
    batch_sequences: int = 16
    sequence_frames: int = 8192  # training crop length
    grad_clip_norm: float | None = None
    validate_every_steps: int = 50  # with data.validation: score there and keep the best weights (step 0 included)
    ema_decay: float | None = None  # e.g. 0.98: validate and ship the moving average of the weights, not the last step
    # what early stopping minimises on the validation recordings: open-loop AOE, or the total error of the rates fed
    # to the attitude filter the vehicle runs (VQF 6D, bias estimation off) — the deployed pipeline
    validation_metric: Literal["aoe_deg", "fused_total_deg"] = "aoe_deg"

    def __post_init__(self):
        _check(self, 0, "steps", "lr", "restart_period_steps", "batch_sequences", "sequence_frames", "grad_clip_norm",
               "validate_every_steps")
        _check(self, 0, "weight_decay", "min_lr", above=False)
        _check(self, 0, "ema_decay", high=1)


@dataclass
class GyroTrainConfig:
    task: str  # "gyro"
    name: str
    data: DataConfig
    model: GyroModelConfig
    seed: int = 0
    threads: int = 2
    out: str = "models/unnamed"
    loss: GyroLossConfig = field(default_factory=GyroLossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self):
        _check(self, 0, "threads")


@dataclass
class DpiModelConfig:
    window_frames: int = 40
    hidden: int = 128
    layers: int = 2
    branch_hidden: int = 64
    dual_branch: bool = True  # False: one joint head (the LSTM / PI-LSTM ablations)
    form: Literal["window", "stateful"] = "window"
    residual: bool = False  # True: correct the window's own IMU preintegration (zero correction = Bias INS)

    def __post_init__(self):
        _check(self, 0, "window_frames", "hidden", "layers", "branch_hidden")


@dataclass
class DpiLossConfig:
    physics: bool = True  # False: data term only (the LSTM / D-LSTM ablations)
    quat_weight: float = 0.1
    vec_weight: float = 0.02
    acc_weight: float = 5.0e-3
    vel_weight: float = 0.1
    pos_weight: float = 0.1

    def __post_init__(self):
        _check(self, 0, "quat_weight", "vec_weight", "acc_weight", "vel_weight", "pos_weight", above=False)


@dataclass
class DpiOptimConfig:
    steps: int = 1500
    lr: float = 1.0e-3
    weight_decay: float = 0.0
    batch_windows: int = 64  # window form: random windows per step
    tbptt_frames: int = 200  # stateful form: frames per truncated-BPTT chunk (all sequences in a batch)
    grad_clip_norm: float = 0.5

    def __post_init__(self):
        _check(self, 0, "steps", "batch_windows", "tbptt_frames", "grad_clip_norm")
        _check(self, 0, "lr", "weight_decay", above=False)


@dataclass
class DpiTrainConfig:
    task: str  # "dpi"
    name: str
    data: DataConfig
    seed: int = 0
    threads: int = 2
    out: str = "models/unnamed"
    model: DpiModelConfig = field(default_factory=DpiModelConfig)
    loss: DpiLossConfig = field(default_factory=DpiLossConfig)
    optim: DpiOptimConfig = field(default_factory=DpiOptimConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self):
        _check(self, 0, "threads")
        if self.data.validation_segment_fraction:
            raise ConfigError("data.validation_segment_fraction: DPI-LSTM training has no early stopping to validate "
                              "for (it is the gyro models'); remove it")


TASKS = {"gyro": GyroTrainConfig, "dpi": DpiTrainConfig}
