"""Which recordings train and which test a model, loaded and (optionally) resampled.

Names in a config are prefixes of recording names ("03_" matches BROAD's
03_undisturbed_slow_rotation_C); with both lists empty the folder's split.json (written by
``imuedge sim generate``) decides. A recording in both lists, or a prefix that matches nothing,
is an error — a silent leak of test data into training is the failure this module exists to stop.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imuedge.core.errors import ConfigError
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S, check_rest, specific_force_bias_m_s2
from imuedge.train.config_schema import DataConfig
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.datasets.resample import resample_recording


def _matches(name: str, prefixes: list[str]) -> bool:
    return any(name.startswith(p) for p in prefixes)


def resolve_split(data: DataConfig, names: list[str]) -> dict[str, list[str]]:
    """{"train": [...], "test": [...]} of recording names."""
    train, test = list(data.train), list(data.test)
    if not train and not test:
        split_file = Path(data.path) / "split.json"
        if not split_file.is_file():
            raise ConfigError(f"data.train/test are empty and {split_file} does not exist")
        split = json.loads(split_file.read_text())
        train, test = split["train"], split["test"]
    for prefix in train + test:
        if not any(n.startswith(prefix) for n in names):
            raise ConfigError(f"split entry {prefix!r} matches no recording in {data.path}")
    validation = list(data.validation)
    for prefix in validation:
        if not any(n.startswith(prefix) for n in names):
            raise ConfigError(f"validation entry {prefix!r} matches no recording in {data.path}")
    resolved = {"train": [n for n in names if _matches(n, train) and not _matches(n, validation)],
                "validation": [n for n in names if _matches(n, validation)],
                "test": [n for n in names if _matches(n, test)]}
    both = sorted(set(resolved["train"] + resolved["validation"]) & set(resolved["test"]))
    if both:
        raise ConfigError(f"recordings in both train and test: {both}")
    return resolved


def load_split(data: DataConfig) -> tuple[dict[str, list[Recording]], dict[str, list[str]]]:
    """({"train": recordings, "test": recordings}, split names)."""
    recordings = list(iter_recordings(data.path, data.sensor_limits()))
    if data.rate_hz:
        recordings = [resample_recording(r, data.rate_hz) for r in recordings]
    split = resolve_split(data, [r.name for r in recordings])
    by_name = {r.name: r for r in recordings}
    return {part: [by_name[n] for n in names] for part, names in split.items()}, split


@dataclass(frozen=True)
class ModelInput:
    """What a model sees from one recording: [N, 6] (gyro − rest bias, accel) in SI units."""

    imu: np.ndarray
    rest_bias_rad_s: np.ndarray  # (3,) subtracted from the gyro (zeros when not applied)
    rest_applied: bool
    # (3,) the rest's specific-force error along gravity (zeros when not applied): not removed from the
    # model's input, but from the plain preintegration a residual DPI-LSTM corrects (as Bias INS does)
    specific_force_bias_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))


def model_input(recording: Recording, rest_calibration: bool, rest_window_s: float = REST_WINDOW_S) -> ModelInput:
    """The model's input for ``recording``; rest calibration only where the first ``rest_window_s`` are at rest."""
    rest = check_rest(recording, rest_window_s)
    applied = bool(rest_calibration and rest.at_rest)
    bias = rest.gyro_bias_rad_s if applied else np.zeros(3)
    imu = np.concatenate([recording.gyr_rad_s - bias, recording.acc_m_s2], axis=1)
    acc_bias = specific_force_bias_m_s2(rest) if applied else np.zeros(3)
    return ModelInput(imu=imu, rest_bias_rad_s=bias, rest_applied=applied, specific_force_bias_m_s2=acc_bias)


def input_statistics(inputs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and std over all training frames."""
    stacked = np.concatenate(inputs, axis=0)
    return stacked.mean(axis=0), stacked.std(axis=0)
