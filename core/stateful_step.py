"""A streaming step with its state fed back: the one copy of that step (runtime, export and bench use it), and the
one offline loop that streams a recording through it (``stream_through``: export, quantize, parity, verify).

Everything a call touches is allocated once, here, and bound to the session with onnxruntime's IOBinding:
the frame input, every model output, and the state in two buffers, A and B. Binding 0 reads state A and
writes state B, binding 1 the reverse; each successful call flips which is current. So a call allocates
nothing, copies nothing and builds no feed dict (30 % cheaper than ``session.run`` per T = 1 step here:
docs/bench_results.json), and the state moves on only when the call succeeds — a call that raises may
have half-written the other buffer, which is not current and is overwritten by the next call.

What ``run`` returns are those preallocated output arrays: valid until the next call, so a caller that
keeps a value copies it (the runtime copies each sample's row out at once).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_CHANNELS, IMU_INPUT, Manifest


def check_step_matches(session, manifest: Manifest, chunk_frames: int, where: str) -> None:
    """The graph is the step the manifest lists: ``imu`` [1, T, 6] with this T, the state in and out by name and
    shape, every output by name. ModelError naming the file otherwise (a valid model of another shape, or the
    T = 1 step copied in as the T = 10 one, would fail at its first call or, worse, run)."""
    check_signature_matches({i.name: i.shape for i in session.get_inputs()}, {o.name: o.shape for o in session.get_outputs()},
                            manifest, chunk_frames, where)


def check_signature_matches(inputs: dict, outputs: dict, manifest: Manifest, chunk_frames: int, where: str) -> None:
    """``check_step_matches`` on the graph's inputs and outputs as name → shape (an int a fixed dimension, anything
    else a symbolic one), whichever API read them."""
    expected_inputs = {IMU_INPUT: [1, chunk_frames, IMU_CHANNELS], **{s.input_name: list(s.shape) for s in manifest.state}}
    expected_outputs = set(manifest.output_names) | {s.output_name for s in manifest.state}
    if set(inputs) != set(expected_inputs) or not expected_outputs <= set(outputs):
        raise ModelError(f"{where}: the graph's inputs {sorted(inputs)} and outputs {sorted(outputs)} are not the manifest's "
                         f"({sorted(expected_inputs)} → {sorted(expected_outputs)})")
    for name, shape in expected_inputs.items():
        actual = inputs[name]
        fixed = [d for d in actual if isinstance(d, int)]
        if len(actual) != len(shape) or any(isinstance(a, int) and a != e for a, e in zip(actual, shape)) or not fixed:
            raise ModelError(f"{where}: input {name} has shape {actual}, the manifest's step of T = {chunk_frames} "
                             f"takes {shape}")


class StatefulStep:
    def __init__(self, session, manifest: Manifest, chunk_frames: int = 1, where: str | None = None):
        if where is not None:
            check_step_matches(session, manifest, chunk_frames, where)
        self.session = session
        self.chunk_frames = chunk_frames
        self.output_names = manifest.output_names
        self._initial = manifest.initial_state()
        self.state_names = list(self._initial)  # the graph's input names (X_in)
        self._state_outputs = [spec.output_name for spec in manifest.state]  # X_out, in the same order
        self.frames = np.zeros((1, chunk_frames, IMU_CHANNELS), np.float32)  # written in place by callers
        self._buffers = [{k: v.copy() for k, v in self._initial.items()} for _ in range(2)]
        self.outputs = self._allocate_outputs()
        self._bindings = [self._bind(reads=i, writes=1 - i) for i in range(2)]
        self._current = 0

    def _allocate_outputs(self) -> list[np.ndarray]:
        """One plain run learns each output's shape and dtype (the manifest gives widths, not int8 graphs' types)."""
        result = self.session.run(self.output_names, {IMU_INPUT: self.frames, **self._initial})
        return [np.empty_like(value) for value in result]

    def _bind(self, reads: int, writes: int):
        binding = self.session.io_binding()
        binding.bind_cpu_input(IMU_INPUT, self.frames)
        for name in self.state_names:
            binding.bind_cpu_input(name, self._buffers[reads][name])
        for name, buffer in zip(self.output_names, self.outputs):
            _bind_output(binding, name, buffer)
        for name, output_name in zip(self.state_names, self._state_outputs):
            _bind_output(binding, output_name, self._buffers[writes][name])
        return binding

    def reset(self) -> None:
        """Back to the initial state (start, or after a gap longer than the receptive field)."""
        for name, value in self._initial.items():
            self._buffers[self._current][name][...] = value

    def run(self, frames: np.ndarray | None = None) -> list[np.ndarray]:
        """Outputs [1, T, width] for ``frames`` [1, T, 6] (default: ``self.frames`` as written); state carried."""
        if frames is not None:
            self.frames[...] = frames
        self.session.run_with_iobinding(self._bindings[self._current])
        self._current ^= 1
        return self.outputs

    def warm(self) -> None:
        """One run whose results are dropped (the state stays): brings this session's buffers and code back
        into the caches after another session ran for a while, so the next real step is not the slow one."""
        self.session.run_with_iobinding(self._bindings[self._current])  # writes the other buffer: not current

    def take_state_from(self, other: StatefulStep) -> None:
        """Continue from ``other``'s state (a chunked and a T = 1 step of one model share it): copied in."""
        mine, theirs = self._buffers[self._current], other.state()
        for name in self.state_names:
            mine[name][...] = theirs[name]

    def state(self) -> dict[str, np.ndarray]:
        """The current state arrays (overwritten by the call after next: copy what you keep)."""
        return self._buffers[self._current]


