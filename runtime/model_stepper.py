"""The vehicle's model step: the T = 1 step for live samples and the largest chunked step for samples
that are not live (the rest window, held-filled gaps), sharing one state. Everything about the model —
input, output and state names, shapes, initial values, which files — comes from the typed manifest.

With the compiled per-sample path's library both steps run through onnxruntime's C API
(``runtime/native/ort_step.py``: the same buffers and state flip, one C call a step, and the process loads one copy
of onnxruntime, not the Python module's too); else through Python's IOBinding. Both give the same bits
(tests/test_native_model_step.py).
"""

from __future__ import annotations

import numpy as np

from imuedge.core.model_directory import ModelDirectory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import StatefulStep


class ModelStepper:
    def __init__(self, directory: ModelDirectory, precision: str = "float", native_library=None):
        """``native_library``: the compiled per-sample path's, whose C step then runs the steps (where the
        onnxruntime wheel ships its C library; else the Python steps, and ``step_api`` says why)."""
        manifest = directory.manifest
        self.output_names = manifest.output_names
        single, self.chunk_frames = directory.step_file(1, precision), max(manifest.step_chunks(precision), default=1)
        chunked = directory.step_file(self.chunk_frames, precision)
        make_step, self.step_api = step_maker(native_library)
        self._single = make_step(single, manifest, 1)
        self._chunk = make_step(chunked, manifest, self.chunk_frames) if self.chunk_frames > 1 else None
        # the first run allocates and plans: keep it off the first real frame
        self._single.run()
        if self._chunk is not None:
            self._chunk.run()
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (after a gap longer than the receptive field)."""
        self._single.reset()

    def step(self, gyr_rad_s: np.ndarray, acc_m_s2: np.ndarray) -> list[np.ndarray]:
        """Outputs for one frame, each [1, 1, width]; the state moves on only if the step succeeds."""
        frame = self._single.frames
        frame[0, 0, :3] = gyr_rad_s
        frame[0, 0, 3:] = acc_m_s2
        return self._single.run()

    def step_chunk(self, frames: np.ndarray) -> list[np.ndarray]:
        """``chunk_frames`` frames (T, 6) at once through the chunked graph (same state as ``step``)."""
        self._chunk.take_state_from(self._single)
        outputs = self._chunk.run(frames.reshape(1, self.chunk_frames, 6))
        self._single.take_state_from(self._chunk)
        return outputs

    def close(self) -> None:
        for step in (self._single, self._chunk):
            close = getattr(step, "close", None)
            if close is not None:
                close()

    def warm_single(self) -> None:
        """After a run of chunked steps (the rest catch-up): one dropped T = 1 run, so the first live step
        after it is not the cold one (seen > 15 ms once on a loaded machine; 40-60 µs warm)."""
        self._single.warm()


def step_maker(native_library):
    """(a function making a step of T frames from its file, which API runs the steps and why): onnxruntime's C API
    where the compiled library is given and the wheel ships its C library — then this process never loads the
    onnxruntime Python module — else Python's IOBinding."""
    if native_library is not None:
        from imuedge.runtime.native.ort_step import NativeStatefulStep, onnxruntime_c_library

        runtime, where = onnxruntime_c_library()
        if runtime is not None:
            def native(path, manifest, chunk_frames: int) -> StatefulStep:
                return NativeStatefulStep(native_library, path, None, manifest, chunk_frames, str(path))

            return native, f"onnxruntime C API ({where})"
        why = where
    else:
        why = "no compiled sample path"

    def python(path, manifest, chunk_frames: int) -> StatefulStep:
        return StatefulStep(open_session(path), manifest, chunk_frames, str(path))

    return python, f"onnxruntime Python IOBinding ({why})"
