"""What export reads of a training checkpoint, typed: the model's kind and form, its input conventions, where it
came from and how it scored. Read from ``checkpoint.pt``'s dict through the project's one loader for its own files
(``core/config.py``), so a missing or mistyped field is a ModelError naming it, here, not a KeyError deep in export.
The weights, the loss history and the other training records stay in the checkpoint; this is not a copy of it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from imuedge.core.config import from_dict
from imuedge.core.errors import ModelError
from imuedge.core.manifest import ModelForm, ModelKind
from imuedge.core.rest_calibration import REST_WINDOW_S


@dataclass(frozen=True)
class CheckpointInputs:
    """The input conventions the model was trained with (the runtime must feed it the same)."""

    rate_hz: float
    rest_calibration: bool
    rest_window_s: float = REST_WINDOW_S
    channels: str = "gyr_rad_s(3), acc_m_s2(3)"
    receptive_field_frames: int | None = None  # gyro denoisers
    window_frames: int | None = None  # DPI-LSTM


@dataclass(frozen=True)
class CheckpointDescription:
    kind: ModelKind
    inputs: CheckpointInputs
    split: dict[str, list[str]]
    metrics: dict[str, Any]  # "test" (the model's test-split means), and per kind its baselines and other methods
    form: ModelForm = ModelForm.STREAMING  # gyro denoisers stream; DPI-LSTM is stateful or window
    git_commit: str | None = None
    command: str | None = None
    parameters: int | None = None
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def test_metrics(self) -> dict[str, Any]:
        return self.metrics.get("test", {})


def describe_checkpoint(checkpoint: dict[str, Any], where: str = "checkpoint.pt") -> CheckpointDescription:
    names = {f.name for f in dataclasses.fields(CheckpointDescription)}
    return from_dict(CheckpointDescription, {k: v for k, v in checkpoint.items() if k in names}, where, ModelError)
