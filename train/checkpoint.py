"""Model directories written by training: ``checkpoint.pt``, ``config.yaml``, ``metrics.json``.

The checkpoint holds everything needed to rebuild and trust the model: kind and constructor
arguments (nanoGPT style), weights (normalisation statistics are buffers inside them), the
resolved config, the data split, the input conventions (rate, rest calibration), the git commit
and command that made it, the training time, and the final test metrics.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import torch
import yaml

from imuedge.core.atomic_files import replacing_file, write_text_atomic
from imuedge.core.errors import ModelError

CHECKPOINT_FORMAT = 1
CHECKPOINT_FILE = "checkpoint.pt"


def git_commit() -> str:
    """HEAD of the checkout this code runs from, with "+dirty" when it has uncommitted changes."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def save_model_dir(out_dir: str | Path, model: torch.nn.Module, model_args: dict[str, Any], payload: dict[str, Any]) -> Path:
    """Write the model directory; ``payload`` carries config, split, inputs, metrics, timings."""
    from imuedge.train.models.contract import model_identity

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = {
        "format": CHECKPOINT_FORMAT,
        "kind": model.kind,
        "model_args": model_args,
        **model_identity(model),
        "state_dict": model.state_dict(),
        "git_commit": git_commit(),
        "command": " ".join(["imuedge", *sys.argv[1:]]) if Path(sys.argv[0]).name == "imuedge" else " ".join(sys.argv),
        "versions": {"torch": torch.__version__, "python": platform.python_version()},
        **payload,
    }
    with replacing_file(out / CHECKPOINT_FILE, "wb") as f:  # each file whole or not at all (core.atomic_files)
        torch.save(checkpoint, f)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(payload["config"], sort_keys=False))
    summary = {k: checkpoint[k] for k in ("kind", "model_class", "model_output", "git_commit", "command", "versions")}
    summary.update({k: payload[k] for k in ("split", "metrics", "train_time_s", "parameters") if k in payload})
    write_text_atomic(out / "metrics.json", json.dumps(summary, indent=1, allow_nan=True) + "\n")
    return out


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint dict of a model directory (or of a checkpoint file)."""
    path = Path(path)
    file = path / CHECKPOINT_FILE if path.is_dir() else path
    if not file.is_file():
        raise ModelError(f"{path}: no {CHECKPOINT_FILE} (expected a model directory written by `imuedge train`)")
    checkpoint = torch.load(file, map_location="cpu", weights_only=False)
    if checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise ModelError(f"{file}: checkpoint format {checkpoint.get('format')!r}, this imuedge reads {CHECKPOINT_FORMAT}")
    return checkpoint


def load_model(path: str | Path, as_kind: str | None = None) -> tuple[torch.nn.Module, dict[str, Any]]:
    """(model in eval mode, checkpoint dict). ``as_kind="gyro_calibration"`` on a gyro denoiser's checkpoint: its
    learned calibration Ĉω alone, network off (what ``imuedge export --form calibration`` ships)."""
    from imuedge.core.manifest import GYRO_DENOISER_KINDS, ModelKind
    from imuedge.train.models import build_model
    from imuedge.train.models.contract import check_source_unchanged
    from imuedge.train.models.gyro_calibration import GyroCalibration

    checkpoint = load_checkpoint(path)
    model = build_model(checkpoint["kind"], checkpoint["model_args"], checkpoint.get("model_class"),
                        checkpoint.get("model_output", "correction"))
    check_source_unchanged(model, checkpoint.get("model_class_sha256"), str(path))
    try:
        model.load_state_dict(checkpoint["state_dict"])
    except RuntimeError as exc:
        raise ModelError(f"{path}: the weights do not fit {checkpoint.get('model_class', checkpoint['kind'])} built from "
                         f"the checkpoint's arguments ({str(exc).splitlines()[0]})") from None
    if as_kind is None or as_kind == checkpoint["kind"]:
        return model.eval(), checkpoint
    if as_kind == ModelKind.GYRO_CALIBRATION and checkpoint["kind"] in GYRO_DENOISER_KINDS:
        return GyroCalibration.from_denoiser(model), checkpoint
    raise ModelError(f"{path}: a {checkpoint['kind']} checkpoint cannot be loaded as {as_kind!r} (only a gyro "
                     "denoiser's checkpoint gives its calibration alone)")
