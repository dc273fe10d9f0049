"""The runtime's VQF 9D stage on a live CAN stream: a magnet brought beside the sensor is held disturbed by VQF
(its onset counted as a fault, its samples as an event) while heading stays with the gyro; a magnetometer that
stops sending is counted stale, never silently run as 6D; the declination turns magnetic into true north."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, runtime_config  # noqa: E402

from imuedge.core.attitude_filter import AttitudeConfig  # noqa: E402
from imuedge.core.rotations import error_quat_world, heading_inclination_rad  # noqa: E402

SITE = {"mag_rate_hz": 50.0, "mag_reference_uT": 50.0, "mag_reference_inclination_deg": 68.0}  # the sim's site


def _stream(recording, tmp_path, channel: str, attitude: AttitudeConfig):
    import can

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    loop = LoopThread(runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel=channel, deadline_s=1.0, attitude=attitude,
                                     initial_quat_wxyz=[float(v) for v in recording.quat_ref[0]])).start()
    bus = can.Bus(interface="virtual", channel=channel)
    stream_recording(recording, CanSink(bus), speed=0)
    summary = loop.join()
    bus.shutdown()
    return summary, loop.recording()


def _quiet_magnetometer(seconds: float, seed: int):
    """A dive whose magnetometer has no disturbance of its own: the test adds the ones it means."""
    from imuedge.core.rotations import quat_conjugate, quat_rotate
    from imuedge.firmware_sim.magnetometer import SiteField

    r = auv_recording(seconds, seed=seed)
    field = quat_rotate(quat_conjugate(r.quat_ref), np.broadcast_to(SiteField(declination_deg=0.0).world_uT(), (r.n_samples, 3)))
    mag = np.where(np.isfinite(r.mag_uT), field, np.nan)
    return dataclasses.replace(r, mag_uT=mag)


def _heading_rmse_deg(recording, run) -> float:
    index = run.extras["sample_index"].astype(int)
    keep = run.extras["sent"].astype(bool) & (recording.t_s[index] > 20.0)
    heading, _, _ = heading_inclination_rad(error_quat_world(run.extras["quat_out"][keep], recording.quat_ref[index[keep]]))
    return float(np.rad2deg(np.sqrt(np.mean(heading ** 2))))


def test_a_magnet_beside_the_sensor_is_rejected_and_counted(tmp_path):
    r = _quiet_magnetometer(90.0, seed=12)
    magnet = (r.t_s >= 40.0) & (r.t_s < 50.0)
    r.mag_uT[magnet] += np.array([150.0, -80.0, 40.0])  # a body-fixed magnet for 10 s: 3.5× Earth's field
    runs = {}
    for rejection in (True, False):
        summary, run = _stream(r, tmp_path / str(rejection), f"mag-reject-{rejection}",
                               AttitudeConfig(filter="vqf9d", vqf_mag_dist_rejection=rejection, **SITE))
        runs[rejection] = (summary["health"], _heading_rmse_deg(r, run))
    (on, rmse_on), (off, rmse_off) = runs[True], runs[False]
    print(f"magnet 10 s: rejection on heading RMSE {rmse_on:.2f}° ({on['mag_disturbed']} periods, "
          f"{on['mag_disturbed_samples']} samples held disturbed); off {rmse_off:.2f}°")
    assert on["mag_disturbed"] >= 1 and 0.5 * 1000 <= on["mag_disturbed_samples"] <= 1500  # ~10 s at 100 Hz
    assert off["mag_disturbed"] == 0 and rmse_on < 0.5 * rmse_off
    assert on["mag_frames"] == np.isfinite(r.mag_uT).all(axis=1).sum() and on["mag_stale"] == 0


def test_a_magnetometer_that_stops_is_counted_stale(tmp_path):
    r = _quiet_magnetometer(60.0, seed=13)
    silent = (r.t_s >= 30.0) & (r.t_s < 35.0)
    r.mag_uT[silent] = np.nan  # 5 s without a reading: stale from 2 s on
    summary, _ = _stream(r, tmp_path, "mag-stale", AttitudeConfig(filter="vqf9d", **SITE))
    h = summary["health"]
    assert h["mag_stale"] == 1 and 290 <= h["mag_stale_samples"] <= 310  # the 3 s past the first 2, at 100 Hz


def test_the_declination_turns_magnetic_heading_into_true_heading(tmp_path):
    from imuedge.core.rotations import quat_conjugate, quat_rotate
    from imuedge.firmware_sim.magnetometer import SiteField

    r = _quiet_magnetometer(60.0, seed=14)
    field = quat_rotate(quat_conjugate(r.quat_ref), np.broadcast_to(SiteField(declination_deg=12.0).world_uT(), (r.n_samples, 3)))
    r = dataclasses.replace(r, mag_uT=np.where(np.isfinite(r.mag_uT), field, np.nan))
    errors = {}
    for declination in (0.0, 12.0):
        _, run = _stream(r, tmp_path / str(declination), f"mag-decl-{declination:g}",
                         AttitudeConfig(filter="vqf9d", magnetic_declination_deg=declination, **SITE))
        errors[declination] = _heading_rmse_deg(r, run)
    print(f"field 12° east of true north: heading RMSE {errors[0.0]:.2f}° without the declination, {errors[12.0]:.2f}° with it")
    assert errors[0.0] > 8.0 and errors[12.0] < 0.5 * errors[0.0]


def test_the_runs_recording_keeps_the_magnetometer_it_was_given(tmp_path):
    """The run's journal and recording hold each sample's magnetometer reading (NaN where none came), whatever the
    attitude stage: what the run read can be replayed and checked offline."""
    from imuedge.core.recording_file import read_recording
    from imuedge.firmware_sim.stream import wire_mag_uT

    r = _quiet_magnetometer(30.0, seed=15)
    _, run = _stream(r, tmp_path, "mag-record", AttitudeConfig(filter="integrate"))
    index = run.extras["sample_index"].astype(int)
    wire = wire_mag_uT(r, "can")[index]
    assert np.array_equal(np.isfinite(run.mag_uT), np.isfinite(wire))
    np.testing.assert_allclose(run.mag_uT[np.isfinite(wire)], wire[np.isfinite(wire)], atol=1e-9)
    assert read_recording(tmp_path / "runtime.imurec.npz").mag_uT is not None
