"""``imuedge bench``: the step latency of every shipped model (``imuedge.export.step_bench``) and the runtime end
to end, measured side by side. End to end: the firmware node (one process) streams a simulated dive or flight
over slcan on a pty in real time, ``imuedge run`` (another process, pinned to one core) runs it; its
frame-to-output latency, deadline misses, lost samples, CPU and peak RSS come from its own summary and ``wait4``.
Application level (it starts processes of every stage), beside the demo's live session.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from imuedge.live_session import stream_into_runtime

STEP_CORE, NODE_CORE = 1, 0  # the runtime on one core, the node on the other
# the loop's real-time options as the bench turns them on (SCHED_FIFO needs root or CAP_SYS_NICE: refused otherwise,
# and the row says so); busy-poll 150 µs of each 2-ms period at 500 Hz
REALTIME_ON = {"cpu": STEP_CORE, "fifo_priority": 50, "busy_poll_us": 150.0}  # lock_memory: see the README (RSS)


def _transport_name(transport: str) -> str:
    """The rows' ``transport``: the CAN source is slcan here (the project's frames, or J1939's)."""
    return {"can": "slcan", "j1939": "slcan_j1939"}.get(transport, transport)


def bench_runtime(model_dir: Path, preset: str, minutes: float, work: Path, realtime: dict | None = None,
                  log: dict | None = None, sample_path: str | None = None, transport: str = "can") -> dict[str, Any]:
    """Node → slcan (or MAVLink) pty → ``imuedge run`` in real time; latency, losses, CPU and RSS of the runtime
    process. ``log``: the runtime's ``log:`` section (default none: the figures come from its summary)."""
    run = stream_into_runtime(model_dir, ["--preset", preset, "--minutes", str(minutes)], work, preset, log=log,
                              node_core=NODE_CORE, runtime_core=STEP_CORE, realtime=realtime, sample_path=sample_path,
                              transport=transport)
    summary = run["runtime"]
    health = summary["health"]
    if "latency_us" not in summary:
        from imuedge.core.errors import DataError
        from imuedge.runtime.vehicle_loop import run_failures

        raise DataError(f"bench runtime {preset}: the runtime sent no output to time ({health['samples_ok']} samples "
                        f"in, mode {health['mode']}{'; ' + '; '.join(run_failures(summary)) if run_failures(summary) else ''})")
    return {"preset": preset, "transport": _transport_name(transport), "model": str(model_dir),
            "minutes_of_frames": minutes, "samples": health["samples_ok"], "log": sorted(log or {}),
            "sample_path": summary.get("sample_path", {}).get("used"),
            # the share of the live samples the compiled loop took (the rest: the Python path, after each hand-back)
            "compiled_loop_share": ((summary.get("compiled_loop") or {}).get("samples", 0) / health["outputs_sent"]
                                    if health["outputs_sent"] else 0.0),
            "realtime": summary.get("realtime", {}), "cpu_us_per_sample": summary.get("cpu_us_per_sample"),
            "latency_us": summary["latency_us"],
            "deadline_miss": health["deadline_miss"], "lost_samples": health["lost_samples"],
            "total_faults_excluding_end_stale": health["total_faults"] - health["stale"],
            "cpu_percent_of_one_core": summary["loop_cpu_percent_of_one_core"],
            "cpu_percent_including_startup": run["cpu_percent_including_startup"],
            "mcap_writer_cpu_percent_of_one_core": summary.get("mcap_writer_cpu_percent_of_one_core"),
            "can_log_writer_cpu_percent_of_one_core": summary.get("can_log_writer_cpu_percent_of_one_core"),
            "peak_rss_mb": summary["peak_rss_mb"], "torch_loaded": summary.get("torch_loaded"),
            "note": "CPU % over the loop (from the first read to the last, the rest-calibration catch-up included); "
                    "peak RSS is the runtime process's VmHWM"}


NAIVE_LOOP = Path(__file__).resolve().parents[1] / "scripts" / "naive_loop.py"


