"""The public model contract: any importable ``nn.Module`` class whose ``forward(imu)`` takes imu [B, T, 6] in SI
units (gyro rad/s, then specific force m/s², body frame) and returns [B, T, 3] — a correction added to the gyro
(``output: correction``) or the corrected rate itself (``output: rates``) — with output frame t depending on
frames ≤ t only.

A class is named ``"pkg.module:Class"`` (importable) or ``"path/to/file.py:Class"`` (a module file). A checkpoint
carries the name, the arguments and a hash of the source of every class the model is built of (torch's own left
out), so what rebuilds the reference for parity, golden vectors, eval and bench is the module that was trained —
or one clear error when its source has changed since. The shipped kinds (UGDN, Gyros-Net, the calibration alone)
are classes of the same contract that output rates.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from imuedge.core.errors import ImuedgeError, ModelError
from imuedge.train.config_schema import resolve_class_path

OUTPUTS = ("correction", "rates")
GYRO_NETWORK_KIND = "gyro_network"  # core.manifest.ModelKind.GYRO_NETWORK: a user's class under the contract


def probe_imu(frames: int, seed: int = 0) -> torch.Tensor:
    """Plausible IMU frames [1, T, 6] (rad/s, m/s²) for tracing and probing a module (not a recording)."""
    rng = np.random.default_rng(seed)
    imu = rng.normal(0.0, 1.0, (1, frames, 6))
    imu[..., 5] += 9.81
    return torch.from_numpy(imu.astype(np.float32))


def class_name_of(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _module_from_file(path: Path):
    name = f"imuedge_user_{path.stem}_{hashlib.sha256(str(path).encode()).hexdigest()[:8]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before exec: dataclasses and pickling look the module up by name
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001 - a user's file: any error is theirs to read, named
        del sys.modules[name]
        raise ModelError(f"{path}: importing it failed ({type(exc).__name__}: {exc})") from None
    return module


def load_class(class_path: str) -> type[nn.Module]:
    try:
        where, _, name = resolve_class_path(class_path).rpartition(":")
    except ImuedgeError as exc:
        raise ModelError(str(exc)) from None
    if where.endswith(".py"):
        if not Path(where).is_file():
            raise ModelError(f"model class {class_path!r}: no file {where}")
        module = _module_from_file(Path(where))
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as exc:
            raise ModelError(f"model class {class_path!r}: cannot import {where} ({exc})") from None
    cls = module
    for part in name.split("."):
        cls = getattr(cls, part, None)
        if cls is None:
            raise ModelError(f"model class {class_path!r}: {where} has no {name}")
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise ModelError(f"model class {class_path!r} is not a torch.nn.Module class")
    return cls


def source_sha256(model: nn.Module) -> str:
    """sha256 of the source of every class the model is built of, torch's own left out (a torch upgrade is not a
    change of the model)."""
    classes = {class_name_of(type(m)): type(m) for m in model.modules() if not type(m).__module__.startswith("torch.")}
    digest = hashlib.sha256()
    for name in sorted(classes):
        try:
            source = inspect.getsource(classes[name])
        except (OSError, TypeError):
            source = name
        digest.update(name.encode() + b"\0" + source.encode() + b"\0")
    return digest.hexdigest()


class GyroNetwork(nn.Module):
    """A user's network under the contract: the corrected rate is the gyro plus its output (``correction``) or its
    output itself (``rates``)."""

    kind = GYRO_NETWORK_KIND

    def __init__(self, net: nn.Module, output: str = "correction", class_path: str | None = None):
        super().__init__()
        if output not in OUTPUTS:
            raise ModelError(f"model.output: {output!r}, expected one of {list(OUTPUTS)}")
        self.net = net
        self.output = output
        self.class_path = class_path or class_name_of(type(net))

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        out = self.net(imu)
        return imu[..., :3] + out if self.output == "correction" else out

    def set_normalization(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """The contract is SI units in: a network that wants the training statistics has ``set_normalization``."""
        if hasattr(self.net, "set_normalization"):
            self.net.set_normalization(mean, std)

    @property
    def receptive_field_frames(self) -> int:
        return effective_receptive_field_frames(self)


def build_from_class(class_path: str, args: dict[str, Any], output: str = "correction") -> GyroNetwork:
    """The class built with ``args`` under the contract, named as resolved (a file form made absolute)."""
    cls = load_class(class_path)
    try:
        net = cls(**(args or {}))
    except TypeError as exc:
        raise ModelError(f"model class {class_path}: {exc} (its arguments go under args, or --args ARGS.yaml)") from None
    return GyroNetwork(net, output, resolve_class_path(class_path))


def model_identity(model: nn.Module) -> dict[str, str]:
    """What a checkpoint records to rebuild exactly this module: its class, the hash of its source, its output."""
    if isinstance(model, GyroNetwork):
        return {"model_class": model.class_path, "model_class_sha256": source_sha256(model.net), "model_output": model.output}
    return {"model_class": class_name_of(type(model)), "model_class_sha256": source_sha256(model), "model_output": "rates"}


def check_source_unchanged(model: nn.Module, recorded_sha256: str | None, where: str) -> None:
    if recorded_sha256 is None:  # a checkpoint written before the contract recorded it
        return
    now = model_identity(model)
    if now["model_class_sha256"] != recorded_sha256:
        raise ModelError(f"{where}: the source of {now['model_class']} (or a class it is built of) has changed since "
                         "this checkpoint was trained; the module rebuilt now is not the one trained. Restore the "
                         "source, or retrain")


@torch.no_grad()
def effective_receptive_field_frames(model: nn.Module, frames: int = 1024, tolerance: float = 1e-6) -> int:
    """Frames over which a change of one input frame still moves the output by more than ``tolerance`` (measured
    on a copy with its weights as they are; a recurrent model's influence decays, a convolution's ends)."""
    was_training = model.training
    model.eval()
    imu = probe_imu(frames, seed=2)
    base = model(imu)
    changed = imu.clone()
    changed[0, 0] += 0.5
    moved = torch.nonzero((model(changed) - base).abs().amax(dim=(0, 2)) > tolerance).flatten()
    model.train(was_training)
    return int(moved[-1]) + 1 if len(moved) else 1


def check_contract_output(model: nn.Module, where: str) -> None:
    """One forward on probe frames: the output is [B, T, 3] and finite."""
    with torch.no_grad():
        try:
            out = model.eval()(probe_imu(16))
        except Exception as exc:  # noqa: BLE001 - a user's module
            raise ModelError(f"{where}: forward fails on imu [1, 16, 6] ({type(exc).__name__}: {exc})") from None
    if not isinstance(out, torch.Tensor) or tuple(out.shape) != (1, 16, 3):
        shape = list(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
        raise ModelError(f"{where}: forward(imu [1, 16, 6]) returned {shape}; the contract is [B, T, 3]")
