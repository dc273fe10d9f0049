"""``manifest.json`` of a model directory — the only contract between export/ and runtime/.

Schema-versioned; names every file with its sha256, the streaming I/O (names, shapes, dtypes,
initial values), the chunk sizes exported, the sample rate and input conventions, the receptive
field, the source checkpoint with its metrics, and the versions of the tools that exported it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

# The runtime's reader defines the schema version and the hash; the writer uses the same ones.
from imuedge.runtime.model_directory import SUPPORTED_SCHEMA_VERSION as MANIFEST_SCHEMA_VERSION
from imuedge.runtime.model_directory import sha256_file

MANIFEST_FILE = "manifest.json"


def write_manifest(out_dir: Path, body: dict[str, Any]) -> Path:
    """Write ``manifest.json`` with the schema version and the sha256 of every file it lists."""
    files = {name: {**entry, "sha256": sha256_file(out_dir / name)} for name, entry in body["files"].items()}
    manifest = {"schema_version": MANIFEST_SCHEMA_VERSION, **body, "files": files}
    path = out_dir / MANIFEST_FILE
    path.write_text(json.dumps(manifest, indent=1, allow_nan=False) + "\n")
    return path
