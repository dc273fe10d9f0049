"""Heading with and without the magnetometer on the vehicle runtime: simulated AUV dives with a disturbed
magnetometer (the simulator's thrust-dependent field and passing magnets, firmware_sim/magnetometer.py), each
replayed through `imuedge replay` (the shipped ugdn_sim_auv model, the real CAN decoder, IMU_MAG at 50 Hz) with
VQF 6D and VQF 9D attitude stages, all started from the true attitude. Prints heading RMSE per stage and what
the run's health counted of the disturbances against the simulator's truth.

Usage: python scripts/heading_with_magnetometer.py [--minutes 20] [--seeds 31,32,33] [--model models/ugdn_sim_auv/onnx]
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path

import numpy as np

from imuedge.core.config import apply_overrides, from_dict
from imuedge.core.recording_file import read_recording, write_recording
from imuedge.core.rotations import error_quat_world, heading_inclination_rad
from imuedge.firmware_sim.node_ports import simulated_sequence
from imuedge.replay import replay
from imuedge.runtime.runtime_config import RuntimeConfig

STAGES = {  # name → estimator.attitude settings
    "VQF 6D, bias estimation on": {"filter": "vqf", "vqf_bias_estimation": True},
    "VQF 6D, bias estimation off": {"filter": "vqf", "vqf_bias_estimation": False},
    "VQF 9D, rejection on, bias estimation on": {"filter": "vqf9d", "vqf_bias_estimation": True},
    "VQF 9D, rejection on, bias estimation off": {"filter": "vqf9d", "vqf_bias_estimation": False},
    "VQF 9D, rejection off, bias estimation on": {"filter": "vqf9d", "vqf_bias_estimation": True,
                                                  "vqf_mag_dist_rejection": False},
    "VQF 9D, rejection off, bias estimation off": {"filter": "vqf9d", "vqf_bias_estimation": False,
                                                   "vqf_mag_dist_rejection": False},
}


def _periods(mask: np.ndarray) -> int:
    return int(np.sum(mask[1:] & ~mask[:-1]) + mask[0])


def _site_settings(truth) -> dict:
    """The vehicle's vqf9d settings at the simulated site: declination, field and the magnetometer's rate, as a
    user takes them from a world magnetic model and the AHRS's datasheet."""
    m = truth.meta["magnetometer"]
    return {"magnetic_declination_deg": m["site"]["declination_deg"], "mag_rate_hz": m["rate_hz"],
            "mag_reference_uT": m["site"]["intensity_uT"], "mag_reference_inclination_deg": m["site"]["inclination_deg"]}


def _run(model: str, recording_path: Path, out: Path, attitude: dict, quat0, site: dict) -> tuple[dict, object]:
    overrides = [f"model={model}", f"log.recording={out}", f"estimator.initial_quat_wxyz={list(map(float, quat0))}"]
    settings = {**attitude, **(site if attitude["filter"] == "vqf9d" else {})}
    overrides += [f"estimator.attitude.{k}={v}" for k, v in settings.items()]
    cfg = from_dict(RuntimeConfig, apply_overrides({}, overrides), where="heading_with_magnetometer")
    summary = replay(cfg, recording_path, use_shipped_pipeline=False)
    return summary, read_recording(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=20.0)
    parser.add_argument("--seeds", default="31,32,33")
    parser.add_argument("--model", default="models/ugdn_sim_auv/onnx")
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    rows: dict[str, list[float]] = {name: [] for name in STAGES}
    with tempfile.TemporaryDirectory() as work:
        for seed in (int(s) for s in args.seeds.split(",")):
            truth = simulated_sequence("auv", args.minutes, seed)
            path = write_recording(truth, Path(work) / f"dive_{seed}.imurec.npz")
            disturbed = truth.extras["mag_disturbed"].astype(bool)
            print(f"dive seed {seed}: {args.minutes:g} min, magnetometer disturbed {100 * disturbed.mean():.1f} % of "
                  f"samples in {_periods(disturbed)} periods (simulator truth)")
            for name, attitude in STAGES.items():
                summary, run = _run(args.model, path, Path(work) / "run.imurec.npz", attitude, truth.quat_ref[0],
                                    _site_settings(truth))
                index = run.extras["sample_index"].astype(int)
                sent = run.extras["sent"].astype(bool)
                keep = sent & truth.eval_mask[index]
                heading, _, _ = heading_inclination_rad(error_quat_world(run.extras["quat_out"][keep], truth.quat_ref[index[keep]]))
                rmse = float(np.rad2deg(np.sqrt(np.mean(heading ** 2))))
                rows[name].append(rmse)
                h = summary["health"]
                print(f"  {name:44s} heading RMSE {rmse:6.2f}°   health: mag_disturbed {h['mag_disturbed']} periods, "
                      f"{h['mag_disturbed_samples']} samples; mag_stale {h['mag_stale']}; mag_frames {h['mag_frames']}; "
                      f"lost {h['lost_samples']}")
    print("\n| attitude stage | heading RMSE, mean over dives | ratio to the better VQF 6D |\n|---|---:|---:|")
    baseline = min(np.mean(v) for name, v in rows.items() if name.startswith("VQF 6D"))
    for name, values in rows.items():
        print(f"| {name} | {np.mean(values):.2f}° | {np.mean(values) / baseline:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
