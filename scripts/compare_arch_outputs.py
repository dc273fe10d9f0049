"""Compare `imuedge verify --save-outputs` of two machines (aarch64 under emulation vs this x86_64), per model, step
file and output: float files within 1e-6, int8 files within the tolerance their manifest records. Prints the
README's table; exit 1 if any pair is beyond its tolerance.

Usage: python scripts/compare_arch_outputs.py out/arm64   (reads NAME.aarch64.npz and NAME.x86_64.npz there)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

FLOAT_TOLERANCE = 1e-6


def main(folder: Path) -> int:
    rows, failed = [], []
    for arm_file in sorted(folder.glob("*.aarch64.npz")):
        name = arm_file.name.removesuffix(".aarch64.npz")
        report = json.loads((folder / f"verify_{name}.x86_64.json").read_text())
        int8 = report["golden"].get("int8_max_abs", {})
        with np.load(arm_file) as arm, np.load(folder / f"{name}.x86_64.npz") as x86:
            if sorted(arm.files) != sorted(x86.files):
                failed.append(f"{name}: different outputs saved ({sorted(arm.files)} vs {sorted(x86.files)})")
                continue
            for key in sorted(arm.files):
                step_file, output = key.split(":", 1)
                difference = float(np.max(np.abs(arm[key].astype(np.float64) - x86[key])))
                tolerance = int8[step_file][output] if "int8" in step_file else FLOAT_TOLERANCE
                ok = difference <= tolerance
                rows.append(f"| {name} | {step_file} | {output} | {difference:.1e} | {tolerance:.1e} | {'ok' if ok else 'FAIL'} |")
                if not ok:
                    failed.append(f"{name} {key}: {difference:.2e} > {tolerance:.2e}")
    if not rows:
        failed.append(f"{folder}: no *.aarch64.npz to compare")
    print("| model | step file | output | max abs aarch64 − x86_64 | tolerance | |\n|---|---|---|---:|---:|---|")
    print("\n".join(rows))
    for line in failed:
        print("FAILED:", line, file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
