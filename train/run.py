"""``imuedge train``: read a config, pick the task's trainer, write the model directory."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from imuedge.core.config import apply_overrides, from_dict, read_yaml_mapping
from imuedge.core.errors import ConfigError
from imuedge.train.config_schema import TASKS


def resolve_config(path: str, overrides: list[str], out: str | None = None):
    data = apply_overrides(read_yaml_mapping(path), overrides)
    if out:
        data["out"] = out
    task = data.get("task")
    if task not in TASKS:
        raise ConfigError(f"{path}: task must be one of {sorted(TASKS)}, got {task!r}")
    return from_dict(TASKS[task], data, where=path)


def check_output_directory(out: str, key: str = "out") -> None:
    """The model directory can be written: checked before any work, not after half an hour of training."""
    directory = Path(out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".imuedge-write-check-"):
            pass
    except OSError as exc:
        raise ConfigError(f"{key}: cannot write to {directory} ({exc.strerror or exc})") from None


def train_from_config(path: str, overrides: list[str], out: str | None = None, progress: bool = True) -> dict[str, Any]:
    cfg = resolve_config(path, overrides, out)
    check_output_directory(cfg.out)
    if cfg.task == "gyro":
        from imuedge.train.gyro.training import train_gyro

        return train_gyro(cfg, progress)
    from imuedge.train.dpi.training import train_dpi

    return train_dpi(cfg, progress)