def bench_naive_loop(model_dir: Path, preset: str, minutes: float, work: Path, transport: str = "can") -> dict[str, Any]:
    """The same node read by ``scripts/naive_loop.py`` (stock python-can slcan and cantools, or pymavlink's mavutil;
    ``session.run``, one output message) on the runtime's core: the CPU a first hand-written loop costs, for the
    ratio beside ``imuedge run``."""
    run = stream_into_runtime(model_dir, ["--preset", preset, "--minutes", str(minutes)], work, f"{preset}_{transport}_naive",
                              node_core=NODE_CORE, runtime_core=STEP_CORE, transport=transport,
                              loop_argv=[str(NAIVE_LOOP), "--transport", transport, "--channel", "{link}", "--model", str(model_dir)])
    summary = run["runtime"]
    return {"preset": preset, "transport": _transport_name(transport), "model": str(model_dir),
            "minutes_of_frames": minutes, "samples": summary["samples"],
            "loop": "scripts/naive_loop.py", "cpu_percent_of_one_core": summary["loop_cpu_percent_of_one_core"],
            "cpu_percent_including_startup": run["cpu_percent_including_startup"]}


@contextlib.contextmanager
def cpu_hog(core: int):
    """A process spinning on ``core`` at normal priority for as long as the block runs: another program on the
    vehicle computer wanting the loop's core."""
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                           preexec_fn=(lambda: os.sched_setaffinity(0, {core})) if hasattr(os, "sched_setaffinity") else None)
    try:
        yield
    finally:
        hog.kill()
        hog.wait()


BASE_VARIANTS = ("plain", "realtime", "recording", "recording_mcap", "cpu_hog", "cpu_hog_realtime", "python_path",
                 "recording_mcap_python_path", "all_logs", "all_logs_python_path", "naive_loop")
# a variant over another transport than slcan with the project's frames: MAVLink 2 (HIGHRES_IMU in: mavlink_plain,
# mavlink_naive_loop …), or J1939 ARI + ACCS over slcan (j1939_plain …)
TRANSPORT_PREFIXES = {"mavlink_": "mavlink", "j1939_": "j1939"}
TRANSPORTS = ("can", *TRANSPORT_PREFIXES.values())
VARIANTS = (*BASE_VARIANTS, *(prefix + v for prefix in TRANSPORT_PREFIXES for v in BASE_VARIANTS))


def _transport_label(preset: str, transport: str) -> str:
    """The rows' label stem: ``uav`` over slcan, ``uav_mavlink`` over MAVLink, ``auv_j1939`` over J1939."""
    return preset if transport == "can" else f"{preset}_{transport}"


def variant_transport(name: str) -> tuple[str, str]:
    """(the base variant, the transport) a variant name says."""
    for prefix, transport in TRANSPORT_PREFIXES.items():
        if name.startswith(prefix):
            return name[len(prefix):], transport
    return name, "can"


def _variants(tmp: Path, preset: str, names: tuple[str, ...], transport: str = "can"):
    """(row label, real-time options, log section, CPU hog on the loop's core, sample path) of each named variant: the
    loop plain, with the real-time options, with the recording alone and with its MCAP (options off: what MCAP costs
    is the difference of two rows), with a CPU hog on the loop's core (options off and on), and on the pure-Python
    per-sample path (plain and with recording + MCAP) beside the compiled one the others take where it is built.
    Over MAVLink (``transport``) the labels say so: ``uav_mavlink``, ``uav_mavlink_recording_mcap`` …"""
    preset = _transport_label(preset, transport)
    recording = str(tmp / f"{preset}.imurec.npz")
    logs = {"recording": recording, "mcap": str(tmp / f"{preset}.mcap")}
    all_logs = {**logs, "can_log": str(tmp / f"{preset}.blf")} if transport != "mavlink" else logs  # no CAN on MAVLink
    table = {"plain": (preset, None, None, False, None), "realtime": (f"{preset}_realtime", REALTIME_ON, None, False, None),
             "recording": (f"{preset}_recording", None, {"recording": recording}, False, None),
             "recording_mcap": (f"{preset}_recording_mcap", None, logs, False, None),
             "cpu_hog": (f"{preset}_cpu_hog", None, None, True, None),
             "cpu_hog_realtime": (f"{preset}_cpu_hog_realtime", REALTIME_ON, None, True, None),
             "python_path": (f"{preset}_python_path", None, None, False, "python"),
             "recording_mcap_python_path": (f"{preset}_recording_mcap_python_path", None, logs, False, "python"),
             "all_logs": (f"{preset}_all_logs", None, all_logs, False, None),
             "all_logs_python_path": (f"{preset}_all_logs_python_path", None, all_logs, False, "python")}
    for name in names:
        if name in table:
            yield table[name]


