"""``imuedge eval``: trained models beside the classical baselines on the same recordings.

Gyro models (UGDN, Gyros-Net) fill UGDN Table 4 (AOE, roll/pitch/yaw; BROAD's total/heading/
inclination too) and, where the recordings carry a DVL and a FOG SINS reference IMU (the
simulated AUV set), Tables 5–6: APE and RPE (Δt 20 s) of DVL dead reckoning with each attitude.
DPI-LSTM models fill DPI-LSTM Tables 4–6 (see ``dpi_evaluation``). The recordings are the test
split stored in the first model's checkpoint (``--split``), at the rate the model was trained on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.dvl_dead_reckoning import dvl_dead_reckoning_m
from imuedge.core.errors import ConfigError, ModelError
from imuedge.core.manifest import GYRO_KINDS
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S
from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply
from imuedge.train.baselines.evaluate import attitude_estimates, integrate_from_reference, mean_over_recordings
from imuedge.train.checkpoint import load_model
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.datasets.resample import resample_recording
from imuedge.train.gyro_inference import corrected_rates_rad_s
from imuedge.train.metrics import ape_translation_m, orientation_errors_deg, rpe

RPE_DELTA_S = 20.0


@dataclass
class LoadedModel:
    name: str  # the row name in the tables
    model: Any
    checkpoint: dict[str, Any]

    @property
    def is_gyro(self) -> bool:
        return self.checkpoint["kind"] in GYRO_KINDS

    @property
    def rest_calibration(self) -> bool:
        return bool(self.checkpoint["inputs"]["rest_calibration"])

    @property
    def rest_window_s(self) -> float:
        return float(self.checkpoint["inputs"].get("rest_window_s", REST_WINDOW_S))


def load_models(paths: list[str]) -> list[LoadedModel]:
    loaded = []
    for path in paths:
        model, checkpoint = load_model(path)
        name = checkpoint["kind"] if checkpoint["kind"] in GYRO_KINDS else f"{checkpoint['variant']}/{checkpoint['form']}"
        if name in [m.name for m in loaded]:
            name = Path(path).name
        loaded.append(LoadedModel(name, model, checkpoint))
    if len({m.is_gyro for m in loaded}) > 1:
        raise ConfigError("evaluate gyro models and DPI-LSTM models in separate runs (their tables differ)")
    return loaded


def select_recordings(models: list[LoadedModel], data: str, split: str) -> list[Recording]:
    names = None
    if split != "all":
        names = set(models[0].checkpoint["split"][split])
    rate_hz = models[0].checkpoint["config"]["data"].get("rate_hz")
    chosen = []
    for r in iter_recordings(data):
        if names is not None and r.name not in names:
            continue
        chosen.append(resample_recording(r, rate_hz) if rate_hz else r)
    if not chosen:
        raise ConfigError(f"{data}: none of the models' {split} recordings ({sorted(names or [])}) is there")
    trained_hz = models[0].checkpoint["inputs"]["rate_hz"]
    for r in chosen:
        if abs(r.rate_hz - trained_hz) > 0.01 * trained_hz:
            raise ModelError(f"{r.name}: {r.rate_hz:g} Hz, but the model was trained at {trained_hz:g} Hz")
    return chosen


def _has_dvl(recording: Recording) -> bool:
    return {"dvl_vel_body_m_s", "dvl_valid", "ref_gyr_rad_s"} <= set(recording.extras) and recording.pos_ref_m is not None


def gyro_attitudes(models: list[LoadedModel], recording: Recording) -> tuple[dict[str, np.ndarray | None], dict[str, str]]:
    # the rest_calibrated baseline averages the same start-up rest as the (first) model's input
    attitudes, notes = attitude_estimates(recording, models[0].rest_window_s)
    k0 = recording.first_valid_index()
    for m in models:
        rates = corrected_rates_rad_s(m.model, recording, m.rest_calibration, m.rest_window_s)
        attitudes[m.name] = integrate_from_reference(recording, rates, k0)
    if _has_dvl(recording):
        attitudes["sins_fog"] = integrate_from_reference(recording, recording.extras["ref_gyr_rad_s"], k0)
    return attitudes, notes


def dvl_rows(recording: Recording, attitudes: dict[str, np.ndarray | None]) -> tuple[dict, dict]:
    """({method: APE/RPE metrics}, {method: positions}) of DVL dead reckoning with each attitude."""
    k0 = recording.first_valid_index()
    mask = recording.eval_mask & recording.ref_valid
    rows, tracks = {}, {}
    for name, q in attitudes.items():
        if q is None:
            continue
        p = dvl_dead_reckoning_m(recording.t_s, q, recording.extras["dvl_vel_body_m_s"], recording.extras["dvl_valid"],
                                 recording.pos_ref_m[k0], k0)
        ape = ape_translation_m(p, recording.pos_ref_m, mask)
        rel = rpe(recording.t_s, p, q, recording.pos_ref_m, recording.quat_ref, RPE_DELTA_S, mask)
        rows[name] = {"ape_rmse_m": ape["rmse"], "ape_max_m": ape["max"], "rpe_rmse_m": rel["translation_m"]["rmse"],
                      "rpe_rot_rmse_deg": rel["rotation_deg"]["rmse"]}
        tracks[name] = p
    return rows, tracks


def evaluate_gyro_models(models: list[LoadedModel], recordings: list[Recording], plots_dir: str | None) -> dict[str, Any]:
    results, per_recording_errors, dvl_results = [], {}, []
    for r in recordings:
        attitudes, notes = gyro_attitudes(models, r)
        mask = r.eval_mask & r.ref_valid
        results.append({"recording": r.name, "attitude": {
            m: orientation_errors_deg(q, r.quat_ref, mask) if q is not None else {"note": notes[m]} for m, q in attitudes.items()}})
        per_recording_errors[r.name] = {m: np.rad2deg(quat_angle_rad(quat_multiply(quat_conjugate(r.quat_ref), q)))
                                        for m, q in attitudes.items() if q is not None}
        if _has_dvl(r):
            rows, tracks = dvl_rows(r, attitudes)
            dvl_results.append({"recording": r.name, "dvl": rows})
            if plots_dir:
                from imuedge.train.plots import plot_trajectories

                plot_trajectories(Path(plots_dir) / f"trajectory_{r.name}.png", r.pos_ref_m, tracks, f"DVL dead reckoning, {r.name}")
        if plots_dir:
            from imuedge.train.plots import plot_error_over_time

            plot_error_over_time(Path(plots_dir) / f"orientation_error_{r.name}.png", r.t_s, per_recording_errors[r.name], mask,
                                 f"orientation error, {r.name}")
    if plots_dir:
        from imuedge.train.plots import plot_error_cdfs

        plot_error_cdfs(Path(plots_dir) / "orientation_error_cdf.png", per_recording_errors,
                        {r.name: r.eval_mask & r.ref_valid for r in recordings})
    out = {"recordings": results, "mean": {"attitude": mean_over_recordings(results, "attitude")}}
    if dvl_results:
        out["dvl_recordings"] = dvl_results
        out["mean"]["dvl"] = mean_over_recordings(dvl_results, "dvl")
    return out


def evaluate_models(model_paths: list[str], data: str, split: str = "test", plots_dir: str | None = None) -> dict[str, Any]:
    from imuedge.train.eval_report import format_dpi_report, format_gyro_report

    models = load_models(model_paths)
    recordings = select_recordings(models, data, split)
    if plots_dir:
        Path(plots_dir).mkdir(parents=True, exist_ok=True)
    if models[0].is_gyro:
        result = evaluate_gyro_models(models, recordings, plots_dir)
        text = format_gyro_report(result)
    else:
        from imuedge.train.dpi_evaluation import evaluate_dpi_on_recordings

        result = evaluate_dpi_on_recordings({m.name: (m.model, m.checkpoint["form"]) for m in models}, recordings,
                                            models[0].rest_calibration, models[0].rest_window_s, plots_dir=plots_dir)
        text = format_dpi_report(result)
    result.update({"models": {m.name: str(p) for m, p in zip(models, model_paths)}, "data": str(data), "split": split})
    return {"data": result, "text": text}
