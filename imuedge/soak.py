"""``imuedge soak``: the vehicle loop for a long time with faults injected, as a user would leave it running.

The firmware node (its own process) plays a simulated flight or dive over slcan on a pty in real time with
``--faults`` applied (drops, bursts, stalls, garbage lines, duplicates, a clock reset …); ``imuedge run``
(another process) runs it with its recording journalled to disk, a status file, and its CAN log on a small
filesystem of its own that fills up during the run (a tmpfs, mounted here when run as root; otherwise the
report says the disk-full fault was not injected). When the node has sent its last sample the runtime is
killed with SIGKILL, as a power cut would: the report gives its resident set once warm and at the end, the
counts from its status file (at most one period old), and how much of the run the recovered journal holds.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from imuedge.live_session import stream_into_runtime

DEFAULT_FAULTS = ("drop=0.001,burst=0.0005,burst_samples=5,duplicate=0.001,reorder=0.001,corrupt=0.001,"
                  "unknown_id=0.001,missing_accel=0.001,saturate=0.0005,garbage=0.001,stall=0.0001,stall_ms=80,"
                  "time_jump_at_s=120,time_jump_ms=-300")
WARM_AFTER_S = 30.0  # the first resident-set figure: after start-up, calibration and the first chunks written
SMALL_DISK_MB = 8  # the CAN log's filesystem: full after a few minutes of 500 Hz frames


@contextmanager
def small_filesystem(directory: Path, size_mb: int):
    """A tmpfs of ``size_mb`` at ``directory`` (root only); yields None with the reason where it cannot be made."""
    directory.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        yield "not injected: mounting a small filesystem needs root"
        return
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(directory)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        yield f"not injected: mount failed ({made.stderr.strip()})"
        return
    try:
        yield None
    finally:
        subprocess.run(["umount", "-l", str(directory)], capture_output=True)


def run_soak(model_dir: str | Path, preset: str, minutes: float, faults: str = DEFAULT_FAULTS,
             work: str | Path | None = None, log_disk_mb: int = SMALL_DISK_MB) -> dict[str, Any]:
    from imuedge.runtime.run_recorder import recording_from_journal

    with tempfile.TemporaryDirectory() as tmp:
        work_dir = Path(work or tmp)
        work_dir.mkdir(parents=True, exist_ok=True)
        recording, status = work_dir / "soak.imurec.npz", work_dir / "soak_status.json"
        with small_filesystem(work_dir / "small_disk", log_disk_mb) as not_filled:
            log = {"recording": str(recording), "status": str(status), "can_log": str(work_dir / "small_disk" / "soak.blf")}
            run = stream_into_runtime(Path(model_dir), ["--preset", preset, "--minutes", str(minutes)], work_dir, "soak",
                                      log=log, node_faults=faults, rss_every_s=1.0, sigkill_after_node=True)
        journal = recording_from_journal(str(recording).removesuffix(".imurec.npz") + ".imurec.journal", {})
        final = json.loads(status.read_text())
    rss = run["rss_mb"]
    warm = next((mb for t, mb in rss if t >= WARM_AFTER_S), rss[0][1] if rss else None)
    end = rss[-1][1] if rss else None
    health = final["health"]
    expected_samples = int(round(minutes * 60 * journal.rate_hz))
    recorded_before_kill = int(final.get("samples_recorded", 0))  # the runtime's own count, ≤ one status period old
    return {"model": str(model_dir), "preset": preset, "minutes_of_frames": minutes, "faults": faults,
            "node_injected": run["node"].get("injected"), "log_disk_fill": not_filled or f"injected: {log_disk_mb} MB tmpfs",
            "killed_with_sigkill": run["killed"], "status_state_at_kill": final.get("state"),
            "rss_mb_warm": warm, "rss_mb_end": end, "rss_growth_mb": None if warm is None or end is None else end - warm,
            "peak_rss_mb": final.get("peak_rss_mb"), "samples_ok": health["samples_ok"],
            "samples_recorded_at_last_status": final.get("samples_recorded"), "lost_samples": health["lost_samples"],
            "journal_rows_recovered": journal.n_samples, "expected_samples": expected_samples,
            "unrecorded_tail_s": (recorded_before_kill - journal.n_samples) / journal.rate_hz,
            "latency_us": final.get("latency_us"),
            "faults_counted": {k: v for k, v in health.items() if isinstance(v, int) and v and k != "total_faults"}}


def format_soak(result: dict[str, Any]) -> str:
    lat = {"p50": float("nan"), "p99": float("nan"), "max": float("nan"), **(result.get("latency_us") or {})}
    lines = [f"soak: {result['model']} ({result['preset']}), {result['minutes_of_frames']:g} min of frames in real time",
             f"  faults injected by the node: {result['node_injected']}",
             f"  CAN log disk filling: {result['log_disk_fill']}",
             f"  resident set: {result['rss_mb_warm']:.1f} MB after {WARM_AFTER_S:g} s, {result['rss_mb_end']:.1f} MB at the end "
             f"(growth {result['rss_growth_mb']:+.1f} MB), peak {result['peak_rss_mb']:.1f} MB",
             f"  killed with SIGKILL after the last sample: {result['killed_with_sigkill']} (status file said "
             f"{result['status_state_at_kill']!r}); journal recovered {result['journal_rows_recovered']:,} rows of the "
             f"{result['samples_recorded_at_last_status']:,} the runtime had recorded (its last status; the node sent "
             f"{result['expected_samples']:,} samples): unrecorded tail {result['unrecorded_tail_s']:.2f} s",
             f"  samples ok {result['samples_ok']:,}, lost {result['lost_samples']:,}",
             f"  latency µs p50 {lat['p50']:.0f} p99 {lat['p99']:.0f} max {lat['max']:.0f}",
             "  counted: " + ", ".join(f"{k} {v:,}" for k, v in result["faults_counted"].items())]
    return "\n".join(lines)