def variant_names(log_variants: bool, hog_variants: bool, naive_loop: bool) -> tuple[str, ...]:
    """The variants the bench's flags ask for: plain and real-time always."""
    return ("plain", "realtime", *(("recording", "recording_mcap") if log_variants else ()),
            *(("cpu_hog", "cpu_hog_realtime") if hog_variants else ()), *(("naive_loop",) if naive_loop else ()))


# seconds of live outputs a runtime run needs after the preset's start-up rest for a latency worth reporting
MIN_LIVE_S = 10.0


def _check_long_enough(preset: str, minutes: float) -> None:
    """Refused before any work: a run that ends inside the preset's start-up rest sends no output to time."""
    from imuedge.core.errors import ConfigError
    from imuedge.firmware_sim.scenarios import scenario

    needed_min = (scenario(preset).rest_s + MIN_LIVE_S) / 60.0
    if minutes < needed_min:
        raise ConfigError(f"--runtime-minutes {minutes:g}: the {preset} preset rests {scenario(preset).rest_s:g} s at "
                          f"start, when nothing is sent; give at least {needed_min:.2f} minutes (or 0 to skip the runtime)")


def run_bench(models_dir: str | Path = "models", calls: int = 5000, runtime_minutes: float = 10.0,
              progress=print, steps: bool = True, presets: tuple[str, ...] = ("auv", "uav"),
              variants: dict[str, tuple[str, ...]] | None = None, auv_runtime_minutes: float | None = None) -> dict[str, Any]:
    """``imuedge bench``: every model's step (export.step_bench), then the runtime end to end in each of the
    ``variants`` of a preset (default plain and real-time; see ``VARIANTS``; ``naive_loop``: the hand-written loop
    of ``scripts/naive_loop.py`` on the same node, with the CPU ratio to the plain run), side by side.
    ``auv_runtime_minutes``: the 100 Hz runs' length where it differs from the 500 Hz runs'."""
    from imuedge.export.step_bench import bench_models

    models_dir = Path(models_dir)
    if runtime_minutes > 0:
        for preset in presets:
            _check_long_enough(preset, auv_runtime_minutes if preset == "auv" and auv_runtime_minutes else runtime_minutes)
    result = bench_models(models_dir, calls, progress) if steps else {"models": {}, "machine": {}}
    if runtime_minutes > 0:
        with tempfile.TemporaryDirectory() as tmp:
            result["runtime"] = {}
            for preset, model in (("auv", "ugdn_sim_auv"), ("uav", "dpi_lstm_stateful_sim_uav")):
                if preset not in presets:
                    continue
                names = (variants or {}).get(preset, ("plain", "realtime"))
                minutes = auv_runtime_minutes if preset == "auv" and auv_runtime_minutes else runtime_minutes
                model_dir = models_dir / model / "onnx"
                for transport in TRANSPORTS:
                    chosen = tuple(base for base, t in map(variant_transport, names) if t == transport)
                    _bench_transport(result["runtime"], model_dir, preset, chosen, transport, minutes, Path(tmp), progress)
    return result


def _bench_transport(rows: dict, model_dir: Path, preset: str, names: tuple[str, ...], transport: str, minutes: float,
                     tmp: Path, progress) -> None:
    """The runs of one transport's variants into ``rows`` (the naive loop last, with its ratio to the plain run, or to
    the first run of this transport where the plain one was not asked for)."""
    ran = []
    for label, realtime, log, hog, sample_path in _variants(tmp, preset, names, transport):
        ran.append(label)
        progress(f"bench runtime: {label} ({minutes:g} min of frames in real time)")
        with cpu_hog(STEP_CORE) if hog else contextlib.nullcontext():
            rows[label] = bench_runtime(model_dir, preset, minutes, tmp, realtime, log, sample_path, transport)
        rows[label]["cpu_hog_on_loop_core"] = hog
    if "naive_loop" in names:
        plain_label = _transport_label(preset, transport)
        progress(f"bench runtime: {plain_label}_naive_loop ({minutes:g} min of frames in real time)")
        naive = bench_naive_loop(model_dir, preset, minutes, tmp, transport)
        compared = plain_label if plain_label in ran else (ran[0] if ran else None)
        naive["imuedge_row"] = compared
        naive["imuedge_over_naive_cpu"] = (rows[compared]["cpu_percent_of_one_core"] / naive["cpu_percent_of_one_core"]
                                           if compared else None)
        rows[f"{plain_label}_naive_loop"] = naive


