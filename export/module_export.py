"""``imuedge export --module pkg.mod:Class --weights W.pt``: a model trained outside imuedge onto the vehicle.

The class is built with ``--args`` (a YAML mapping; the class's defaults otherwise), its weights loaded, and a
checkpoint written beside the model directory (``DIR-checkpoint``) as ``imuedge train`` would write one, holding the
class, its arguments, the hash of its source and the input conventions given here. From there it is exported like
any other checkpoint: converted, checked against the module, golden vectors — and ``parity``, ``bench``,
``quantize``, ``verify`` and ``run`` take the directory as they take any other. There is no test split, so the
deploy gate records that nothing judged it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from imuedge.core.config import read_yaml_mapping
from imuedge.core.errors import ModelError
from imuedge.core.manifest import Manifest
from imuedge.core.rest_calibration import REST_WINDOW_S
from imuedge.train.checkpoint import save_model_dir
from imuedge.train.models.contract import GyroNetwork, build_from_class, check_contract_output


def _weights(path: Path) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise ModelError(f"--weights {path}: no such file")
    try:
        loaded = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds on a file that is not its own
        raise ModelError(f"--weights {path}: not a PyTorch state dict ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, dict) and isinstance(loaded.get("state_dict"), dict):
        loaded = loaded["state_dict"]
    if not isinstance(loaded, dict) or not all(isinstance(v, torch.Tensor) for v in loaded.values()):
        raise ModelError(f"--weights {path}: expected a state dict (torch.save(model.state_dict(), path))")
    return loaded


def build_user_model(class_path: str, args: dict[str, Any], weights: Path, output: str) -> GyroNetwork:
    model = build_from_class(class_path, args, output)
    try:
        model.net.load_state_dict(_weights(weights))
    except RuntimeError as exc:
        raise ModelError(f"--weights {weights}: they do not fit {class_path}({args}) (give its arguments with --args "
                         f"ARGS.yaml): {str(exc).splitlines()[0]}") from None
    model.eval()
    check_contract_output(model, f"--module {class_path}")
    return model


def export_user_module(class_path: str, weights: str | Path, out_dir: str | Path, args_file: str | Path | None = None,
                       rate_hz: float = 100.0, output: str = "correction", rest_calibration: bool = False,
                       rest_window_s: float = REST_WINDOW_S, chunks: tuple[int, ...] = (1, 10)) -> Manifest:
    from imuedge.export.export_model_dir import export_model_dir

    if not rate_hz > 0:
        raise ModelError(f"--rate-hz {rate_hz}: expected a rate > 0")
    args = read_yaml_mapping(args_file) if args_file else {}
    model = build_user_model(class_path, args, Path(weights), output)
    out = Path(out_dir)
    checkpoint_dir = out.parent / f"{out.name}-checkpoint"
    config = {"task": "gyro", "name": out.name, "model": {"class": model.class_path, "args": args, "output": output},
              "data": {"path": None, "rate_hz": rate_hz, "rest_calibration": rest_calibration, "rest_window_s": rest_window_s}}
    payload = {"config": config, "split": {"train": [], "validation": [], "test": []},
               "inputs": {"rate_hz": float(rate_hz), "rest_calibration": rest_calibration, "rest_window_s": rest_window_s},
               "metrics": {}, "trained_outside_imuedge": {"weights": str(Path(weights).resolve())},
               "parameters": sum(p.numel() for p in model.parameters())}
    save_model_dir(checkpoint_dir, model, args, payload)
    # trained elsewhere: no test split to judge it by; the gate records "not judged" (exported_anyway)
    return export_model_dir(checkpoint_dir, out, chunks, allow_worse=True)
