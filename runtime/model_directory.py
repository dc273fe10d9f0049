"""Open a model directory on the vehicle: read ``manifest.json``, refuse anything that does not
match it (schema version, sha256 of every file, sample rate), and build onnxruntime sessions with
one intra-op thread (two threads with spinning gave multi-ms p99 tails here; DESIGN.md).

Everything the runtime knows about a model comes from the manifest; nothing is hard-coded.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.errors import ModelError

SUPPORTED_SCHEMA_VERSION = 1


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@dataclass
class ModelDirectory:
    path: Path
    manifest: dict[str, Any]

    @property
    def sample_rate_hz(self) -> float:
        return float(self.manifest["sample_rate_hz"])

    def initial_state(self) -> dict[str, np.ndarray]:
        """Fresh state tensors, keyed by their graph input names (``X_in``)."""
        return {f"{s['name']}_in": np.full(s["shape"], s["initial_value"], dtype=s["dtype"]) for s in self.manifest["state"]}

    def step_file(self, chunk_frames: int) -> Path:
        for name, entry in self.manifest["files"].items():
            if entry.get("role") == "streaming_step" and entry.get("chunk_frames") == chunk_frames:
                return self.path / name
        raise ModelError(f"{self.path}: no streaming step for T = {chunk_frames} (manifest has {self.manifest['chunk_sizes']})")

    def session(self, chunk_frames: int = 1):
        return open_session(self.step_file(chunk_frames))


def open_session(onnx_path: str | Path):
    """An onnxruntime CPU session with one intra-op and one inter-op thread."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])


def open_model_directory(path: str | Path, expected_rate_hz: float | None = None) -> ModelDirectory:
    """Verify and open ``path``; ModelError names the file and what does not match."""
    path = Path(path)
    manifest_path = path / "manifest.json"
    if not manifest_path.is_file():
        raise ModelError(f"{path}: no manifest.json (expected a directory written by `imuedge export`)")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as exc:
        raise ModelError(f"{manifest_path}: not valid JSON ({exc})") from None
    version = manifest.get("schema_version")
    if version != SUPPORTED_SCHEMA_VERSION:
        raise ModelError(f"{manifest_path}: schema_version {version!r}, this runtime reads {SUPPORTED_SCHEMA_VERSION}")
    for name, entry in manifest["files"].items():
        file = path / name
        if not file.is_file():
            raise ModelError(f"{file}: listed in the manifest but missing")
        actual = sha256_file(file)
        if actual != entry["sha256"]:
            raise ModelError(f"{file}: sha256 {actual[:16]}… does not match the manifest's {entry['sha256'][:16]}… "
                             "(file altered or from another export); refusing to load it")
    if expected_rate_hz is not None and abs(float(manifest["sample_rate_hz"]) - expected_rate_hz) > 1e-6 * expected_rate_hz:
        raise ModelError(f"{path}: model runs at {manifest['sample_rate_hz']} Hz, the source delivers {expected_rate_hz} Hz")
    return ModelDirectory(path, manifest)
