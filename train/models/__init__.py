"""The seed models: UGDN and Gyros-Net (gyro denoisers), the learned calibration alone, and DPI-LSTM (pose increments).

Every model here is causal and has a streaming ``step`` that carries explicit state (conv shift
buffers, LSTM h/c), so export/ can trace it as the vehicle will run it. ``build_model`` rebuilds a
model from the arguments stored in a checkpoint (nanoGPT style).
"""

from __future__ import annotations

from typing import Any

from imuedge.core.errors import ModelError
from imuedge.core.manifest import ModelKind


def build_model(kind: str, args: dict[str, Any]):
    from imuedge.train.models.dpi_lstm import DpiLstm
    from imuedge.train.models.gyro_calibration import GyroCalibration
    from imuedge.train.models.gyro_denoiser import GyrosNet, Ugdn

    classes = {ModelKind.UGDN: Ugdn, ModelKind.GYROS_NET: GyrosNet, ModelKind.DPI_LSTM: DpiLstm,
               ModelKind.GYRO_CALIBRATION: GyroCalibration}
    if kind not in classes:
        raise ModelError(f"unknown model kind {kind!r}; expected one of {sorted(k.value for k in classes)}")
    return classes[kind](**args)
