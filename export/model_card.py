"""A model card per model directory (``README.md`` beside the manifest): what the directory ships — the pipeline,
not only the checkpoint's family — for which sensors and rate, the figure that chose it and against what, the data
it was trained and checked on, its precision and why, and where it came from. Written from the manifest alone by
``imuedge export`` and ``imuedge quantize``; ``python -m imuedge.export.model_card models`` rewrites every shipped
directory's card and prints the README's table of them.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

CARD_FILE = "README.md"

FAMILIES = {
    "ugdn": "UGDN gyro denoiser (causal dilated CNN, 2-layer LSTM, learned calibration Ĉω)",
    "gyros_net": "Gyros-Net gyro denoiser (dilated CNN and a learned calibration Ĉω)",
    "gyro_calibration": "a learned gyro calibration Ĉω (scale and misalignment), no network",
    "gyro_network": "a user's gyro network (the model contract)",
    "dpi_lstm": "DPI-LSTM pose estimator (shared LSTM encoder, position and attitude branches)",
}
ATTITUDE_STAGES = {"integrate": "open-loop integration", "mahony": "Mahony filter", "vqf": "VQF 6D",
                   "vqf+bias_estimation": "VQF 6D with its gyro-bias estimation", "vqf9d": "VQF 9D",
                   "vqf9d+bias_estimation": "VQF 9D (magnetometer) with its gyro-bias estimation"}


def _manifest(directory: Path) -> dict[str, Any]:
    return json.loads((directory / "manifest.json").read_text())


def what_it_ships(m: dict[str, Any]) -> str:
    """One line: the pipeline the directory runs (its step and the attitude stage it feeds)."""
    pipeline = m.get("pipeline")
    identity = bool((m.get("learned") or {}).get("identity"))
    step = ("an identity step (the gyro goes on as measured)" if identity
            else f"{FAMILIES.get(m['model_kind'], m['model_kind'])}, {m['form']} form")
    if pipeline:
        stage = ATTITUDE_STAGES.get(pipeline["attitude_filter"], pipeline["attitude_filter"])
        return f"`{pipeline['name']}`: {step} → {stage}"
    if m["model_kind"] == "dpi_lstm":
        return f"{step}: position and attitude from IMU windows"
    return f"{step}: corrected rates (the runtime's estimator.attitude decides the attitude stage)"


def sensors_line(m: dict[str, Any]) -> str:
    chosen = (m.get("pipeline") or {}).get("chosen_by") or {}
    sensors = chosen.get("sensors") or "gyro, accelerometer"
    rest = m.get("input_conventions") or {}
    still = (f"; needs {rest['rest_window_s']:g} s still at start (rest calibration)" if rest.get("rest_calibration")
             else "")
    return f"{sensors} at {m['sample_rate_hz']:.6g} Hz{still}"


def figure_line(m: dict[str, Any]) -> str:
    """The figure that chose what ships, and against what."""
    chosen = (m.get("pipeline") or {}).get("chosen_by")
    gate = m.get("deploy_gate") or {}
    if chosen:
        runs = f"{chosen.get('runs')} runs" + (f", seeds {chosen['seeds']}" if chosen.get("seeds") else "")
        return (f"cross-validated {chosen['metric']} {chosen['value']:.3f} ± {chosen.get('std', float('nan')):.3f} "
                f"({len(chosen.get('folds', []))} folds, {runs}; `{chosen.get('cv')}`)")
    if gate.get("model_value") is not None:
        return (f"{gate['metric']} {gate['model_value']:.3f} against {gate['baseline']} {gate['baseline_value']:.3f} "
                "on the checkpoint's test recordings (one split, not cross-validated)")
    return "no figure recorded"


def _recordings(names: list[str]) -> str:
    return f"{len(names)} ({', '.join(names[:3])}{' …' if len(names) > 3 else ''})" if names else "none"


def model_card(directory: str | Path) -> str:
    directory = Path(directory)
    m = _manifest(directory)
    source = m.get("source_checkpoint") or {}
    split = source.get("split") or {}
    gate = m.get("deploy_gate") or {}
    precision = m.get("precision_choice") or {}
    learned = m.get("learned") or {}
    commit = str(source.get("git_commit") or "unknown")
    provenance = (f"{commit[:12]}, **with uncommitted changes**: the code that trained it is not a commit — retrain "
                  "from a clean checkout before relying on it" if commit.endswith("+dirty") else commit[:12])
    lines = [
        f"# {directory.parent.name if directory.name == 'onnx' else directory.name}",
        "",
        f"**Ships** {what_it_ships(m)}.",
        "",
        "| | |",
        "| --- | --- |",
        f"| sensors and rate | {sensors_line(m)} |",
        f"| chosen by | {figure_line(m)} |",
        f"| why | {gate.get('reason') or ('the gate passed' if gate.get('passes') else 'exported without a passing gate')} |",
        f"| checkpoint trained on | {_recordings(split.get('train', []))} recordings, `{source.get('command', 'unknown')}`"
        + (" (the step ships none of it: it is the identity)" if learned.get("identity") else "") + " |",
        f"| tested on | {_recordings(split.get('test', []))} |",
        f"| precision | {precision.get('default', 'float')}: {precision.get('reason', 'not quantized')} |",
        "| golden vectors | `golden.npz`: simulator frames at the model's rate (not the training data), "
        "checked by `imuedge verify` |",
        f"| learned | {'; '.join(learned.get('warnings', [])) or 'a non-identity step'} |",
        f"| checkpoint | `{source.get('path', '?')}`, git {provenance} |",
        "",
        "Written by imuedge from `manifest.json`; run it with `imuedge run --config CONFIG --set model=THIS_FOLDER`.",
        "",
    ]
    return "\n".join(lines)


def write_model_card(directory: str | Path) -> Path:
    path = Path(directory) / CARD_FILE
    path.write_text(model_card(directory))
    return path


def shipped_table(models_root: str | Path) -> str:
    """The README's table of shipped directories, one row per card."""
    rows = ["| directory | ships | sensors and rate | chosen by |", "| --- | --- | --- | --- |"]
    for directory in sorted(Path(models_root).glob("*/onnx")):
        m = _manifest(directory)
        rows.append(f"| [`{directory.parent.name}`]({directory.relative_to(Path(models_root).parent)}/{CARD_FILE}) | "
                    f"{what_it_ships(m)} | {sensors_line(m)} | {figure_line(m)} |")
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    root = Path(argv[0] if argv else "models")
    for directory in sorted(root.glob("*/onnx")):
        print(f"wrote {write_model_card(directory)}", file=sys.stderr)
    print(shipped_table(root))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
