"""``imuedge replay``: a recording through the vehicle runtime with the model directory's own pipeline. The shipped
BROAD pipeline (the gyro → VQF 9D with its bias estimation, VQF from the native library, the magnetometer over
IMU_MAG) replayed over a real BROAD trial gives what the offline pipeline (``imuedge eval``'s code, the ``vqf``
package) gives on the same wire-quantised inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import REPO, SHIPPED_AUV_MODEL, auv_recording, save, wired  # noqa: E402

from imuedge.cli import main  # noqa: E402
from imuedge.core.recording_file import read_recording  # noqa: E402

BROAD_MODEL = REPO / "models" / "ugdn_broad" / "onnx"


def _replay(tmp_path, capsys, model, recording_path, *extra) -> dict:
    out = tmp_path / "run.imurec.npz"
    code = main(["replay", "--model", str(model), "--recording", str(recording_path), "--out", str(out), "--json",
                 *extra])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, summary
    return summary


def test_replay_runs_a_model_without_a_pipeline_with_the_configs_attitude_stage(tmp_path, capsys):
    recording = auv_recording(20.0, seed=8)
    summary = _replay(tmp_path, capsys, SHIPPED_AUV_MODEL, save(recording, tmp_path / "auv.imurec.npz"))
    assert summary["health"]["samples_ok"] == recording.n_samples and summary["health"]["lost_samples"] == 0
    assert summary["replay"]["attitude_filter"] == "integrate" and summary["health"]["fallback_steps"] == 0
    assert read_recording(tmp_path / "run.imurec.npz").n_samples == recording.n_samples


def test_replay_of_the_shipped_broad_pipeline_equals_the_offline_pipeline(tmp_path, capsys, broad_dir):
    from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude
    from imuedge.core.rotations import level_from_accelerometer, quat_angle_rad, quat_conjugate, quat_multiply
    from imuedge.train.datasets.broad import read_broad_trial

    trial = read_broad_trial(next(iter(sorted(broad_dir.glob("03_*.hdf5"))))).head(3000)
    summary = _replay(tmp_path, capsys, BROAD_MODEL, save(trial, tmp_path / "trial.imurec.npz"))
    assert summary["replay"]["attitude_filter"] == "vqf9d" and summary["replay"]["vqf_bias_estimation"]
    h = summary["health"]
    assert h["samples_ok"] == trial.n_samples and h["fallback_steps"] == 0 and h["mag_frames"] == trial.n_samples
    out = read_recording(tmp_path / "run.imurec.npz")
    wire = wired(trial, "can")
    sent = out.extras["sent"].astype(bool)
    rate_error = float(np.max(np.abs(out.extras["rate_out_rad_s"][sent] - wire.gyr_rad_s[sent])))  # the raw gyro
    offline = fused_attitude(AttitudeConfig(filter="vqf9d", vqf_bias_estimation=True), wire.gyr_rad_s, wire.acc_m_s2,
                             1.0 / wire.rate_hz, level_from_accelerometer(wire.acc_m_s2[0]), wire.mag_uT)  # no rest window
    angle = quat_angle_rad(quat_multiply(quat_conjugate(offline[sent]), out.extras["quat_out"][sent]))
    print(f"BROAD {trial.name}: {int(sent.sum())} outputs, rate {rate_error:.1e} rad/s, attitude {np.max(angle):.1e} rad "
          "from the offline pipeline")
    assert rate_error <= 1e-6 and np.max(angle) <= 1e-6