def _compared_row(naive_label: str, r: dict) -> str:
    """`` (its row)`` where the naive loop was compared with another row than the plain run of its transport."""
    row = r.get("imuedge_row")
    return f" {row}" if row and f"{row}_naive_loop" != naive_label else ""


def format_bench(result: dict[str, Any]) -> str:
    lines = [f"machine: {result['machine']}", "", "per-frame step latency, µs (p50 / p99 / max)"]
    for name, m in result["models"].items():
        lines.append(f"{name}: ships {m.get('ships', m['model_kind'])} ({m['model_kind']} step, {m['form']}, "
                     f"{m['parameters']:,} parameters, {m['macs_per_frame']:,} MACs/frame)")
        for label, v in m["variants"].items():
            size = f"  {v['file_bytes'] / 1024:.0f} kB" if "file_bytes" in v else ""
            lines.append(f"  {label:20s} {v['p50_us']:8.1f} {v['p99_us']:8.1f} {v['max_us']:8.1f}{size}")
        lines.append("  ratios (p50): " + ", ".join(f"{k} {x:.2f}" for k, x in m["ratios_p50"].items()))
    if "dpi_window_over_stateful_per_output_p50" in result:
        ratio = result["dpi_window_over_stateful_per_output_p50"]
        lines.append(f"DPI-LSTM window / stateful per output (p50, ONNX float T1): {ratio:.1f}x")
    for preset, r in result.get("runtime", {}).items():
        if "loop" in r:  # the hand-written loop: its CPU only
            lines.append(f"{preset} ({r['loop']}): {r['samples']:,} samples, CPU {r['cpu_percent_of_one_core']:.1f} % of a core; "
                         f"imuedge run{_compared_row(preset, r)} / this: {r['imuedge_over_naive_cpu'] or float('nan'):.2f}x")
            continue
        lat = r["latency_us"]
        lines.append(f"runtime {preset} ({r.get('sample_path') or 'unsaid'} sample path): {r['samples']:,} samples, "
                     f"latency p50 {lat['p50']:.0f} p99 {lat['p99']:.0f} max {lat['max']:.0f} µs, "
                     f"deadline misses {r['deadline_miss']}, lost {r['lost_samples']}, CPU {r['cpu_percent_of_one_core']:.1f} % of a core, "
                     f"peak RSS {r['peak_rss_mb']:.0f} MB, torch loaded: {r['torch_loaded']}")
        if r.get("mcap_writer_cpu_percent_of_one_core") is not None:
            lines.append(f"  MCAP writer process: {r['mcap_writer_cpu_percent_of_one_core']:.1f} % of a core (beside the loop's)")
        if r.get("can_log_writer_cpu_percent_of_one_core") is not None:
            lines.append(f"  CAN log writer process: {r['can_log_writer_cpu_percent_of_one_core']:.1f} % of a core (beside the loop's)")
        if r.get("realtime"):
            lines.append("  realtime: " + ", ".join(f"{k} {v}" for k, v in r["realtime"].items()))
        if r.get("cpu_us_per_sample"):
            lines.append("  CPU µs per sample: " + ", ".join(f"{k} {v:.1f}" for k, v in r["cpu_us_per_sample"].items()))
    return "\n".join(lines)


def _cpu(r: dict) -> str:
    """The loop's CPU, and its log writer processes' (MCAP, CAN log) beside it where the run had them."""
    writers = [r[k] for k in ("mcap_writer_cpu_percent_of_one_core", "can_log_writer_cpu_percent_of_one_core")
               if r.get(k) is not None]
    return f"{r['cpu_percent_of_one_core']:.1f}" + (f" + {sum(writers):.1f} writer" if writers else "")


