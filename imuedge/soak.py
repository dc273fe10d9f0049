"""``imuedge soak``: the vehicle loop for a long time with faults injected, as a user would leave it running.

The firmware node (its own process) plays a simulated flight or dive over slcan on a pty in real time with
``--faults`` applied (drops, bursts, garbage, clock jumps …); ``imuedge run`` (another process) runs it with
its recording journalled to disk. Reported: the runtime's resident set soon after start (once warm) and at
the end, its growth, every fault count, lost samples, latency and the recording's row count.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from imuedge.live_session import stream_into_runtime

DEFAULT_FAULTS = ("drop=0.001,burst=0.0005,burst_samples=5,duplicate=0.001,reorder=0.001,corrupt=0.001,"
                  "unknown_id=0.001,missing_accel=0.001,saturate=0.0005,time_jump_at_s=120,time_jump_ms=4")
WARM_AFTER_S = 30.0  # the first resident-set figure: after start-up, calibration and the first chunks written


def run_soak(model_dir: str | Path, preset: str, minutes: float, faults: str = DEFAULT_FAULTS,
             work: str | Path | None = None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        work_dir = Path(work or tmp)
        work_dir.mkdir(parents=True, exist_ok=True)
        recording = work_dir / "soak.imurec.npz"
        run = stream_into_runtime(Path(model_dir), ["--preset", preset, "--minutes", str(minutes)], work_dir, "soak",
                                  log={"recording": str(recording)}, node_faults=faults, rss_every_s=1.0)
        summary, rss = run["runtime"], run["rss_mb"]
        warm = next((mb for t, mb in rss if t >= WARM_AFTER_S), rss[0][1] if rss else None)
        end = rss[-1][1] if rss else None
        health = summary["health"]
        return {"model": str(model_dir), "preset": preset, "minutes_of_frames": minutes, "faults": faults,
                "node_injected": run["node"].get("injected"),
                "rss_mb_warm": warm, "rss_mb_end": end, "rss_growth_mb": None if warm is None or end is None else end - warm,
                "peak_rss_mb": summary.get("peak_rss_mb"), "samples_ok": health["samples_ok"],
                "samples_recorded": summary.get("samples_recorded"), "lost_samples": health["lost_samples"],
                "latency_us": summary.get("latency_us"),
                "faults_counted": {k: v for k, v in health.items() if isinstance(v, int) and v and k != "total_faults"}}


def format_soak(result: dict[str, Any]) -> str:
    lat = {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), **(result.get("latency_us") or {})}
    lines = [f"soak: {result['model']} ({result['preset']}), {result['minutes_of_frames']:g} min of frames in real time",
             f"  faults injected by the node: {result['node_injected']}",
             f"  resident set: {result['rss_mb_warm']:.1f} MB after {WARM_AFTER_S:g} s, {result['rss_mb_end']:.1f} MB at the end "
             f"(growth {result['rss_growth_mb']:+.1f} MB), peak {result['peak_rss_mb']:.1f} MB",
             f"  samples ok {result['samples_ok']:,}, recorded {result['samples_recorded']:,}, lost {result['lost_samples']:,}",
             f"  latency µs p50 {lat['p50']:.0f} p99 {lat['p99']:.0f} max {lat['max']:.0f}",
             "  counted: " + ", ".join(f"{k} {v:,}" for k, v in result["faults_counted"].items())]
    return "\n".join(lines)
