"""One streaming step of an exported model, with the state carried and nothing allocated that can be avoided.

The feed dict, the input array and the state arrays are made once; each step writes the frame into
the input array and rebinds the state entries to the step's new state outputs. Everything about the
model — input, output and state names, shapes, initial values — comes from the manifest.
"""

from __future__ import annotations

import numpy as np

from imuedge.errors import ModelError
from imuedge.runtime.model_directory import ModelDirectory, open_session

IMU_INPUT = "imu"


def step_file(directory: ModelDirectory, precision: str, chunk_frames: int = 1):
    role = {"float": "streaming_step", "int8": "streaming_step_int8"}.get(precision)
    if role is None:
        raise ModelError(f"precision {precision!r}: expected 'float' or 'int8'")
    for name, entry in directory.manifest["files"].items():
        if entry.get("role") == role and entry.get("chunk_frames") == chunk_frames:
            return directory.path / name
    raise ModelError(f"{directory.path}: no {precision} step for T = {chunk_frames} (run `imuedge quantize` for int8)")


class ModelStepper:
    def __init__(self, directory: ModelDirectory, precision: str = "float"):
        self.session = open_session(step_file(directory, precision))
        self.output_names = list(directory.manifest["outputs"])
        self._initial = directory.initial_state()
        self._state_names = list(self._initial)
        self._frame = np.zeros((1, 1, 6), np.float32)
        self._feed = {IMU_INPUT: self._frame}
        self.reset()
        self.session.run(None, self._feed)  # the first run allocates and plans: keep it off the first real frame

    def reset(self) -> None:
        """Back to the initial state (after a gap longer than the receptive field)."""
        for name, value in self._initial.items():
            self._feed[name] = value.copy()

    def step(self, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray) -> list[np.ndarray]:
        """Outputs for one frame, each [1, 1, width]; the state moves on only if the step succeeds."""
        self._frame[0, 0, :3] = gyr_rad_s
        self._frame[0, 0, 3:] = acc_m_s2
        result = self.session.run(None, self._feed)
        n = len(self.output_names)
        for name, value in zip(self._state_names, result[n:]):
            self._feed[name] = value
        return result[:n]
