"""The parity and precision table of docs/export_and_parity.md, from each shipped model's ``parity.json`` (written by
``imuedge parity --json``) and its manifest's ``precision_choice`` (written by ``imuedge quantize``).

Usage: python scripts/parity_table.py [MODELS_DIR]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

_SHORT = {"delta_p_correction_m": "δp", "delta_v_correction_m_s": "δv", "delta_rotvec_correction_rad": "δθ",
          "gyr_corrected_rad_s": ""}


def _errors(variant: dict) -> str:
    return ", ".join(f"{_SHORT.get(name, name)} {e['max_abs']:.1e}".strip() for name, e in variant["errors"].items())


def _metric(variant: dict, metric: str) -> str:
    return f"{variant[metric]:.3f} ({100 * variant['relative_change_vs_onnx_float_T1']:+.2f} %)"


def row(model_dir: Path) -> str:
    parity = json.loads((model_dir / "parity.json").read_text())
    manifest = json.loads((model_dir / "manifest.json").read_text())
    metric, v = parity["metric"], parity["variants"]
    choice = manifest.get("precision_choice") or {}
    chosen = next((r for r in choice.get("candidates", []) if r["chosen"]), None)
    int8 = manifest["files"].get("model.int8.onnx", {})
    ops = "+".join([*int8.get("static_qdq_ops", []), *int8.get("dynamic_ops", [])]) or "nothing (float graph)"
    quantized = bool(int8.get("static_qdq_ops") or int8.get("dynamic_ops"))
    speed = f"{chosen['ratio_vs_float']:.2f}×" if chosen and quantized else "the float file" if chosen else "–"
    return (f"| {model_dir.parent.name} | {parity['frames']:,} | {metric} | {parity['pytorch'][metric]:.3f} | "
            f"{v['onnx_float_T1'][metric]:.3f} | {_metric(v['onnx_int8_T1'], metric)} | {_errors(v['onnx_float_T1'])} | "
            f"{_errors(v['onnx_int8_T1'])} | {ops} | {speed} | {100 * int8.get('size_ratio_vs_float', float('nan')):.0f} % | "
            f"**{choice.get('default', 'float')}** |")


def main() -> None:
    models = Path(sys.argv[1] if len(sys.argv) > 1 else "models")
    print("| model | frames | metric | PyTorch | ONNX float T1 | int8 T1 (vs float) | max error float T1 | max error int8 T1 "
          "| int8 node set | int8 / float step | int8 size | default |")
    print("|---|---:|---|---:|---:|---:|---|---|---|---:|---:|---|")
    for model_dir in sorted(models.glob("*/onnx")):
        if (model_dir / "parity.json").is_file():
            print(row(model_dir))


if __name__ == "__main__":
    main()
