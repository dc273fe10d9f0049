#!/usr/bin/env python3
"""One cross-validation run three ways on this machine — serially, with local worker processes, and on Ray —
timed, and their metrics compared task by task (they must be identical: one training thread per task).

    python scripts/cv_backend_timing.py --config configs/gyro_calibration_broad.yaml --seeds 0 --out out/cv_timing \
        --json docs/cv_backends_broad.json

Each way runs in a fresh output folder (nothing resumed) as its own ``imuedge cv`` process, so the wall time
includes starting Python, torch and (for Ray) a Ray instance of --workers CPUs.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path


def run_cv(config: str, seeds: list[str], out: Path, extra: list[str]) -> tuple[float, dict]:
    shutil.rmtree(out, ignore_errors=True)
    command = [sys.executable, "-m", "imuedge.cli", "cv", "--config", config, "--seeds", *seeds, "--out", str(out), *extra]
    started = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - started, json.loads((out / "cv.json").read_text())


def largest_difference(a: dict, b: dict) -> float:
    """The largest |difference| of any row of any task; inf where the tasks or rows differ, or one failed."""
    if [(r["fold"], r["seed"]) for r in a["runs"]] != [(r["fold"], r["seed"]) for r in b["runs"]]:
        return float("inf")
    worst = 0.0
    for ra, rb in zip(a["runs"], b["runs"]):
        if "failed" in ra or "failed" in rb or ra["total_deg"].keys() != rb["total_deg"].keys():
            return float("inf")
        worst = max([worst] + [abs(ra["total_deg"][k] - rb["total_deg"][k]) for k in ra["total_deg"]])
    return worst


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True)
    p.add_argument("--seeds", nargs="+", default=["0"])
    p.add_argument("--workers", default="2")
    p.add_argument("--out", required=True, help="scratch folder: one subfolder per way, removed first")
    p.add_argument("--json", default=None, help="also write the timings and tables here")
    args = p.parse_args()
    ways = {"serial": [], f"--workers {args.workers}": ["--workers", args.workers],
            f"--backend ray --workers {args.workers}": ["--backend", "ray", "--workers", args.workers]}
    from imuedge.train.cross_validation import format_cv

    started_at = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    results = {}
    for i, (way, extra) in enumerate(ways.items()):
        wall_s, cv = run_cv(args.config, args.seeds, Path(args.out) / f"way{i}", extra)
        results[way] = {"wall_s": wall_s, "cv": cv}
        print(f"{way:28s} {wall_s:7.1f} s", flush=True)
    serial = results["serial"]["cv"]
    print(f"\n{'way':28s} {'wall (s)':>9s} {'× serial':>9s} {'max |Δ| vs serial (°)':>22s}")
    for way, r in results.items():
        r["largest_difference_deg"] = largest_difference(serial, r["cv"])
        print(f"{way:28s} {r['wall_s']:9.1f} {r['wall_s'] / results['serial']['wall_s']:9.2f} {r['largest_difference_deg']:22.3g}")
    print()
    print(format_cv(serial))
    if args.json:
        Path(args.json).write_text(json.dumps({
            "command": " ".join(["python", "scripts/cv_backend_timing.py"] + sys.argv[1:]), "started_utc": started_at,
            "machine": f"{platform.machine()}, {__import__('os').cpu_count()} CPUs", "table": format_cv(serial),
            "ways": {w: {"wall_s": r["wall_s"], "largest_difference_deg": r["largest_difference_deg"],
                         "summary": r["cv"]["summary"], "failed": r["cv"]["failed"]} for w, r in results.items()}},
            indent=1))
    identical = all(r["largest_difference_deg"] == 0.0 for r in results.values())
    print("identical metrics in every way" if identical else "METRICS DIFFER between ways")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
