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


def _largest_chunk(directory: ModelDirectory, precision: str) -> int:
    role = "streaming_step" if precision == "float" else "streaming_step_int8"
    chunks = [e["chunk_frames"] for e in directory.manifest["files"].values() if e.get("role") == role]
    return max(chunks, default=1)


class ModelStepper:
    def __init__(self, directory: ModelDirectory, precision: str = "float"):
        self.session = open_session(step_file(directory, precision))
        self.chunk_frames = _largest_chunk(directory, precision)
        self._chunk_session = open_session(step_file(directory, precision, self.chunk_frames)) if self.chunk_frames > 1 else None
        self.output_names = list(directory.manifest["outputs"])
        self._initial = directory.initial_state()
        self._state_names = list(self._initial)
        self._frame = np.zeros((1, 1, 6), np.float32)
        self._feed = {IMU_INPUT: self._frame}
        self.reset()
        self.session.run(None, self._feed)  # the first run allocates and plans: keep it off the first real frame
        if self._chunk_session is not None:
            self._chunk_session.run(None, {**self._feed, IMU_INPUT: np.zeros((1, self.chunk_frames, 6), np.float32)})

    def reset(self) -> None:
        """Back to the initial state (after a gap longer than the receptive field)."""
        for name, value in self._initial.items():
            self._feed[name] = value.copy()

    def step(self, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray) -> list[np.ndarray]:
        """Outputs for one frame, each [1, 1, width]; the state moves on only if the step succeeds."""
        self._frame[0, 0, :3] = gyr_rad_s
        self._frame[0, 0, 3:] = acc_m_s2
        return self._run(self.session, self._feed)

    def step_chunk(self, frames: np.ndarray) -> list[np.ndarray]:
        """``chunk_frames`` frames (T, 6) at once through the chunked graph (same state as ``step``)."""
        feed = dict(self._feed)
        feed[IMU_INPUT] = frames.reshape(1, self.chunk_frames, 6)
        outputs = self._run(self._chunk_session, feed)
        for name in self._state_names:
            self._feed[name] = feed[name]
        return outputs

    def _run(self, session, feed) -> list[np.ndarray]:
        result = session.run(None, feed)
        n = len(self.output_names)
        for name, value in zip(self._state_names, result[n:]):
            feed[name] = value
        return result[:n]
