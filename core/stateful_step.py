"""A streaming step with its state fed back: the one copy of that loop (runtime, export and bench use it).

The feed dict is built once: the frame input plus every state tensor under its ``X_in`` name. Each
``run`` rebinds the state entries to the step's ``X_out`` results, so the state moves on only when
the call succeeds; nothing else is allocated per call.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.manifest import IMU_CHANNELS, IMU_INPUT, Manifest


class StatefulStep:
    def __init__(self, session, manifest: Manifest, chunk_frames: int = 1):
        self.session = session
        self.chunk_frames = chunk_frames
        self.output_names = manifest.output_names
        self._n_outputs = len(self.output_names)
        self._initial = manifest.initial_state()
        self.state_names = list(self._initial)
        self.frames = np.zeros((1, chunk_frames, IMU_CHANNELS), np.float32)  # written in place by callers
        self.feed: dict[str, np.ndarray] = {IMU_INPUT: self.frames}
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (start, or after a gap longer than the receptive field)."""
        for name, value in self._initial.items():
            self.feed[name] = value.copy()

    def run(self, frames: np.ndarray | None = None) -> list[np.ndarray]:
        """Outputs [1, T, width] for ``frames`` [1, T, 6] (default: ``self.frames`` as written); state carried."""
        self.feed[IMU_INPUT] = self.frames if frames is None else frames
        result = self.session.run(None, self.feed)
        for name, value in zip(self.state_names, result[self._n_outputs:]):
            self.feed[name] = value
        return result[:self._n_outputs]

    def warm(self) -> None:
        """One run whose results are dropped (the state stays): brings this session's buffers and code back
        into the caches after another session ran for a while, so the next real step is not the slow one."""
        self.session.run(None, self.feed)

    def take_state_from(self, other: StatefulStep) -> None:
        """Continue from ``other``'s state (a chunked and a T = 1 step of one model share it)."""
        for name in self.state_names:
            self.feed[name] = other.feed[name]

    def state(self) -> dict[str, np.ndarray]:
        return {name: self.feed[name] for name in self.state_names}