def _pair(v: dict | None) -> str:
    return "–" if not v else f"{v['p50_us']:.0f} / {v['p99_us']:.0f}"


def format_bench_markdown(result: dict[str, Any]) -> str:
    """The README's benchmark tables from one ``imuedge bench --json`` result."""
    lines = []
    if result.get("models"):  # none where the run skipped the steps (--skip-steps)
        lines += ["| model | PyTorch eager T1 | ONNX float T1 | float T1 `session.run` | after 1 period asleep | after 1 "
                  "period busy-waiting | float T10 (per frame) | int8 T1 | floor T1 | eager / float | float / floor | "
                  "asleep / back-to-back | busy / back-to-back |", "|---|" + "---:|" * 13]
    for name, m in result.get("models", {}).items():
        v, r = m["variants"], m["ratios_p50"]
        lines.append(f"| {name} | {_pair(v.get('pytorch_eager_T1'))} | {_pair(v.get('onnx_float_T1'))} | "
                     f"{_pair(v.get('onnx_float_T1_session_run'))} | {_pair(v.get('onnx_float_T1_after_idle'))} | "
                     f"{_pair(v.get('onnx_float_T1_after_busy_idle'))} | {_pair(v.get('onnx_float_T10'))} | "
                     f"{_pair(v.get('onnx_int8_T1'))} | {_pair(v.get('onnx_floor_T1'))} | "
                     f"{r['eager_over_onnx_float_T1']:.1f}× | {r['onnx_float_T1_over_floor_T1']:.2f}× | "
                     f"{r['after_idle_over_back_to_back']:.2f}× | {r['after_busy_idle_over_back_to_back']:.2f}× |")
    if "dpi_window_over_stateful_per_output_p50" in result:
        lines += ["", f"DPI-LSTM window / stateful per output (p50, ONNX float T1): "
                      f"{result['dpi_window_over_stateful_per_output_p50']:.1f}×"]
    if result.get("session_options_p50_us"):
        options = result["session_options_p50_us"]
        names = list(next(iter(options.values())))
        lines += ["", "| float T1 p50 µs | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
        lines += [f"| {model} | " + " | ".join(f"{row[n]:.0f}" for n in names) + " |" for model, row in options.items()]
    runs = result.get("runtime", {})
    if runs:
        stages = ("decode", "model_step", "attitude_position", "record", "encode_send", "read_parse_and_loop", "total")
        if lines:
            lines.append("")
        lines += ["| runtime run | samples | latency p50 / p99 / max (µs) | deadline misses | lost | CPU (% of one core) "
                  "| peak RSS | real-time options | " + " | ".join(stages) + " |", "|---|" + "---:|" * (7 + len(stages))]
        for label, r in runs.items():
            if "loop" in r:
                ratio = r["imuedge_over_naive_cpu"] or float("nan")
                lines.append(f"| {label} (`{r['loop']}`, {r['minutes_of_frames']:g} min) | {r['samples']:,} | – | – | – | "
                             f"{r['cpu_percent_of_one_core']:.1f} (imuedge run{_compared_row(label, r)}: {ratio:.2f}× this) | – | off | "
                             + " | ".join("–" for _ in stages) + " |")
                continue
            lat, cpu = r["latency_us"], r.get("cpu_us_per_sample") or {}
            options = ", ".join(f"{k} {v}" for k, v in (r.get("realtime") or {}).items()) or "off"
            if r.get("cpu_hog_on_loop_core"):
                options += "; CPU hog on the loop's core"
            path = f", {r['sample_path']} sample path" if r.get("sample_path") else ""
            if r.get("compiled_loop_share"):
                path += f", {100 * r['compiled_loop_share']:.0f} % of samples in the compiled loop"
            lines.append(f"| {label} ({Path(r['model']).parent.name}, {r['minutes_of_frames']:g} min{path}) | {r['samples']:,} | "
                         f"{lat['p50']:.0f} / {lat['p99']:.0f} / {lat['max']:.0f} | {r['deadline_miss']} | {r['lost_samples']} | "
                         f"{_cpu(r)} | {r['peak_rss_mb']:.0f} MB | {options} | "
                         + " | ".join(f"{cpu[s]:.1f}" if s in cpu else "–" for s in stages) + " |")
    return "\n".join(lines)
