"""Two exports of the same models side by side: nodes per T = 1 step (as written, and after onnxruntime's own
graph optimisation) and the back-to-back step time p50, both run as the runtime runs them (``core/stateful_step.py``
on ``core/onnx_session.py``), alternated in rounds so both see the same machine, beside the floor graph.

Usage: python scripts/compare_step_graphs.py OLD_MODELS_DIR NEW_MODELS_DIR [CALLS] [ROUNDS]
       (each holding NAME/ model directories, or NAME/onnx/ as models/ does; names present in both are compared)
Example, the model directories of an earlier revision REV against this checkout's:
    mkdir -p /tmp/old && git archive REV models | tar -x -C /tmp/old --strip-components=1
    python scripts/compare_step_graphs.py /tmp/old models
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx

from imuedge.core.call_timing import time_calls
from imuedge.core.model_directory import open_model_directory
from imuedge.core.onnx_session import open_session
from imuedge.core.stateful_step import StatefulStep
from imuedge.export.floor_model import write_floor_model


def model_dirs(root: Path) -> dict[str, Path]:
    found = {}
    for candidate in sorted(root.iterdir()):
        directory = candidate / "onnx" if (candidate / "onnx" / "manifest.json").is_file() else candidate
        if (directory / "manifest.json").is_file():
            found[candidate.name] = directory
    return found


def optimised_node_count(path: Path) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        target = Path(tmp) / "optimised.onnx"

        def keep_optimised(options, ort):
            options.optimized_model_filepath = str(target)
            options.log_severity_level = 3  # its warning about hardware-specific nodes: known, this file is only counted

        open_session(path, keep_optimised)
        return len(onnx.load(str(target)).graph.node)


def step_p50_us(step: StatefulStep, calls: int) -> float:
    return float(np.median(time_calls(step.run, calls, warmup=200)) * 1e6)


def main() -> None:
    old_root, new_root = Path(sys.argv[1]), Path(sys.argv[2])
    calls = int(sys.argv[3]) if len(sys.argv) > 3 else 3000
    rounds = int(sys.argv[4]) if len(sys.argv) > 4 else 5
    old, new = model_dirs(old_root), model_dirs(new_root)
    names = [n for n in new if n in old]
    steps, rows = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            row = rows[name] = {}
            for label, directory in (("old", open_model_directory(old[name])), ("new", open_model_directory(new[name]))):
                path = directory.step_file(1)
                row[f"{label}_nodes"] = len(onnx.load(str(path)).graph.node)
                row[f"{label}_nodes_optimised"] = optimised_node_count(path)
                steps[name, label] = StatefulStep(open_session(path), directory.manifest)
            floor_path = Path(tmp) / f"{name}.floor.onnx"
            write_floor_model(open_model_directory(new[name]).manifest, 1, floor_path)
            steps[name, "floor"] = StatefulStep(open_session(floor_path), open_model_directory(new[name]).manifest)
        times = {key: [] for key in steps}
        for _ in range(rounds):
            for key, step in steps.items():
                times[key].append(step_p50_us(step, calls))
    print(f"T = 1 step, p50 µs (median of {rounds} rounds of {calls} back-to-back calls, alternated)")
    print("| model | nodes old → new (after onnxruntime) | old µs | new µs | new / old | floor µs | old / floor | new / floor |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for name in names:
        o, n, f = (float(np.median(times[name, label])) for label in ("old", "new", "floor"))
        r = rows[name]
        print(f"| {name} | {r['old_nodes']} → {r['new_nodes']} ({r['old_nodes_optimised']} → {r['new_nodes_optimised']}) "
              f"| {o:.1f} | {n:.1f} | {n / o:.2f} | {f:.1f} | {o / f:.2f}× | {n / f:.2f}× |")


if __name__ == "__main__":
    main()
