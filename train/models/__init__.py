"""The seed models: UGDN and Gyros-Net (gyro denoisers), the learned calibration alone, and DPI-LSTM (pose increments).

Every model here is causal and has a streaming ``step`` that carries explicit state (conv shift
buffers, LSTM h/c), so export/ can trace it as the vehicle will run it. ``build_model`` rebuilds a
model from the arguments stored in a checkpoint (nanoGPT style).
"""

from __future__ import annotations

from typing import Any

from imuedge.core.errors import ModelError
from imuedge.core.manifest import ModelKind


def build_model(kind: str, args: dict[str, Any], class_path: str | None = None, output: str = "correction"):
    """The model a checkpoint or config names: a class of the model contract (``kind`` gyro_network), or a shipped
    kind with its arguments."""
    if kind == ModelKind.GYRO_NETWORK:
        from imuedge.train.models.contract import build_from_class

        if not class_path:
            raise ModelError("a gyro_network model without its class (model_class)")
        return build_from_class(class_path, args, output)
    from imuedge.train.models.dpi_lstm import DpiLstm
    from imuedge.train.models.gyro_calibration import GyroCalibration
    from imuedge.train.models.gyro_denoiser import GyrosNet, Ugdn

    classes = {ModelKind.UGDN: Ugdn, ModelKind.GYROS_NET: GyrosNet, ModelKind.DPI_LSTM: DpiLstm,
               ModelKind.GYRO_CALIBRATION: GyroCalibration}
    if kind not in classes:
        raise ModelError(f"unknown model kind {kind!r}; expected one of {sorted(k.value for k in classes)}, or a class of "
                         "the model contract (model.class in the config)")
    try:
        return classes[kind](**args)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"model {kind}: {exc}") from None
