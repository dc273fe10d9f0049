"""Open a model directory: parse its typed manifest once, refuse anything that does not match it
(the manifest's own sha256, schema, field types, sha256 of every file, sample rate), and find its files by role.

Everything the runtime knows about a model comes from the manifest; nothing is hard-coded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imuedge.core.errors import ModelError
from imuedge.core.manifest import MANIFEST_FILE, Manifest, Precision, check_manifest_hash, read_manifest, sha256_file


@dataclass(frozen=True)
class ModelDirectory:
    path: Path
    manifest: Manifest

    @property
    def sample_rate_hz(self) -> float:
        return self.manifest.sample_rate_hz

    def initial_state(self) -> dict[str, np.ndarray]:
        return self.manifest.initial_state()

    def step_file(self, chunk_frames: int = 1, precision: Precision | str = Precision.FLOAT) -> Path:
        name = self.manifest.step_file_name(precision, chunk_frames)
        if name is None:
            hint = " (run `imuedge quantize` for int8)" if Precision(precision) is Precision.INT8 else ""
            raise ModelError(f"{self.path}: no {Precision(precision).value} step for T = {chunk_frames} "
                             f"(this directory has T = {self.manifest.step_chunks(precision)}){hint}")
        return self.path / name


def open_model_directory(path: str | Path, expected_rate_hz: float | None = None) -> ModelDirectory:
    """Verify and open ``path``; ModelError names the file and what does not match."""
    path = Path(path)
    manifest_path = path / MANIFEST_FILE
    if not manifest_path.is_file():
        raise ModelError(f"{path}: no {MANIFEST_FILE} (expected a directory written by `imuedge export`)")
    check_manifest_hash(path)
    manifest = read_manifest(manifest_path)
    for name, entry in manifest.files.items():
        file = path / name
        if not file.is_file():
            raise ModelError(f"{file}: listed in the manifest but missing")
        actual = sha256_file(file)
        if actual != entry.sha256:
            raise ModelError(f"{file}: sha256 {actual[:16]}… does not match the manifest's {str(entry.sha256)[:16]}… "
                             "(file altered or from another export); refusing to load it")
    if expected_rate_hz is not None and abs(manifest.sample_rate_hz - expected_rate_hz) > 1e-6 * expected_rate_hz:
        raise ModelError(f"{path}: model runs at {manifest.sample_rate_hz} Hz, the source delivers {expected_rate_hz} Hz")
    return ModelDirectory(path, manifest)
