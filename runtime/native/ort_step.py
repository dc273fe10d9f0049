"""The T = 1 model step through onnxruntime's C API (``ort_step.c``), for the compiled per-sample path: the same
buffers, bindings and state flip as ``core/stateful_step.StatefulStep`` (which it extends and which stays the
reference), with each call one C call instead of Python's IOBinding. The onnxruntime library is the one the
installed wheel ships for its C API (``onnxruntime/capi/libonnxruntime.so.*``): the same version, on every machine
the wheel exists for, x86_64 and aarch64 alike."""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_INPUT
from imuedge.core.stateful_step import StatefulStep

ERROR_BYTES = 512  # ERROR_BYTES in ort_step.c
ONNX_ELEMENT_TYPES = {np.dtype(np.float32): 1, np.dtype(np.uint8): 2, np.dtype(np.int8): 3, np.dtype(np.int32): 6,
                      np.dtype(np.int64): 7, np.dtype(np.float64): 11}

_runtime_library: tuple[ctypes.CDLL | None, str] | None = None


def onnxruntime_c_library() -> tuple[ctypes.CDLL | None, str]:
    """(the wheel's onnxruntime C library, its path) or (None, why not); loaded once a process (RTLD_LOCAL: its
    symbols stay apart from the Python module's own copy of onnxruntime)."""
    global _runtime_library
    if _runtime_library is None:
        import onnxruntime

        found = sorted((Path(onnxruntime.__file__).parent / "capi").glob("libonnxruntime.so*"))
        if not found:
            _runtime_library = (None, f"onnxruntime {onnxruntime.__version__} ships no libonnxruntime.so in its capi/")
        else:
            try:
                _runtime_library = (ctypes.CDLL(str(found[-1])), str(found[-1]))
            except OSError as exc:
                _runtime_library = (None, f"{found[-1]}: {exc}")
    return _runtime_library


class NativeStatefulStep(StatefulStep):
    """``StatefulStep`` whose ``run`` is ``ie_step_run`` on the C session (opened from ``onnx_path`` with the
    settings of ``core/onnx_session.py``); ``session`` (the Python one) checks the graph and learns the outputs'
    shapes, as for the reference."""

    def __init__(self, lib: ctypes.CDLL, onnx_path: str | Path, session, manifest, chunk_frames: int = 1,
                 where: str | None = None):
        runtime, why = onnxruntime_c_library()
        if runtime is None:
            raise ModelError(f"the onnxruntime C API is not available: {why}")
        error = ctypes.create_string_buffer(ERROR_BYTES)
        self._lib = lib
        self._handle = lib.ie_step_open(ctypes.cast(runtime.OrtGetApiBase, ctypes.c_void_p), str(onnx_path).encode(), error)
        if not self._handle:
            raise ModelError(f"{onnx_path}: onnxruntime's C API cannot open it ({error.value.decode(errors='replace')})")
        self._run_binding = lib.ie_step_run
        super().__init__(session, manifest, chunk_frames, where)
        self.session = None  # the Python session checked the graph and sized the outputs: the C session runs it

    def _bind(self, reads: int, writes: int) -> int:
        inputs = [(IMU_INPUT, self.frames), *((name, self._buffers[reads][name]) for name in self.state_names)]
        outputs = [*zip(self.output_names, self.outputs),
                   *((out, self._buffers[writes][name]) for name, out in zip(self.state_names, self._state_outputs))]
        for is_output, tensors in ((0, inputs), (1, outputs)):
            for index, (name, array) in enumerate(tensors):
                self._bind_tensor(reads, is_output, index, name, array)
        return reads

    def _bind_tensor(self, binding: int, is_output: int, index: int, name: str, array: np.ndarray) -> None:
        if array.dtype not in ONNX_ELEMENT_TYPES or not array.flags.c_contiguous:
            raise ModelError(f"{name}: a {array.dtype} tensor{'' if array.flags.c_contiguous else ' (not contiguous)'} "
                             "cannot be bound to the C step")
        shape = (ctypes.c_int64 * max(1, array.ndim))(*array.shape)
        if self._lib.ie_step_bind(self._handle, binding, is_output, index, name.encode(), array.ctypes.data, array.nbytes,
                                  shape, array.ndim, ONNX_ELEMENT_TYPES[array.dtype]) != 0:
            raise ModelError(f"binding {name} to the C step: {self.error()}")

    def error(self) -> str:
        """Why the last call failed (onnxruntime's message)."""
        return self._lib.ie_step_error(self._handle).decode(errors="replace")

    def run(self, frames: np.ndarray | None = None) -> list[np.ndarray]:
        if frames is not None:
            self.frames[...] = frames
        if self._run_binding(self._handle, self._current) != 0:
            raise ModelError(f"model step: {self.error()}")
        self._current ^= 1
        return self.outputs

    def warm(self) -> None:
        if self._run_binding(self._handle, self._current) != 0:  # writes the other buffer: not current
            raise ModelError(f"model step (warm-up): {self.error()}")

    def close(self) -> None:
        if getattr(self, "_handle", None):
            self._lib.ie_step_free(self._handle)
            self._handle = None

    def __del__(self):
        self.close()
