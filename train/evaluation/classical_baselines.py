"""Run every classical baseline on a recording and score it against the reference.

Attitude: raw integration, rest-calibrated integration, Mahony 6D, VQF 6D, VQF 9D (where the recording has a
magnetometer: heading observed, VQF's own bias estimation and magnetic disturbance rejection).
Position (DPI-LSTM's baselines): Direct INS (raw attitude, raw specific force), Bias INS
(rest-calibrated gyro, specific force with its rest-norm error removed), Mahony INS (Mahony
attitude, raw specific force). A method that cannot apply (no rest at the start, no reference
position) is reported as not applicable with the reason, never as a number.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from imuedge.core.attitude_filter import AttitudeConfig, fused_attitude
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S, check_rest, specific_force_bias_m_s2
from imuedge.core.rotations import integrate_rates
from imuedge.train.evaluation.alignment import start_from_reference
from imuedge.train.evaluation.metrics import ape_translation_m, orientation_errors_deg, position_metrics_m
from imuedge.train.evaluation.strapdown import strapdown_positions_m
from imuedge.train.evaluation.vqf_filter import vqf_6d, vqf_9d

POSITION_METHODS = ("direct_ins", "bias_ins", "mahony_ins")
MAHONY = AttitudeConfig(filter="mahony")  # the Mahony baseline: default gains, the vehicle's code


def integrate_from_reference(recording: Recording, gyr_rad_s: np.ndarray, k0: int) -> np.ndarray:
    """Open-loop integration of ``gyr_rad_s`` from the reference orientation at k0 (NaN before k0)."""
    q = integrate_rates(recording.quat_ref[k0], gyr_rad_s[k0:], np.diff(recording.t_s[k0:]))
    return start_from_reference(q, recording.n_samples, k0)


def fused_from_reference(recording: Recording, rates_rad_s: np.ndarray, cfg: AttitudeConfig,
                         k0: int | None = None) -> np.ndarray:
    """The attitude stage (the vehicle's code) from the reference orientation at k0 (default: the first valid
    reference), as the open-loop rows start, over the recording's own time steps (VQF: their mean as its fixed sample
    time; NaN before k0); VQF 9D with the recording's magnetometer."""
    k0 = recording.first_valid_index() if k0 is None else k0
    mag = recording.mag_uT[k0:] if cfg.filter == "vqf9d" else None
    q = fused_attitude(cfg, rates_rad_s[k0:], recording.acc_m_s2[k0:], np.diff(recording.t_s[k0:]), recording.quat_ref[k0],
                       mag)
    return start_from_reference(q, recording.n_samples, k0)


def magnetometer_note(recording: Recording) -> str | None:
    """Why a 9D row cannot run on this recording (None: it can)."""
    if recording.mag_uT is None:
        return "n/a (no magnetometer)"
    k0 = recording.first_valid_index()
    return None if np.isfinite(recording.mag_uT[k0:]).all(axis=1).any() else "n/a (no magnetometer reading)"


def attitude_estimates(recording: Recording, rest_window_s: float = REST_WINDOW_S
                       ) -> tuple[dict[str, np.ndarray | None], dict[str, str]]:
    """({method: (N, 4) estimate or None}, {method: reason it is not applicable})."""
    k0 = recording.first_valid_index()
    rest = check_rest(recording, rest_window_s)
    estimates: dict[str, np.ndarray | None] = {}
    notes: dict[str, str] = {}
    estimates["raw"] = integrate_from_reference(recording, recording.gyr_rad_s, k0)
    if rest.at_rest:
        estimates["rest_calibrated"] = integrate_from_reference(recording, recording.gyr_rad_s - rest.gyro_bias_rad_s, k0)
    else:
        estimates["rest_calibrated"] = None
        notes["rest_calibrated"] = (
            f"not at rest over the first {rest.window_s:g} s (gyro std {rest.gyro_std_rad_s:.3f} rad/s)"
        )
    estimates["mahony"] = fused_from_reference(recording, recording.gyr_rad_s, MAHONY)
    estimates["vqf_6d"] = start_from_reference(vqf_6d(recording, k0), recording.n_samples, k0)
    if magnetometer_note(recording) is None:
        estimates["vqf_9d"] = start_from_reference(vqf_9d(recording, k0), recording.n_samples, k0)
    else:  # never a silent 6D in a 9D row
        estimates["vqf_9d"], notes["vqf_9d"] = None, magnetometer_note(recording)
    return estimates, notes


def position_estimates(recording: Recording, attitudes: dict[str, np.ndarray | None]) -> tuple[dict, dict]:
    """({method: (N, 3) positions or None}, {method: reason}) for the three INS baselines."""
    notes: dict[str, str] = {}
    if recording.pos_ref_m is None:
        return {m: None for m in POSITION_METHODS}, {m: "no reference position" for m in POSITION_METHODS}
    k0 = recording.first_valid_index()
    rest = check_rest(recording)
    out = {
        "direct_ins": strapdown_positions_m(recording, attitudes["raw"], recording.acc_m_s2, k0),
        "mahony_ins": strapdown_positions_m(recording, attitudes["mahony"], recording.acc_m_s2, k0),
        "bias_ins": None,
    }
    if attitudes["rest_calibrated"] is not None:
        acc_bias = specific_force_bias_m_s2(rest)
        out["bias_ins"] = strapdown_positions_m(recording, attitudes["rest_calibrated"], recording.acc_m_s2 - acc_bias, k0)
    else:
        notes["bias_ins"] = "no rest at the start to calibrate from"
    return out, notes


def evaluate_baselines(recording: Recording) -> dict[str, Any]:
    """Metrics of every baseline on one recording (JSON-ready)."""
    attitudes, attitude_notes = attitude_estimates(recording)
    positions, position_notes = position_estimates(recording, attitudes)
    mask = recording.eval_mask & recording.ref_valid
    attitude_rows = {
        m: orientation_errors_deg(q, recording.quat_ref, mask) if q is not None else {"note": attitude_notes[m]}
        for m, q in attitudes.items()
    }
    position_rows = {}
    for m, p in positions.items():
        if p is None:
            position_rows[m] = {"note": position_notes[m]}
            continue
        ape = ape_translation_m(p, recording.pos_ref_m, mask)
        position_rows[m] = {"ape_rmse_m": ape["rmse"], "ape_max_m": ape["max"], **position_metrics_m(p, recording.pos_ref_m, mask)}
    return {
        "recording": recording.name,
        "source": recording.source,
        "rate_hz": recording.rate_hz,
        "duration_s": recording.duration_s,
        "first_valid_index": recording.first_valid_index(),
        "n_eval_samples": int(mask.sum()),
        "attitude": attitude_rows,
        "position": position_rows,
    }


def mean_over_recordings(results: list[dict[str, Any]], group: str) -> dict[str, dict[str, float]]:
    """Per method, the mean of each metric over the recordings where the method applied."""
    means: dict[str, dict[str, float]] = {}
    for method in results[0][group]:
        rows = [r[group][method] for r in results if "note" not in r[group][method]]
        if not rows:
            means[method] = {"note": "not applicable on any recording"}
            continue
        keys = [k for k in rows[0] if k != "n_samples"]
        means[method] = {k: float(np.mean([row[k] for row in rows])) for k in keys}
        means[method]["n_recordings"] = len(rows)
    return means
