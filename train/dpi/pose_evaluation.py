"""DPI-LSTM Tables 4–6: pose from composed window increments, against the INS baselines.

Every method gives increments over the same W-frame windows; they are composed by the navigation
equations in segments of ``segment_s`` seconds, each restarted from the reference pose and
velocity (inertial dead reckoning of a consumer IMU diverges in seconds, so one open-loop pass
over minutes would compare only how fast things explode). Errors are scored at every window end:
position MSE/RMSE/MAE/R² (m) and attitude MSE/RMSE/MAE/R² of roll/pitch/yaw (deg).

Baselines: Direct INS (raw gyro and specific force), Bias INS (rest-calibrated gyro, specific force
with its rest-norm error removed), Mahony INS (Mahony attitude, raw specific force).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from imuedge.core.attitude_filter import fused_attitude
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S, check_rest, specific_force_bias_m_s2
from imuedge.core.rotations import level_from_accelerometer
from imuedge.train.dpi.data import reference_velocity_m_s
from imuedge.train.dpi.inference import dpi_increments
from imuedge.train.evaluation.alignment import align_heading_at
from imuedge.train.evaluation.classical_baselines import MAHONY
from imuedge.train.evaluation.metrics import ape_translation_m, attitude_metrics_deg, position_metrics_m
from imuedge.train.evaluation.preintegration import Increments, compose_increments, imu_increments
from imuedge.train.training_data import model_input

DEFAULT_SEGMENT_S = 5.0


def _subset(inc: Increments, rows: slice) -> Increments:
    return Increments(inc.starts[rows], inc.ends[rows], inc.dt_s[rows], inc.dq[rows], inc.dv_m_s[rows], inc.dp_m[rows])


def compose_in_segments(recording: Recording, velocity: np.ndarray, inc: Increments, windows_per_segment: int):
    """(quat, position) at every window end, each segment started from the reference at its first window start."""
    m = len(inc.ends)
    quats, positions = np.full((m, 4), np.nan), np.full((m, 3), np.nan)
    for first in range(0, m, windows_per_segment):
        rows = slice(first, min(first + windows_per_segment, m))
        s = inc.starts[first]
        if not (recording.ref_valid[s] and np.all(np.isfinite(recording.pos_ref_m[s])) and np.all(np.isfinite(velocity[s]))):
            continue
        q, _, p = compose_increments(recording.quat_ref[s], velocity[s], recording.pos_ref_m[s], _subset(inc, rows))
        quats[rows], positions[rows] = q, p
    return quats, positions


def baseline_increments(recording: Recording, starts: np.ndarray, ends: np.ndarray,
                        rest_window_s: float = REST_WINDOW_S) -> dict[str, Increments | None]:
    t, gyr, acc = recording.t_s, recording.gyr_rad_s, recording.acc_m_s2
    out: dict[str, Increments | None] = {"direct_ins": imu_increments(t, gyr, acc, starts, ends)}
    rest = check_rest(recording, rest_window_s)
    if rest.at_rest:
        acc_bias = specific_force_bias_m_s2(rest)
        out["bias_ins"] = imu_increments(t, gyr - rest.gyro_bias_rad_s, acc - acc_bias, starts, ends)
    else:
        out["bias_ins"] = None
    q_mahony = align_heading_at(fused_attitude(MAHONY, gyr, acc, recording.dt_s, level_from_accelerometer(acc[0])),
                                recording.quat_ref, recording.first_valid_index())
    out["mahony_ins"] = imu_increments(t, gyr, acc, starts, ends, attitude=q_mahony)
    return out


def evaluate_dpi_recording(models: dict[str, tuple[Any, str]], recording: Recording, rest_calibration: bool,
                           rest_window_s: float = REST_WINDOW_S, segment_s: float = DEFAULT_SEGMENT_S,
                           plots_dir: str | None = None, mcap_dir: str | None = None) -> dict[str, Any]:
    """{"position": {method: metrics}, "attitude": {method: metrics}} for one recording; with ``mcap_dir`` also the
    recording and every method's composed pose at the window ends as MCAP (``/eval/METHOD/pose``)."""
    w = next(iter(models.values()))[0].window_frames if models else 40
    k0 = max(recording.first_valid_index(), w)
    ends = np.arange(k0 + w, recording.n_samples, w)
    starts = ends - w
    velocity = recording.vel_ref_m_s if recording.vel_ref_m_s is not None else reference_velocity_m_s(recording)
    per_segment = max(1, int(round(segment_s * recording.rate_hz / w)))
    increments = baseline_increments(recording, starts, ends, rest_window_s)
    given = model_input(recording, rest_calibration, rest_window_s)
    for name, (model, form) in models.items():
        increments[name] = dpi_increments(model, given.imu, recording.t_s, ends, form, given.specific_force_bias_m_s2)
    mask = recording.ref_valid[ends] & recording.eval_mask[ends]
    result: dict[str, Any] = {"recording": recording.name, "position": {}, "attitude": {}, "segment_s": segment_s,
                              "n_windows": int(mask.sum())}
    tracks, poses = {}, {}
    for name, inc in increments.items():
        if inc is None:
            result["position"][name] = result["attitude"][name] = {"note": "no rest at the start to calibrate from"}
            continue
        q, p = compose_in_segments(recording, velocity, inc, per_segment)
        ape = ape_translation_m(p, recording.pos_ref_m[ends], mask)
        result["position"][name] = {"ape_rmse_m": ape["rmse"], **position_metrics_m(p, recording.pos_ref_m[ends], mask)}
        result["attitude"][name] = attitude_metrics_deg(q, recording.quat_ref[ends], mask)
        tracks[name] = p
        composed = np.all(np.isfinite(q), axis=1)  # a segment with no reference at its start is not composed
        poses[f"/eval/{name}/pose"] = (q[composed], p[composed], ends[composed])
    if mcap_dir:
        from pathlib import Path

        from imuedge.core.mcap_log import write_recording_mcap

        write_recording_mcap(recording, Path(mcap_dir) / f"{recording.name}.mcap", poses)
    if plots_dir:
        from pathlib import Path

        from imuedge.train.evaluation.plots import plot_trajectories

        plot_trajectories(Path(plots_dir) / f"trajectory_{recording.name}.png", recording.pos_ref_m[ends], tracks,
                          f"pose from window increments, {segment_s:g} s segments, {recording.name}")
    return result


def evaluate_dpi_on_recordings(models, recordings: list[Recording], rest_calibration: bool,
                               rest_window_s: float = REST_WINDOW_S, segment_s: float = DEFAULT_SEGMENT_S,
                               plots_dir: str | None = None, mcap_dir: str | None = None) -> dict[str, Any]:
    from imuedge.train.evaluation.classical_baselines import mean_over_recordings

    rows = [evaluate_dpi_recording(models, r, rest_calibration, rest_window_s, segment_s, plots_dir, mcap_dir)
            for r in recordings]
    position = mean_over_recordings(rows, "position")
    attitude = mean_over_recordings(rows, "attitude")
    mean = {m: {"position": position[m], "attitude": attitude[m]} for m in position}
    return {"recordings": rows, "mean": mean}
