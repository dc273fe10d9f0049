"""``imuedge demo``: the whole pipeline on a fresh machine, in about four minutes on 2 cores (two 3-minute dives,
one streamed in real time).

1. simulate two held-out AUV dives (the IMU unit the shipped UGDN was trained for; new dives);
2. take the shipped UGDN (``models/ugdn_sim_auv``, trained by ``configs/ugdn_sim_auv.yaml``), export it to a
   streaming model directory and quantize it (calibrated on dive A);
3. check parity of float and int8 ONNX against PyTorch on both dives;
4. start the firmware node streaming dive B over CAN — slcan on a pseudo-terminal, the node playing the
   USB-CAN adapter — at 100 Hz in real time, and run ``imuedge run`` against it in another process;
5. score what the runtime emitted: AOE of raw, rest-calibrated, UGDN float (the runtime's own outputs) and
   UGDN int8, DVL dead-reckoning APE, parity errors, latency p50/p99/max, frames lost;
and write ``report.md`` with PNG plots into the output folder.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

_REPO = Path(__file__).resolve().parents[1]  # models/ ships with the repository (the editable install)
SHIPPED_MODEL = _REPO / "models" / "ugdn_sim_auv" if (_REPO / "models").is_dir() else Path("models/ugdn_sim_auv")
AUV_DATASET_SEED = 0  # the seed of data/sim_auv, the set the shipped model was trained on
HELD_OUT_FIRST_INDEX = 100  # beyond the 33 sequences of that set


class _Progress:
    def __init__(self):
        self.started = time.monotonic()

    def __call__(self, text: str) -> None:
        print(f"[{time.monotonic() - self.started:6.1f} s] {text}", flush=True)


def _score(dive, runtime_rates: np.ndarray, int8_rates: np.ndarray, rest_window_s: float, plots: Path) -> dict[str, Any]:
    from imuedge.core.rest_calibration import check_rest
    from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply
    from imuedge.train.evaluate_trained_models import dvl_rows
    from imuedge.train.evaluation.classical_baselines import integrate_from_reference
    from imuedge.train.evaluation.metrics import orientation_errors_deg
    from imuedge.train.evaluation.plots import plot_error_over_time, plot_trajectories

    k0 = dive.first_valid_index()
    rest = check_rest(dive, rest_window_s)
    rates = {"raw": dive.gyr_rad_s, "rest_calibrated": dive.gyr_rad_s - rest.gyro_bias_rad_s,
             "ugdn_float_runtime": runtime_rates, "ugdn_int8": int8_rates, "sins_fog": dive.extras["ref_gyr_rad_s"]}
    attitudes = {name: integrate_from_reference(dive, r, k0) for name, r in rates.items()}
    mask = dive.eval_mask & dive.ref_valid
    aoe = {name: orientation_errors_deg(q, dive.quat_ref, mask)["aoe_deg"] for name, q in attitudes.items()}
    dvl, tracks = dvl_rows(dive, attitudes)
    errors = {n: np.rad2deg(quat_angle_rad(quat_multiply(quat_conjugate(dive.quat_ref), q))) for n, q in attitudes.items()}
    plot_error_over_time(plots / "orientation_error.png", dive.t_s, errors, mask, f"orientation error, {dive.name}")
    plot_trajectories(plots / "dvl_dead_reckoning.png", dive.pos_ref_m, tracks, f"DVL dead reckoning, {dive.name}")
    return {"aoe_deg": aoe, "dvl": dvl}


def run_demo(out_dir: str | Path = "out/demo", minutes: float = 3.0) -> dict[str, Any]:
    from imuedge.core.model_directory import open_model_directory
    from imuedge.core.onnx_session import open_session
    from imuedge.core.recording_file import read_recording, write_recording
    from imuedge.core.stateful_step import stream_through
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.export.parity import format_parity_report, parity_report
    from imuedge.export.quantize import quantize_model_dir
    from imuedge.firmware_sim.generate import simulate_held_out
    from imuedge.firmware_sim.stream import wire_values
    from imuedge.live_session import stream_into_runtime
    from imuedge.run_report import write_report
    from imuedge.train.training_data import model_input

    say = _Progress()
    out = Path(out_dir)
    data, model_dir, plots = out / "data", out / "model", out / "plots"
    for d in (data, plots):
        d.mkdir(parents=True, exist_ok=True)
    say(f"simulating 2 held-out AUV dives of {minutes:g} min (100 Hz IMU, 5 Hz DVL, FOG SINS reference) → {data}")
    dives = simulate_held_out("auv", 2, minutes, AUV_DATASET_SEED, HELD_OUT_FIRST_INDEX, "dive")
    for d in dives:
        write_recording(d, data / d.name)
    say(f"taking the shipped UGDN {SHIPPED_MODEL} (trained by configs/ugdn_sim_auv.yaml); exporting → {model_dir}")
    export_model_dir(SHIPPED_MODEL, model_dir)
    say("quantizing to int8 (static QDQ Conv, dynamic LSTM), calibrated by streaming dive A")
    quantize_model_dir(model_dir, data / f"{dives[0].name}.imurec.npz", data / f"{dives[1].name}.imurec.npz")
    say("parity: PyTorch offline vs ONNX float/int8, frame by frame and chunked, both dives")
    parity = parity_report(model_dir, data, split="all",
                           progress=lambda name, frames: print(f"parity: {name}, {frames:,} frames through every step file",
                                                               file=sys.stderr, flush=True))
    say(f"streaming dive B over CAN (slcan on a pty) at 100 Hz in real time — {minutes * 60:.0f} s — into `imuedge run`")
    run = stream_into_runtime(model_dir, ["--replay", str(data / f"{dives[1].name}.imurec.npz")], out, "demo",
                              log={"recording": str(out / "runtime.imurec.npz"), "mcap": str(out / "runtime.mcap"),
                                   "can_log": str(out / "runtime.blf")}, expected_s=minutes * 60.0)
    (out / "runtime.log").write_text(run["runtime_log"])
    say("scoring the runtime's outputs")
    runtime_rec = read_recording(out / "runtime.imurec.npz")  # the runtime's own recording of what it sent
    directory = open_model_directory(model_dir)
    dive = dataclasses.replace(dives[1], **dict(zip(("gyr_rad_s", "acc_m_s2"), wire_values(dives[1], "can"))))
    conventions = directory.manifest.input_conventions
    imu = model_input(dive, conventions.rest_calibration, conventions.rest_window_s).imu
    int8_step = open_session(directory.step_file(1, "int8"))
    int8 = stream_through(int8_step, directory.manifest, imu, 1).outputs["gyr_corrected_rad_s"]
    by_index = dict(zip(runtime_rec.extras["sample_index"].astype(int), runtime_rec.extras["rate_out_rad_s"]))
    runtime_rates = np.array([by_index.get(k, np.full(3, np.nan)) for k in range(dive.n_samples)])
    missing = int(np.isnan(runtime_rates[:, 0]).sum())
    runtime_rates = np.where(np.isnan(runtime_rates), imu[:, :3], runtime_rates)
    scores = _score(dive, runtime_rates, int8.astype(float), conventions.rest_window_s, plots)
    say("writing the run's page: imuedge report runtime.imurec.npz against dive B's reference")
    run_page = write_report(out / "runtime.imurec.npz", out / "run_report", data / f"{dives[1].name}.imurec.npz")
    model_name = str(SHIPPED_MODEL.relative_to(_REPO)) if SHIPPED_MODEL.is_relative_to(_REPO) else str(SHIPPED_MODEL)
    report = {"model": model_name, "dives": [d.name for d in dives], "parity": parity, "scores": scores,
              "runtime": run["runtime"], "node": run["node"], "samples_missing_from_runtime": missing,
              "run_report": {"page": "run_report/report.html", "attitude_deg": run_page.get("attitude_deg")}}
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float))
    (out / "report.md").write_text(format_demo_report(report, format_parity_report(parity)))
    say(f"done: {out / 'report.md'}")
    return report


def format_demo_summary(report: dict[str, Any], out: str | Path) -> str:
    """The few lines the demo ends with (``--json``: report.json instead; the whole story is report.md)."""
    aoe, dvl = report["scores"]["aoe_deg"], report["scores"]["dvl"]
    health, latency = report["runtime"]["health"], report["runtime"].get("latency_us", {})
    worst = max(v["errors"]["gyr_corrected_rad_s"]["max_abs"] for v in report["parity"]["variants"].values())
    sent = (report.get("run_report") or {}).get("attitude_deg") or {}
    return "\n".join([
        f"imuedge demo: {Path(out) / 'report.md'}; the run's page: {Path(out) / 'run_report' / 'report.html'}",
        f"  dive B, AOE: raw {aoe['raw']:.2f}°, rest-calibrated {aoe['rest_calibrated']:.2f}°, UGDN as the runtime sent "
        f"it {aoe['ugdn_float_runtime']:.2f}° (int8 {aoe['ugdn_int8']:.2f}°); DVL dead reckoning "
        f"{dvl['ugdn_float_runtime']['ape_rmse_m']:.2f} m (FOG SINS {dvl['sins_fog']['ape_rmse_m']:.2f} m)",
        f"  parity against PyTorch: ≤ {worst:.1e} rad/s; the runtime's own attitude {sent.get('total_deg', float('nan')):.3f}° "
        "total against the reference",
        f"  runtime: {health['samples_ok']:,} samples, {health['lost_samples']} lost, latency p50 "
        f"{latency.get('p50', float('nan')):.0f} µs / p99 {latency.get('p99', float('nan')):.0f} µs, "
        f"{health['deadline_miss']} deadline misses, torch loaded: {report['runtime'].get('torch_loaded')}",
    ])


def format_demo_report(report: dict[str, Any], parity_text: str) -> str:
    s, rt = report["scores"], report["runtime"]
    h, lat = rt["health"], rt.get("latency_us", {})
    rows = "\n".join(f"| {name} | {s['aoe_deg'][name]:.3f} | {s['dvl'][name]['ape_rmse_m']:.2f} |" for name in s["aoe_deg"])
    return f"""# imuedge demo report

