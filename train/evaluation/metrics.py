"""Accuracy metrics of the seed papers and of the evo toolbox, numpy only.

Every function takes a boolean ``mask`` of the samples to evaluate; samples where the estimate or
the reference is not finite are left out as well (and counted in ``n_samples``). Angles are
returned in degrees (the unit of the papers' tables), lengths in metres.
"""

from __future__ import annotations

import numpy as np

from imuedge.core.rotations import (
    error_quat_world,
    heading_inclination_rad,
    quat_angle_rad,
    quat_conjugate,
    quat_multiply,
    quat_rotate,
    quat_to_euler_rpy,
    wrap_angle_rad,
)


def _usable(mask: np.ndarray | None, *arrays: np.ndarray) -> np.ndarray:
    n = arrays[0].shape[0]
    usable = np.ones(n, bool) if mask is None else np.asarray(mask, bool).copy()
    for a in arrays:
        usable &= np.all(np.isfinite(a.reshape(n, -1)), axis=1)
    return usable


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def orientation_errors_deg(q_est: np.ndarray, q_ref: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """AOE and roll/pitch/yaw errors (UGDN Table 4) and BROAD total/heading/inclination RMSE, deg.

    - ``aoe_deg``: RMS over samples of the SO(3) geodesic angle of q_ref⁻¹ ⊗ q_est;
    - ``roll_deg``/``pitch_deg``/``yaw_deg``: RMS of the wrapped difference of each Euler angle;
    - ``total_deg``/``heading_deg``/``inclination_deg``: BROAD's decomposition of the world-frame
      error q_est ⊗ q_ref⁻¹ (Laidig et al. 2021), RMS over samples.
    """
    usable = _usable(mask, q_est, q_ref)
    e, r = q_est[usable], q_ref[usable]
    geodesic = quat_angle_rad(quat_multiply(quat_conjugate(r), e))
    rpy_error = wrap_angle_rad(quat_to_euler_rpy(e) - quat_to_euler_rpy(r))
    total, heading, inclination = heading_inclination_rad(error_quat_world(e, r))
    to_deg = np.rad2deg
    return {
        "aoe_deg": to_deg(_rms(geodesic)),
        "roll_deg": to_deg(_rms(rpy_error[:, 0])),
        "pitch_deg": to_deg(_rms(rpy_error[:, 1])),
        "yaw_deg": to_deg(_rms(rpy_error[:, 2])),
        "total_deg": to_deg(_rms(total)),
        "heading_deg": to_deg(_rms(heading)),
        "inclination_deg": to_deg(_rms(inclination)),
        "n_samples": int(usable.sum()),
    }


def error_statistics(errors: np.ndarray) -> dict[str, float]:
    """The statistics evo prints for an error vector: rmse, mean, median, std, min, max, sse."""
    errors = np.asarray(errors, float)
    if errors.size == 0:
        return {k: float("nan") for k in ("rmse", "mean", "median", "std", "min", "max", "sse")}
    return {
        "rmse": _rms(errors),
        "mean": float(np.mean(errors)),
        "median": float(np.median(errors)),
        "std": float(np.std(errors)),
        "min": float(np.min(errors)),
        "max": float(np.max(errors)),
        "sse": float(np.sum(errors**2)),
    }


def ape_translation_m(pos_est_m: np.ndarray, pos_ref_m: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """Absolute position error, m: statistics of ‖p_est − p_ref‖ (evo ``ape``, translation part, no alignment)."""
    usable = _usable(mask, pos_est_m, pos_ref_m)
    return error_statistics(np.linalg.norm(pos_est_m[usable] - pos_ref_m[usable], axis=1))


def rpe_pairs(n_samples: int, delta_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, i+Δ) for i = 0, Δ, 2Δ, … — evo's default (``all_pairs=False``)."""
    start = np.arange(0, n_samples, delta_samples)
    return start[:-1], start[1:]


def rpe(
    t_s: np.ndarray,
    pos_est_m: np.ndarray,
    q_est: np.ndarray,
    pos_ref_m: np.ndarray,
    q_ref: np.ndarray,
    delta_s: float = 20.0,
    mask: np.ndarray | None = None,
) -> dict[str, dict[str, float]]:
    """Relative pose error over Δt (default 20 s, UGDN Tables 5–6), as evo ``rpe`` defines it.

    For each pair (i, j = i+Δ): E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) with Q the reference and P the
    estimated pose; returns the statistics of ‖trans(E)‖ in m (``translation_m``) and of the
    angle of rot(E) in degrees (``rotation_deg``). Pairs with an unusable end are skipped.
    """
    rate_hz = (len(t_s) - 1) / (t_s[-1] - t_s[0])
    delta_samples = max(1, int(round(delta_s * rate_hz)))
    i, j = rpe_pairs(len(t_s), delta_samples)
    usable = _usable(mask, pos_est_m, q_est, pos_ref_m, q_ref)
    keep = usable[i] & usable[j]
    i, j = i[keep], j[keep]

    def relative(q, p):
        q_i_inv = quat_conjugate(q[i])
        return quat_multiply(q_i_inv, q[j]), quat_rotate(q_i_inv, p[j] - p[i])

    q_rel_ref, t_rel_ref = relative(q_ref, pos_ref_m)
    q_rel_est, t_rel_est = relative(q_est, pos_est_m)
    q_rel_ref_inv = quat_conjugate(q_rel_ref)
    t_error = quat_rotate(q_rel_ref_inv, t_rel_est - t_rel_ref)
    r_error = quat_multiply(q_rel_ref_inv, q_rel_est)
    return {
        "translation_m": error_statistics(np.linalg.norm(t_error, axis=1)),
        "rotation_deg": error_statistics(np.rad2deg(quat_angle_rad(r_error))),
        "delta_samples": delta_samples,
        "n_pairs": int(len(i)),
    }


def regression_metrics(estimate: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None,
                       residual_fn=None) -> dict[str, float]:
    """MSE, RMSE, MAE and R² (DPI-LSTM Tables 4–6), pooled over all axes; R² averaged over the axes whose
    reference varies.

    ``residual_fn(estimate, reference)`` replaces the plain difference (for angles: wrapped).
    """
    usable = _usable(mask, estimate, reference)
    est, ref = estimate[usable], reference[usable]
    residual = (est - ref) if residual_fn is None else residual_fn(est, ref)
    ss_res = np.sum(residual**2, axis=0)
    ss_tot = np.sum((ref - ref.mean(axis=0)) ** 2, axis=0)
    # R² is undefined on an axis whose reference does not vary; average over the others
    varying = ss_tot > 0
    r2 = float(np.mean(1.0 - ss_res[varying] / ss_tot[varying])) if varying.any() else float("nan")
    return {
        "mse": float(np.mean(residual**2)),
        "rmse": _rms(residual),
        "mae": float(np.mean(np.abs(residual))),
        "r2": r2,
        "n_samples": int(usable.sum()),
    }


def position_metrics_m(pos_est_m: np.ndarray, pos_ref_m: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """DPI-LSTM position metrics: MSE (m²), RMSE and MAE (m), R², over x, y, z."""
    return regression_metrics(pos_est_m, pos_ref_m, mask)


def attitude_metrics_deg(q_est: np.ndarray, q_ref: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """DPI-LSTM attitude metrics on roll/pitch/yaw in degrees (wrapped residuals): MSE (deg²), RMSE, MAE, R²."""
    rpy_est = np.rad2deg(quat_to_euler_rpy(q_est))
    rpy_ref = np.rad2deg(quat_to_euler_rpy(q_ref))
    return regression_metrics(
        rpy_est, rpy_ref, mask, residual_fn=lambda e, r: np.rad2deg(wrap_angle_rad(np.deg2rad(e - r)))
    )


def error_cdf(errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted errors, fraction of samples ≤ each) for an empirical CDF plot; NaNs dropped."""
    x = np.sort(np.asarray(errors, float)[np.isfinite(errors)])
    return x, np.arange(1, x.size + 1) / max(x.size, 1)
