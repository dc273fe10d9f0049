"""Stream IMU frames through an exported step with the state carried (offline tool for quantize/parity).

The vehicle's hot loop is ``imuedge.runtime``; this one favours clarity: a chunk of T frames per
call, every output collected, the tail that does not fill a chunk dropped.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.manifest import IMU_INPUT, Manifest
from imuedge.core.stateful_step import StatefulStep


def stream_outputs(session, manifest: Manifest, imu: np.ndarray, chunk_frames: int,
                   keep_feeds_every_frames: int | None = None) -> tuple[dict[str, np.ndarray], list[dict]]:
    """(N, 6) frames → ({output name: (N − N mod T, width)}, feeds kept every ``keep_feeds_every_frames``)."""
    imu = np.ascontiguousarray(imu, dtype=np.float32)
    step = StatefulStep(session, manifest, chunk_frames)
    frames = len(imu) - len(imu) % chunk_frames
    outputs = {n: np.empty((frames, spec.width), np.float32) for n, spec in manifest.outputs.items()}
    keep_every_chunks = max(1, (keep_feeds_every_frames or 1) // chunk_frames)
    feeds = []
    for index, start in enumerate(range(0, frames, chunk_frames)):
        block = imu[None, start:start + chunk_frames]
        if keep_feeds_every_frames and index % keep_every_chunks == 0:
            feeds.append({**{k: v.copy() for k, v in step.state().items()}, IMU_INPUT: block})  # step's buffers are reused
        for name, value in zip(step.output_names, step.run(block)):
            outputs[name][start:start + chunk_frames] = value[0]
    return outputs, feeds