def _bind_output(binding, name: str, buffer: np.ndarray) -> None:
    binding.bind_output(name, "cpu", 0, buffer.dtype, list(buffer.shape), buffer.ctypes.data)


class StreamedOutputs(NamedTuple):
    outputs: dict[str, np.ndarray]  # output name → (N − N mod T, width)
    feeds: list[dict]  # the step's inputs kept every ``keep_feeds_every_frames`` (quantization's calibration)
    call_us: np.ndarray | None  # µs per call, where timed


def stream_through(session, manifest: Manifest, imu: np.ndarray, chunk_frames: int,
                   keep_feeds_every_frames: int | None = None, timed: bool = False, where: str | None = None,
                   step: StatefulStep | None = None) -> StreamedOutputs:
    """(N, 6) frames through a step of T = ``chunk_frames``, state carried, every output collected (the tail that
    does not fill a chunk is dropped): the offline loop of export, quantize, parity, golden vectors and verify.
    ``step``: one made already (the runtime's start check streams through the step the run will use)."""
    imu = np.ascontiguousarray(imu, dtype=np.float32)
    step = step if step is not None else StatefulStep(session, manifest, chunk_frames, where)
    frames = len(imu) - len(imu) % chunk_frames
    outputs = {n: np.empty((frames, spec.width), np.float32) for n, spec in manifest.outputs.items()}
    call_us = np.empty(frames // chunk_frames) if timed else None
    keep_every_chunks = max(1, (keep_feeds_every_frames or 1) // chunk_frames)
    feeds = []
    for index, start in enumerate(range(0, frames, chunk_frames)):
        block = imu[None, start:start + chunk_frames]
        if keep_feeds_every_frames and index % keep_every_chunks == 0:
            feeds.append({**{k: v.copy() for k, v in step.state().items()}, IMU_INPUT: block})  # step's buffers are reused
        began_ns = time.perf_counter_ns()
        values = step.run(block)
        if call_us is not None:
            call_us[index] = (time.perf_counter_ns() - began_ns) / 1e3
        for name, value in zip(step.output_names, values):
            outputs[name][start:start + chunk_frames] = value[0]
    return StreamedOutputs(outputs, feeds, call_us)
