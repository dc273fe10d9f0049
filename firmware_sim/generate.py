"""Generate simulated recordings with all truth, and labelled datasets with a train/test split.

Randomness: one ``numpy.random.SeedSequence(seed)``; the sensor unit (scale, misalignment,
g-sensitivity — what a learned calibration matrix can fix) is drawn once per dataset, each
sequence gets its own trajectory and power-up (turn-on bias) from a spawned child seed, so the
same seed gives identical files and a held-out sequence never shares a power-up with training.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from imuedge.core.errors import ConfigError
from imuedge.core.recording import Recording
from imuedge.core.recording_file import write_recording
from imuedge.firmware_sim.dvl import simulate_dvl
from imuedge.firmware_sim.imu_error_model import SensorUnit, draw_unit, measure
from imuedge.firmware_sim.magnetometer import simulate_magnetometer
from imuedge.firmware_sim.scenarios import Scenario, scenario

_EXTRA_UNITS = {
    "true_gyr_rad_s": "rad/s", "true_acc_m_s2": "m/s^2", "gyro_bias_rad_s": "rad/s", "accel_bias_m_s2": "m/s^2",
    "temperature_delta_k": "K", "ref_gyr_rad_s": "rad/s", "ref_acc_m_s2": "m/s^2",
    "dvl_vel_body_m_s": "m/s", "dvl_altitude_m": "m", "dvl_valid": "bool",
    "mag_disturbance_uT": "uT", "mag_disturbed": "bool",
}


def simulate_sequence(sc: Scenario, minutes: float, seed_sequence: np.random.SeedSequence, unit: SensorUnit,
                      reference_unit: SensorUnit | None, name: str) -> Recording:
    # one child per part; a part added later takes a child after the others, so earlier recordings stay the same
    rng_traj, rng_imu, rng_ref, rng_dvl, rng_mag = (np.random.default_rng(s) for s in seed_sequence.spawn(5))
    spec = sc.imu()
    traj = sc.trajectory(rng_traj, minutes * 60.0, spec.rate_hz, sc.rest_s)
    imu = measure(spec, unit, traj.gyr_rad_s, traj.acc_m_s2, rng_imu)
    extras = {
        "true_gyr_rad_s": traj.gyr_rad_s, "true_acc_m_s2": traj.acc_m_s2,
        "gyro_bias_rad_s": imu.gyro_bias_rad_s, "accel_bias_m_s2": imu.accel_bias_m_s2,
        "temperature_delta_k": imu.temperature_k,
    }
    meta = {"preset": sc.name, "imu": spec.to_json(), "rest_s": sc.rest_s, "rest_at_start": True,
            "gyro_matrix": unit.gyro_matrix.tolist(), "accel_matrix": unit.accel_matrix.tolist()}
    if sc.reference_imu is not None and reference_unit is not None:
        ref = measure(sc.reference_imu(), reference_unit, traj.gyr_rad_s, traj.acc_m_s2, rng_ref)
        extras["ref_gyr_rad_s"], extras["ref_acc_m_s2"] = ref.gyr_rad_s, ref.acc_m_s2
        meta["reference_imu"] = sc.reference_imu().name
    if sc.has_dvl:
        dvl = simulate_dvl(traj, rng_dvl)
        extras["dvl_vel_body_m_s"], extras["dvl_altitude_m"], extras["dvl_valid"] = dvl.vel_body_m_s, dvl.altitude_m, dvl.valid
    mag_uT = None
    if sc.magnetometer is not None:
        mag = simulate_magnetometer(traj, rng_mag, sc.magnetometer)
        mag_uT, extras["mag_disturbance_uT"], extras["mag_disturbed"] = mag.mag_uT, mag.disturbance_uT, mag.disturbed
        meta["magnetometer"] = {"rate_hz": sc.magnetometer.rate_hz, "site": dataclasses.asdict(sc.magnetometer.site)}
        meta["magnetic_declination_deg"] = sc.magnetometer.site.declination_deg
    meta["extra_units"] = {k: _EXTRA_UNITS[k] for k in extras}
    n = traj.t_s.shape[0]
    return Recording(
        name=name, source="sim", rate_hz=spec.rate_hz, t_s=traj.t_s, gyr_rad_s=imu.gyr_rad_s, acc_m_s2=imu.acc_m_s2,
        mag_uT=mag_uT,
        quat_ref=traj.quat, pos_ref_m=traj.pos_m, vel_ref_m_s=traj.vel_m_s, ref_valid=np.ones(n, bool),
        eval_mask=traj.t_s >= sc.rest_s, world_frame="ENU", meta=meta, extras=extras,
    ).validate()


def generate_dataset(preset: str, n_sequences: int, minutes: float, seed: int, out_dir: str | Path,
                     n_test: int | None = None, progress=None) -> dict:
    """Write ``n_sequences`` recordings and ``split.json`` into ``out_dir``; returns the split."""
    sc = scenario(preset)
    n_test = sc.default_test_sequences if n_test is None else n_test
    if not 0 <= n_test < n_sequences:
        raise ConfigError(f"--test-sequences must be in [0, {n_sequences}), got {n_test}")
    out_dir = Path(out_dir)
    root = np.random.SeedSequence(seed)
    unit_seed, ref_seed, *sequence_seeds = root.spawn(2 + n_sequences)
    unit = draw_unit(sc.imu(), np.random.default_rng(unit_seed))
    reference_unit = draw_unit(sc.reference_imu(), np.random.default_rng(ref_seed)) if sc.reference_imu else None
    names = [f"{preset}_{i:03d}" for i in range(n_sequences)]
    for i, (name, seq_seed) in enumerate(zip(names, sequence_seeds)):
        rec = simulate_sequence(sc, minutes, seq_seed, unit, reference_unit, name)
        rec.meta.update({"seed": seed, "sequence_index": i})
        write_recording(rec, out_dir / name)
        if progress:
            progress(i + 1, n_sequences, name)
    split = {"preset": preset, "seed": seed, "minutes": minutes, "train": names[: n_sequences - n_test],
             "test": names[n_sequences - n_test :]}
    (out_dir / "split.json").write_text(json.dumps(split, indent=1) + "\n")
    return split


def simulate_held_out(preset: str, n_sequences: int, minutes: float, dataset_seed: int, first_index: int,
                      name_prefix: str = "held_out") -> list[Recording]:
    """New sequences from the *same* simulated IMU unit as ``generate_dataset(seed=dataset_seed)`` — the unit a
    model trained on that set has learnt — with sequence indices from ``first_index`` on (beyond the set's)."""
    sc = scenario(preset)
    children = np.random.SeedSequence(dataset_seed).spawn(2 + first_index + n_sequences)
    unit = draw_unit(sc.imu(), np.random.default_rng(children[0]))
    reference_unit = draw_unit(sc.reference_imu(), np.random.default_rng(children[1])) if sc.reference_imu else None
    out = []
    for i in range(n_sequences):
        index = first_index + i
        rec = simulate_sequence(sc, minutes, children[2 + index], unit, reference_unit, f"{name_prefix}_{index:03d}")
        rec.meta.update({"seed": dataset_seed, "sequence_index": index})
        out.append(rec)
    return out
