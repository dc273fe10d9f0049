"""The golden-vector file of a model directory (``golden.npz``): model-input frames and the PyTorch float
outputs for them, read on the vehicle by ``imuedge verify`` (written by ``imuedge.export.golden_vectors``).

Plain arrays in an ``.npz`` (no pickles): ``imu`` [N, 6] float32 and ``pytorch.<output name>`` [N, width]
float32 for every output of the manifest. Its sha256 is in the manifest like every other file, so a changed
byte is refused when the directory is opened.
"""

from __future__ import annotations

import zipfile
from typing import Any

import numpy as np

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_CHANNELS, FileRole
from imuedge.core.model_directory import ModelDirectory

GOLDEN_FILE = "golden.npz"
INPUT_KEY = "imu"


def output_key(name: str) -> str:
    return f"pytorch.{name}"


def read_golden(directory: ModelDirectory) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, Any]] | None:
    """(frames, {output: PyTorch reference}, the manifest's golden record), or None if the directory has none;
    ModelError naming the file if it lacks an array or the shapes disagree."""
    for name, entry in directory.manifest.files.items():
        if entry.role is not FileRole.GOLDEN:
            continue
        path = directory.path / name
        try:
            with np.load(path, allow_pickle=False) as data:
                imu = data[INPUT_KEY]
                reference = {o: data[output_key(o)] for o in directory.manifest.output_names}
        except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise ModelError(f"{path}: not a golden-vector file of this model ({type(exc).__name__}: {exc})") from None
        widths = {o: s.width for o, s in directory.manifest.outputs.items()}
        if imu.ndim != 2 or imu.shape[1] != IMU_CHANNELS or any(
                v.shape != (len(imu), widths[o]) for o, v in reference.items()):
            raise ModelError(f"{path}: shapes {imu.shape} and {[v.shape for v in reference.values()]} do not match "
                             f"the manifest's input [N, {IMU_CHANNELS}] and outputs {widths}")
        return imu, reference, dict(entry.golden or {})
    return None
