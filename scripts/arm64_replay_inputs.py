"""A recording for every shipped model directory, at its own rate, for the aarch64 stage's `imuedge replay`: the
first test recording of the data it was trained on where that data is here (a real dataset, converted to
.imurec.npz), else a simulated one of its preset (100 Hz auv, 500 Hz uav). Prints `NAME RECORDING` lines.

Usage: python scripts/arm64_replay_inputs.py OUT_DIR [models/*/onnx ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from imuedge.core.model_directory import open_model_directory
from imuedge.core.recording_file import write_recording

REPO = Path(__file__).resolve().parents[1]
PRESET_BY_RATE_HZ = {100.0: "auv", 500.0: "uav"}


def _dataset_recording(model_dir: Path):
    """The first test recording of the model's own data (None where that data is not on this machine)."""
    from imuedge.train.datasets.load import iter_recordings

    config_file = model_dir.parent / "config.yaml"
    if not config_file.is_file():
        return None
    data = (yaml.safe_load(config_file.read_text()) or {}).get("data") or {}
    path, test = REPO / str(data.get("path", "")), list(data.get("test") or [])
    if not data.get("path") or not test or not path.exists():
        return None
    for recording in iter_recordings(path):
        if recording.name.startswith(str(test[0])):
            return recording
    return None


def _simulated_recording(rate_hz: float, seed: int = 11):
    from imuedge.firmware_sim.node_ports import simulated_sequence

    preset = PRESET_BY_RATE_HZ.get(round(rate_hz, 6))
    if preset is None:
        raise SystemExit(f"no recording at {rate_hz} Hz: its data is not here and no simulator preset runs at that rate")
    return simulated_sequence(preset, 0.5, seed)


def main(out: Path, model_dirs: list[Path]) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for model_dir in model_dirs:
        name = model_dir.parent.name
        rate_hz = open_model_directory(model_dir).sample_rate_hz
        recording = _dataset_recording(model_dir)
        if recording is not None and abs(recording.rate_hz - rate_hz) > 0.01 * rate_hz:
            recording = None  # the model was trained on it resampled: the simulator's rate instead
        recording = recording if recording is not None else _simulated_recording(rate_hz)
        path = write_recording(recording, out / f"{name}.imurec.npz")
        print(name, path, recording.name, f"{recording.rate_hz:.4g} Hz")
    return 0


if __name__ == "__main__":
    folders = [Path(p) for p in sys.argv[2:]] or sorted((REPO / "models").glob("*/onnx"))
    sys.exit(main(Path(sys.argv[1]), folders))