Model: the shipped UGDN `{report['model']}`, exported and quantized here. Dives (held out, same simulated IMU unit as
the training set): {', '.join(report['dives'])}. Dive B streamed over CAN (slcan on a pseudo-terminal) at 100 Hz in
real time into `imuedge run` (a separate process).

## Accuracy on dive B (integrated from the reference attitude at the first valid sample, as `imuedge eval`)

| attitude from | AOE (deg) | DVL dead-reckoning APE RMSE (m) |
|---|---|---|
{rows}

`ugdn_float_runtime` is what the runtime sent on the bus; `ugdn_int8` is model.int8.onnx streamed offline on
the same wire-quantised frames; `sins_fog` is the fibre-optic reference IMU the UGDN paper compares against.

## Parity (`imuedge parity`, both dives)

```
{parity_text}
```

## Runtime

- samples processed {h['samples_ok']:,}, outputs sent {h['outputs_sent']:,} (the first
  {h['samples_ok'] - h['outputs_sent']:,} are the dock rest the model is calibrated on), samples lost {h['lost_samples']},
  missing from the runtime's recording {report['samples_missing_from_runtime']}
- frame-to-output latency p50 {lat.get('p50', float('nan')):.0f} µs, p99 {lat.get('p99', float('nan')):.0f} µs,
  max {lat.get('max', float('nan')):.0f} µs; deadline misses {h['deadline_miss']}; faults {h['total_faults']}
  (the `stale` and `bus_error`s at the end are the node stopping and its pty going away);
  torch loaded in the runtime: {rt.get('torch_loaded')}
- node: {report['node']['samples']:,} samples, {report['node']['frames_sent']:,} frames in {report['node']['wall_s']:.1f} s

The run's page: `run_report/report.html` (`imuedge report runtime.imurec.npz --reference data/DIVE_B`): the
attitude the runtime sent against dive B's reference, total {report['run_report']['attitude_deg']['total_deg']:.3f}°
(heading aligned at the first output), health and latency over the run.

Plots: `plots/orientation_error.png`, `plots/dvl_dead_reckoning.png`. Logs: `runtime.blf` (replay with
`python -m can.player`), `runtime.imurec.npz`, `runtime.mcap` (Foxglove), `runtime.log`.
"""
