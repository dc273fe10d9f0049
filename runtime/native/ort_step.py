"""The T = 1 model step through onnxruntime's C API (``ort_step.c``), for the compiled per-sample path: the same
buffers, bindings and state flip as ``core/stateful_step.StatefulStep`` (which it extends and which stays the
reference), with each call one C call instead of Python's IOBinding. The onnxruntime library is the one the
installed wheel ships for its C API (``onnxruntime/capi/libonnxruntime.so.*``): the same version, on every machine
the wheel exists for, x86_64 and aarch64 alike."""

from __future__ import annotations

import ctypes
import importlib.util
from pathlib import Path

import numpy as np

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_INPUT
from imuedge.core.stateful_step import StatefulStep, check_signature_matches

ERROR_BYTES = 512  # ERROR_BYTES in ort_step.c
ONNX_ELEMENT_TYPES = {np.dtype(np.float32): 1, np.dtype(np.uint8): 2, np.dtype(np.int8): 3, np.dtype(np.int32): 6,
                      np.dtype(np.int64): 7, np.dtype(np.float64): 11}

MAX_DIMS = 8
NAME_BYTES = 256

_runtime_library: tuple[ctypes.CDLL | None, str] | None = None


def onnxruntime_c_library() -> tuple[ctypes.CDLL | None, str]:
    """(the wheel's onnxruntime C library, its path) or (None, why not); loaded once a process. Found without
    importing the onnxruntime package: a run whose steps all go through the C API loads one copy of onnxruntime,
    not the Python module's too (≈ 30 MB of resident memory less)."""
    global _runtime_library
    if _runtime_library is None:
        spec = importlib.util.find_spec("onnxruntime")
        folder = Path(spec.submodule_search_locations[0]) / "capi" if spec and spec.submodule_search_locations else None
        found = sorted(folder.glob("libonnxruntime.so*")) if folder is not None else []
        if not found:
            _runtime_library = (None, f"the onnxruntime wheel ({folder or 'not installed'}) ships no libonnxruntime.so")
        else:
            try:
                _runtime_library = (ctypes.CDLL(str(found[-1])), str(found[-1]))
            except OSError as exc:
                _runtime_library = (None, f"{found[-1]}: {exc}")
    return _runtime_library


ELEMENT_DTYPES = {code: dtype for dtype, code in ONNX_ELEMENT_TYPES.items()}


class NativeStatefulStep(StatefulStep):
    """``StatefulStep`` whose ``run`` is ``ie_step_run`` on the C session (opened from ``onnx_path`` with the
    settings of ``core/onnx_session.py``), the graph checked against the manifest and its outputs sized from what
    the C API says of it (``session``: None, or a Python session that does it, as for the reference)."""

    def __init__(self, lib: ctypes.CDLL, onnx_path: str | Path, session, manifest, chunk_frames: int = 1,
                 where: str | None = None):
        runtime, why = onnxruntime_c_library()
        if runtime is None:
            raise ModelError(f"the onnxruntime C API is not available: {why}")
        error = ctypes.create_string_buffer(ERROR_BYTES)
        self._lib = lib
        self._handle = lib.ie_step_open(ctypes.cast(runtime.OrtGetApiBase, ctypes.c_void_p), str(onnx_path).encode(), error)
        if not self._handle:
            reason = error.value.decode(errors="replace").strip().splitlines()
            raise ModelError(f"{onnx_path}: onnxruntime cannot load it (C API {reason[0][:300] if reason else '?'})")
        self._run_binding = lib.ie_step_run
        self._signature = self._describe()
        if session is None and where is not None:
            check_signature_matches(*({name: shape for name, (shape, _) in side.items()} for side in self._signature),
                                    manifest, chunk_frames, where)
            where = None  # checked
        super().__init__(session, manifest, chunk_frames, where)
        self.session = None  # the C session runs it

    def _describe(self) -> tuple[dict, dict]:
        """The graph's inputs and outputs as the C API reads them: name → (shape, numpy dtype); a symbolic
        dimension is its name's place holder "?"."""
        sides = []
        name, element = ctypes.create_string_buffer(NAME_BYTES), ctypes.c_int()
        dims = (ctypes.c_int64 * MAX_DIMS)()
        for is_output in (0, 1):
            count = self._lib.ie_step_count(self._handle, is_output)
            if count < 0:
                raise ModelError(f"reading the graph: {self.error()}")
            side = {}
            for index in range(count):
                rank = self._lib.ie_step_describe(self._handle, is_output, index, name, NAME_BYTES, ctypes.byref(element),
                                                  dims, MAX_DIMS)
                if rank < 0:
                    raise ModelError(f"reading the graph: {self.error()}")
                shape = [int(d) if d >= 0 else "?" for d in dims[:rank]]
                side[name.value.decode()] = (shape, ELEMENT_DTYPES.get(element.value))
            sides.append(side)
        return sides[0], sides[1]

    def _allocate_outputs(self) -> list[np.ndarray]:
        """Each output's buffer from the graph's own shape and type (a symbolic dimension is the step's T where it
        is the time axis, else 1) — no run needed."""
        outputs = self._signature[1]
        buffers = []
        for name in self.output_names:
            shape, dtype = outputs[name]
            if dtype is None:
                raise ModelError(f"output {name}: an element type the C step does not bind")
            sized = [d if isinstance(d, int) else (self.chunk_frames if axis == 1 else 1) for axis, d in enumerate(shape)]
            buffers.append(np.zeros(sized, dtype))
        return buffers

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
