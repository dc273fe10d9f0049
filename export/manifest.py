"""``manifest.json`` of a model directory — the only contract between export/ and runtime/.

Schema-versioned; names every file with its sha256, the streaming I/O (names, shapes, dtypes,
initial values), the chunk sizes exported, the sample rate and input conventions, the receptive
field, the source checkpoint with its metrics, and the versions of the tools that exported it.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

MANIFEST_SCHEMA_VERSION = 1
MANIFEST_FILE = "manifest.json"


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(out_dir: Path, body: dict[str, Any]) -> Path:
    """Write ``manifest.json`` with the schema version and the sha256 of every file it lists."""
    files = {name: {**entry, "sha256": sha256_file(out_dir / name)} for name, entry in body["files"].items()}
    manifest = {"schema_version": MANIFEST_SCHEMA_VERSION, **body, "files": files}
    path = out_dir / MANIFEST_FILE
    path.write_text(json.dumps(manifest, indent=1, allow_nan=False) + "\n")
    return path
