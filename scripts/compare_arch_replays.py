"""Compare `imuedge replay` runs of every shipped model on two machines (aarch64 under emulation vs this x86_64):
the same samples sent, and the attitude (each model's own attitude stage), the rate sent and the position within
tolerance — the attitude within 1e-6 rad, float rates within 1e-6 rad/s, int8 rates within the golden tolerance
its manifest records for the corrected rate. Prints a table; exit 1 if any pair is beyond its tolerance.

Usage: python scripts/compare_arch_replays.py out/arm64   (NAME.replay.aarch64.imurec.npz, NAME.replay.x86_64.imurec.npz,
       replay_NAME.x86_64.json there)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from imuedge.core.recording_file import read_recording
from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply

ATTITUDE_TOLERANCE_RAD = 1e-6
FLOAT_TOLERANCE = 1e-6
POSITION_TOLERANCE_M = 1e-4  # float: DPI-LSTM's pose, the window increments' rounding summed over the replay


def _int8_bounds(model_dir: Path, unit_suffix: str) -> list[float]:
    """The manifest's int8 golden tolerances of the outputs in that unit (``_rad_s``, ``_m``)."""
    manifest = json.loads((model_dir / "manifest.json").read_text())
    golden = next((e["golden"] for e in manifest["files"].values() if e.get("golden")), {})
    return [v for per_file in golden.get("int8_max_abs", {}).values() for name, v in per_file.items()
            if name.endswith(unit_suffix)]


def _rate_tolerance(summary: dict, model_dir: Path) -> float:
    bounds = _int8_bounds(model_dir, "_rad_s") if summary.get("precision") == "int8" else []
    return max(bounds) if bounds else FLOAT_TOLERANCE


def _position_tolerance(summary: dict, model_dir: Path, steps: int) -> float:
    """int8: each composed increment within its golden tolerance of the other machine's, summed over the steps
    composed (a DPI-LSTM window each ``increment_window_frames``)."""
    bounds = _int8_bounds(model_dir, "_m") if summary.get("precision") == "int8" else []
    if not bounds:
        return POSITION_TOLERANCE_M
    manifest = json.loads((model_dir / "manifest.json").read_text())
    windows = max(1, steps // int(manifest.get("increment_window_frames") or 1))
    return POSITION_TOLERANCE_M + windows * max(bounds)


def main(folder: Path) -> int:
    rows, failed = [], []
    for arm_file in sorted(folder.glob("*.replay.aarch64.imurec.npz")):
        name = arm_file.name.removesuffix(".replay.aarch64.imurec.npz")
        summary = json.loads((folder / f"replay_{name}.x86_64.json").read_text())
        vehicle = json.loads((folder / f"replay_{name}.aarch64.json").read_text())
        h = vehicle["health"]
        stage = [vehicle["replay"][k] == summary["replay"][k] for k in ("attitude_filter", "vqf_bias_estimation")]
        if vehicle["torch_loaded"] or h["lost_samples"] or h["fallback_steps"] or not all(stage):
            failed.append(f"{name}: the aarch64 replay loaded torch, lost samples, fell back or ran another stage "
                          f"({vehicle['replay']}, lost {h['lost_samples']}, fallback steps {h['fallback_steps']})")
        arm, x86 = read_recording(arm_file), read_recording(folder / f"{name}.replay.x86_64.imurec.npz")
        if arm.n_samples != x86.n_samples or not np.array_equal(arm.extras["sent"], x86.extras["sent"]):
            failed.append(f"{name}: {arm.n_samples} samples on aarch64, {x86.n_samples} on x86_64, or other samples sent")
            continue
        sent = x86.extras["sent"].astype(bool)
        attitude = quat_angle_rad(quat_multiply(quat_conjugate(x86.extras["quat_out"][sent]), arm.extras["quat_out"][sent]))
        checks = [("attitude (rad)", float(np.max(attitude, initial=0.0)), ATTITUDE_TOLERANCE_RAD),
                  ("rate sent (rad/s)", float(np.max(np.abs(arm.extras["rate_out_rad_s"][sent] - x86.extras["rate_out_rad_s"][sent]),
                                                   initial=0.0)),
                   _rate_tolerance(summary, Path(summary["model"]))),
                  ("position (m)", float(np.nanmax(np.abs(arm.extras["position_out_m"][sent] - x86.extras["position_out_m"][sent]),
                                                   initial=0.0)), _position_tolerance(summary, Path(summary["model"]), int(sent.sum())))]
        stage = f"{summary['replay']['attitude_filter']}{'+bias_estimation' if summary['replay']['vqf_bias_estimation'] else ''}"
        for what, difference, tolerance in checks:
            ok = difference <= tolerance
            rows.append(f"| {name} | {summary.get('precision')} | {stage} | {int(sent.sum())} | {what} | {difference:.1e} | "
                        f"{tolerance:.0e} | {'ok' if ok else 'FAIL'} |")
            if not ok:
                failed.append(f"{name} {what}: {difference:.2e} > {tolerance:.0e}")
    if not rows:
        failed.append(f"{folder}: no *.replay.aarch64.imurec.npz to compare")
    print("| model | precision | attitude stage | outputs | output | max abs aarch64 − x86_64 | tolerance | |\n"
          "|---|---|---|---:|---|---:|---:|---|")
    print("\n".join(rows))
    for line in failed:
        print("FAILED:", line, file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
