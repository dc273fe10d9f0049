"""The few lines ``imuedge run`` and ``imuedge replay`` print at the end (``--json``: the whole summary instead)."""

from __future__ import annotations

from typing import Any


def format_run_summary(summary: dict[str, Any], recording: str | None = None) -> str:
    h = summary["health"]
    faults = {k: v for k, v in h.items() if k not in _NOT_FAULTS and isinstance(v, int) and v}
    lines = [f"samples processed {h['samples_ok']:,}, filled {h['samples_filled']:,}, lost {h['lost_samples']:,}; "
             f"outputs sent {h['outputs_sent']:,}; final mode {h['mode']}",
             "faults: " + (", ".join(f"{k} {v:,}" for k, v in sorted(faults.items())) if faults else "none")]
    latency = summary.get("latency_us")
    if latency:
        lines.append(f"latency p50 {latency['p50']:.0f} µs, p99 {latency['p99']:.0f} µs, max {latency['max']:.0f} µs; "
                     f"deadline misses {h['deadline_miss']:,}; fallback steps {h['fallback_steps']:,}")
    if summary.get("loop_cpu_percent_of_one_core") is not None:
        lines.append(f"CPU {summary['loop_cpu_percent_of_one_core']:.1f} % of a core over "
                     f"{summary['loop_wall_s']:.1f} s; peak RSS {summary['peak_rss_mb']:.0f} MB; per-sample path "
                     f"{summary['sample_path']['used']}, model step through the "
                     f"{summary.get('model_step', '?').split(' (')[0].removeprefix('onnxruntime ')}")
    if recording and summary.get("samples_recorded"):
        lines.append(f"recording: {recording} ({summary['samples_recorded']:,} rows) — its page: imuedge report "
                     f"{recording} [--reference LOG]")
    lines.append("(--json prints the whole summary)")
    return "\n".join(lines)


_NOT_FAULTS = frozenset(("mode", "total_faults", "frames_in", "samples_ok", "samples_filled", "outputs_sent",
                         "reconnects", "fallback_steps", "dvl_frames", "ignored_output_frames", "other_imu_frames",
                         "mag_frames", "mag_disturbed_samples", "mag_stale_samples"))
