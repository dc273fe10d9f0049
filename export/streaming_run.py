"""Stream IMU frames through an exported step with the state carried (offline tool for quantize/parity).

The vehicle's hot loop is ``imuedge.runtime``; this one favours clarity: a chunk of T frames per
``session.run``, every output collected, the tail that does not fill a chunk dropped.
"""

from __future__ import annotations

import numpy as np

from imuedge.export.streaming_onnx import IMU_INPUT
from imuedge.runtime.model_directory import ModelDirectory


def stream_outputs(session, directory: ModelDirectory, imu: np.ndarray, chunk_frames: int,
                   keep_feeds_every_frames: int | None = None) -> tuple[dict[str, np.ndarray], list[dict]]:
    """(N, 6) frames → ({output name: (N − N mod T, width)}, feeds kept every ``keep_feeds_every_frames``)."""
    imu = np.ascontiguousarray(imu, dtype=np.float32)
    state = directory.initial_state()
    state_in = list(state)
    output_names = list(directory.manifest["outputs"])
    frames = len(imu) - len(imu) % chunk_frames
    outputs = {n: np.empty((frames, directory.manifest["outputs"][n]["shape"][-1]), np.float32) for n in output_names}
    keep_every_chunks = max(1, (keep_feeds_every_frames or 1) // chunk_frames)
    feeds = []
    for index, start in enumerate(range(0, frames, chunk_frames)):
        feed = {IMU_INPUT: imu[None, start:start + chunk_frames], **state}
        if keep_feeds_every_frames and index % keep_every_chunks == 0:
            feeds.append(feed)
        result = session.run(None, feed)
        for name, value in zip(output_names, result):
            outputs[name][start:start + chunk_frames] = value[0]
        state = dict(zip(state_in, result[len(output_names):]))
    return outputs, feeds
