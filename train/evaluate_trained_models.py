"""``imuedge eval``: trained models beside the classical baselines on the same recordings.

Gyro models (UGDN, Gyros-Net) fill UGDN Table 4 (AOE, roll/pitch/yaw; BROAD's total/heading/
inclination too) and, where the recordings carry a DVL and a FOG SINS reference IMU (the
simulated AUV set), Tables 5–6: APE and RPE (Δt 20 s) of DVL dead reckoning with each attitude.
DPI-LSTM models fill DPI-LSTM Tables 4–6 (see ``dpi_evaluation``). The recordings are the test
split stored in the first model's checkpoint (``--split``), at the rate the model was trained on.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.attitude_filter import AttitudeConfig
from imuedge.core.dvl_dead_reckoning import dvl_dead_reckoning_m
from imuedge.core.errors import ConfigError, ModelError
from imuedge.core.manifest import GYRO_DENOISER_KINDS, GYRO_KINDS
from imuedge.core.progress import Progress
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import REST_WINDOW_S, check_rest
from imuedge.core.rotations import quat_angle_rad, quat_conjugate, quat_multiply
from imuedge.core.sensor_limits import WIDEST_IMU, SensorLimits
from imuedge.train.checkpoint import load_model
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.datasets.resample import resample_recording
from imuedge.train.evaluation.classical_baselines import (
    attitude_estimates,
    fused_from_reference,
    integrate_from_reference,
    magnetometer_note,
    mean_over_recordings,
)
from imuedge.train.evaluation.metrics import ape_translation_m, orientation_errors_deg, rpe
from imuedge.train.evaluation.pipeline_gate import (
    CLASSICAL_PIPELINES,
    SHIPPABLE,
    best_classical,
    format_verdicts,
    gate_verdict,
    generic_row,
    units_from_recordings,
)
from imuedge.train.evaluation.vqf_filter import nine_d_config
from imuedge.train.gyro.classical_calibration import LinearCalibration, fit_linear_calibration
from imuedge.train.gyro.inference import calibration_only_rates_rad_s, corrected_rates_rad_s
from imuedge.train.training_data import model_input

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
    data_config = models[0].checkpoint["config"]["data"]
    rate_hz = data_config.get("rate_hz")
    limits = SensorLimits(data_config.get("gyro_limit_rad_s", WIDEST_IMU.gyro_rad_s),
                          data_config.get("accel_limit_m_s2", WIDEST_IMU.accel_m_s2))  # the sensor the model was trained for
    chosen = []
    for r in iter_recordings(data, limits):
        if names is not None and r.name not in names:
            continue
        chosen.append(resample_recording(r, rate_hz) if rate_hz else r)
    if not chosen:
        hint = (" — to score every recording in the folder instead, add --split all" if split != "all" else "")
        raise ConfigError(f"{data}: none of the models' {split} recordings ({', '.join(sorted(names or [])) or 'none'}) "
                          f"is there{hint}")
    trained_hz = models[0].checkpoint["inputs"]["rate_hz"]
    for r in chosen:
        if abs(r.rate_hz - trained_hz) > 0.01 * trained_hz:
            raise ModelError(f"{r.name}: {r.rate_hz:g} Hz, but the model was trained at {trained_hz:g} Hz")
    return chosen


def _has_dvl(recording: Recording) -> bool:
    return {"dvl_vel_body_m_s", "dvl_valid", "ref_gyr_rad_s"} <= set(recording.extras) and recording.pos_ref_m is not None


# The filter the models' rates are fed to in the "+vqf" rows (bias estimation off: the model owns the bias), and
# the portable one (mahony, which the aarch64 vehicle install runs)
FUSED_ROWS = {"vqf": AttitudeConfig(filter="vqf", vqf_bias_estimation=False), "mahony": AttitudeConfig(filter="mahony")}
CLASSICAL_ROWS = ("raw", "rest_calibrated", "mahony", "vqf_6d", "raw+vqf", "rest_calibrated+vqf", "classical_calibration",
                  "classical_calibration+vqf", "vqf_9d", "rest_calibrated+vqf9d", "classical_calibration+vqf9d")
# each gyro form (raw: vqf_9d, rest-calibrated, classical calibration, a model's rates, its calibration alone) through
# VQF 9D where the recording has a magnetometer: bias estimation off where the form corrects the gyro, as for 6D


def fit_classical_calibration(model: LoadedModel, data: str) -> tuple[LinearCalibration | None, str | None]:
    """(the linear calibration fitted on ``model``'s own training recordings, None and why where ``data`` lacks
    them)."""
    names = set(model.checkpoint["split"].get("train", []))
    train = [r for r in iter_recordings(data) if r.name in names]
    if not names or len(train) != len(names):
        missing = sorted(names - {r.name for r in train})
        return None, (f"the classical_calibration rows are left out: they are fitted on the model's {len(names)} "
                      f"training recordings, and --data lacks {len(missing)} of them ({', '.join(missing[:4])}"
                      f"{' …' if len(missing) > 4 else ''})")
    loss = model.checkpoint["config"]["loss"]
    print(f"eval: fitting the classical calibration (scale, misalignment, g-sensitivity) on the {len(train)} training "
          "recordings", file=sys.stderr, flush=True)
    return fit_linear_calibration(train, model.rest_calibration, model.rest_window_s, loss["scales_frames"],
                                  loss["huber_delta_rad"], crop_frames=model.checkpoint["config"]["optim"]["sequence_frames"]), None


def classical_attitudes(recording: Recording, rest_window_s: float, calibration_rates: np.ndarray | None = None
                        ) -> tuple[dict[str, np.ndarray | None], dict[str, str]]:
    """The rows that need no model: the baselines, the raw and rest-calibrated gyro through the attitude stage (VQF
    bias estimation off, as the model rows), the classical calibration's rates where given, and their VQF 9D rows."""
    attitudes, notes = attitude_estimates(recording, rest_window_s)
    k0 = recording.first_valid_index()
    rest = check_rest(recording, rest_window_s)
    # the raw gyro through the same filter as the model rows (VQF's bias estimation off): vqf_6d with it on
    attitudes["raw+vqf"] = fused_from_reference(recording, recording.gyr_rad_s, FUSED_ROWS["vqf"])
    if rest.at_rest:
        attitudes["rest_calibrated+vqf"] = fused_from_reference(recording, recording.gyr_rad_s - rest.gyro_bias_rad_s,
                                                                 FUSED_ROWS["vqf"])
    else:
        attitudes["rest_calibrated+vqf"], notes["rest_calibrated+vqf"] = None, notes["rest_calibrated"]
    if calibration_rates is not None:  # classical: scale, misalignment, g-sensitivity fitted on the training recordings
        attitudes["classical_calibration"] = integrate_from_reference(recording, calibration_rates, k0)
        attitudes["classical_calibration+vqf"] = fused_from_reference(recording, calibration_rates, FUSED_ROWS["vqf"])
    nine_d = _NineDRows(recording, attitudes, notes)
    nine_d.add("rest_calibrated+vqf9d", None if attitudes["rest_calibrated"] is None
               else recording.gyr_rad_s - rest.gyro_bias_rad_s, notes.get("rest_calibrated"))
    if calibration_rates is not None:
        nine_d.add("classical_calibration+vqf9d", calibration_rates)
    return attitudes, notes


def gyro_attitudes(models: list[LoadedModel], recording: Recording, calibration: LinearCalibration | None = None,
                   correction_squares: dict[str, list[float]] | None = None
                   ) -> tuple[dict[str, np.ndarray | None], dict[str, str]]:
    """Open-loop rows (each model, the baselines) and fused rows: each model's rates, and its learned calibration Ĉω
    alone (network correction off), through the attitude stage — the rows that say whether the network earns its place.
    ``correction_squares``: per denoiser, [sum of its squared network correction (rad²/s²), count], added to."""
    # the rest_calibrated baseline averages the same start-up rest as the (first) model's input
    window_s = models[0].rest_window_s
    calibration_rates = (None if calibration is None
                         else calibration.apply(model_input(recording, models[0].rest_calibration, window_s).imu))
    attitudes, notes = classical_attitudes(recording, window_s, calibration_rates)
    k0 = recording.first_valid_index()
    nine_d = _NineDRows(recording, attitudes, notes)
    for m in models:
        rates = corrected_rates_rad_s(m.model, recording, m.rest_calibration, m.rest_window_s)
        attitudes[m.name] = integrate_from_reference(recording, rates, k0)
        for filter_name, cfg in FUSED_ROWS.items():
            attitudes[f"{m.name}+{filter_name}"] = fused_from_reference(recording, rates, cfg)
        nine_d.add(f"{m.name}+vqf9d", rates)
        if m.checkpoint["kind"] in GYRO_DENOISER_KINDS:  # a calibration-only model is its own Ĉω row already
            calibrated = calibration_only_rates_rad_s(m.model, recording, m.rest_calibration, m.rest_window_s)
            if correction_squares is not None:
                total = correction_squares.setdefault(m.name, [0.0, 0])
                total[0] += float(np.sum((rates - calibrated) ** 2))
                total[1] += rates.size
            attitudes[f"{m.name}_ccal_only+vqf"] = fused_from_reference(recording, calibrated, FUSED_ROWS["vqf"])
            nine_d.add(f"{m.name}_ccal_only+vqf9d", calibrated)
        if hasattr(m.model, "calibration_matrix") and not getattr(m.model, "diagonal", False):
            scaled = calibration_only_rates_rad_s(m.model, recording, m.rest_calibration, m.rest_window_s, diagonal=True)
            attitudes[f"{m.name}_cdiag_only+vqf"] = fused_from_reference(recording, scaled, FUSED_ROWS["vqf"])
            nine_d.add(f"{m.name}_cdiag_only+vqf9d", scaled)
    if _has_dvl(recording):
        attitudes["sins_fog"] = integrate_from_reference(recording, recording.extras["ref_gyr_rad_s"], k0)
    return attitudes, notes


def attitude_scores(recording: Recording, attitudes: dict[str, np.ndarray | None], notes: dict[str, str]) -> dict[str, dict]:
    """Each row's orientation errors over the recording's evaluated samples, or its note where it could not run."""
    mask = recording.eval_mask & recording.ref_valid
    return {m: orientation_errors_deg(q, recording.quat_ref, mask) if q is not None else {"note": notes[m]}
            for m, q in attitudes.items()}


class _NineDRows:
    """The VQF 9D rows of one recording: its magnetometer through the stage as ``nine_d_config`` sets it up, or
    every row "n/a (no magnetometer)" — never a 6D result under a 9D name."""

    def __init__(self, recording: Recording, attitudes: dict, notes: dict):
        self.recording, self.attitudes, self.notes = recording, attitudes, notes
        self.missing = magnetometer_note(recording)
        self.cfg = None if self.missing else nine_d_config(recording, bias_estimation=False)

    def add(self, row: str, rates_rad_s: np.ndarray | None, why_not: str | None = None) -> None:
        if self.missing or rates_rad_s is None:
            self.attitudes[row], self.notes[row] = None, self.missing or why_not
            return
        self.attitudes[row] = fused_from_reference(self.recording, rates_rad_s, self.cfg)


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


def _write_eval_mcap(mcap_dir: str, recording: Recording, attitudes: dict[str, np.ndarray | None],
                     tracks: dict[str, np.ndarray] | None) -> None:
    """The recording, its reference and every method's attitude (with its DVL track where there is one) as MCAP."""
    from imuedge.core.mcap_log import write_recording_mcap

    poses = {f"/eval/{method}/pose": (q, (tracks or {}).get(method)) for method, q in attitudes.items() if q is not None}
    write_recording_mcap(recording, Path(mcap_dir) / f"{recording.name}.mcap", poses)


def evaluate_gyro_models(models: list[LoadedModel], recordings: list[Recording], plots_dir: str | None,
                         calibration: LinearCalibration | None = None, mcap_dir: str | None = None) -> dict[str, Any]:
    results, per_recording_errors, dvl_results, correction_squares = [], {}, [], {}
    progress = Progress("eval: scoring recordings", total=len(recordings))
    for r in recordings:
        attitudes, notes = gyro_attitudes(models, r, calibration, correction_squares)
        progress.advance(r.name)
        tracks = None
        mask = r.eval_mask & r.ref_valid
        results.append({"recording": r.name, "attitude": attitude_scores(r, attitudes, notes)})
        per_recording_errors[r.name] = {m: np.rad2deg(quat_angle_rad(quat_multiply(quat_conjugate(r.quat_ref), q)))
                                        for m, q in attitudes.items() if q is not None}
        if _has_dvl(r):
            rows, tracks = dvl_rows(r, attitudes)
            dvl_results.append({"recording": r.name, "dvl": rows})
            if plots_dir:
                from imuedge.train.evaluation.plots import plot_trajectories

                plot_trajectories(Path(plots_dir) / f"trajectory_{r.name}.png", r.pos_ref_m, tracks, f"DVL dead reckoning, {r.name}")
        if mcap_dir:
            _write_eval_mcap(mcap_dir, r, attitudes, tracks)
        if plots_dir:
            from imuedge.train.evaluation.plots import plot_error_over_time

            plot_error_over_time(Path(plots_dir) / f"orientation_error_{r.name}.png", r.t_s, per_recording_errors[r.name], mask,
                                 f"orientation error, {r.name}")
    if plots_dir:
        from imuedge.train.evaluation.plots import plot_error_cdfs

        plot_error_cdfs(Path(plots_dir) / "orientation_error_cdf.png", per_recording_errors,
                        {r.name: r.eval_mask & r.ref_valid for r in recordings})
    out = {"recordings": results, "mean": {"attitude": mean_over_recordings(results, "attitude")}}
    out["deploy_verdicts"] = deploy_verdicts(results, out["mean"]["attitude"], [m.name for m in models])
    # the RMS of each denoiser's network correction (its rate minus its Ĉω alone), °/s: near zero says the network
    # learned nothing the calibration does not
    out["network_corrections"] = {name: {"network_correction_rms_deg_s": float(np.rad2deg(np.sqrt(total / max(count, 1))))}
                                  for name, (total, count) in correction_squares.items()}
    if dvl_results:
        out["dvl_recordings"] = dvl_results
        out["mean"]["dvl"] = mean_over_recordings(dvl_results, "dvl")
    return out


def deploy_verdicts(results: list[dict[str, Any]], means: dict[str, dict], model_names: list[str],
                    metric: str = "total_deg") -> dict[str, dict]:
    """Per learned pipeline of each model (alone, +vqf, +mahony, its Ĉω alone, Ĉω's diagonal alone, their VQF 9D
    rows): the margin gate against the best classical pipeline that can ship, paired per recording — the gate
    ``cv`` and ``export`` use, with the same words."""
    per_recording = {r["recording"]: {m: v[metric] for m, v in r["attitude"].items() if metric in v} for r in results}
    classical = {m: means[m][metric] for m in CLASSICAL_PIPELINES if m in means and metric in means[m]}
    baseline = best_classical(classical)
    verdicts = {}
    if baseline is None:
        return verdicts
    for name in model_names:
        for row in means:
            generic = generic_row(row, name)
            if row.startswith(name) and generic in SHIPPABLE and metric in means[row]:
                verdicts[row] = gate_verdict(row, baseline, units_from_recordings(per_recording, row, baseline), metric,
                                             unit_name="recording").as_dict()
    return verdicts


def format_deploy_verdicts(verdicts: dict[str, dict]) -> str:
    if not verdicts:
        return "deploy verdict: no classical pipeline that can ship was scored here, nothing to judge against"
    baseline = next(iter(verdicts.values()))["baseline"]
    return format_verdicts(verdicts.values(), f"deploy verdict: each learned pipeline against {baseline}, the best "
                           "classical pipeline that can ship, paired per recording (the gate of `imuedge cv` and "
                           "`export --cv`):")


def format_network_corrections(corrections: dict[str, dict[str, float]], means: dict[str, dict],
                               metric: str = "total_deg") -> str:
    lines = []
    for name, c in corrections.items():
        on, off = means.get(f"{name}+vqf", {}).get(metric), means.get(f"{name}_ccal_only+vqf", {}).get(metric)
        figures = f"; {metric} through VQF with the network on {on:.3f}, off {off:.3f}" if on is not None and off is not None else ""
        lines.append(f"{name}: network correction RMS {c['network_correction_rms_deg_s']:.4f} °/s{figures}")
    return "\n".join(lines)


def evaluate_models(model_paths: list[str], data: str, split: str = "test", plots_dir: str | None = None,
                    classical_calibration: bool = True, mcap_dir: str | None = None) -> dict[str, Any]:
    from imuedge.train.evaluation.model_report import format_dpi_report, format_gyro_report

    models = load_models(model_paths)
    recordings = select_recordings(models, data, split)
    if plots_dir:
        Path(plots_dir).mkdir(parents=True, exist_ok=True)
    if models[0].is_gyro:
        calibration, left_out = fit_classical_calibration(models[0], data) if classical_calibration else (None, None)
        result = evaluate_gyro_models(models, recordings, plots_dir, calibration, mcap_dir)
        text = format_gyro_report(result) + "\n\n" + format_deploy_verdicts(result["deploy_verdicts"])
        if left_out:
            result["left_out"] = left_out
            text += f"\n{left_out}"
        if result["network_corrections"]:
            text += "\n" + format_network_corrections(result["network_corrections"], result["mean"]["attitude"])
    else:
        from imuedge.train.dpi.pose_evaluation import evaluate_dpi_on_recordings

        result = evaluate_dpi_on_recordings({m.name: (m.model, m.checkpoint["form"]) for m in models}, recordings,
                                            models[0].rest_calibration, models[0].rest_window_s, plots_dir=plots_dir,
                                            mcap_dir=mcap_dir)
        text = format_dpi_report(result)
    result.update({"models": {m.name: str(p) for m, p in zip(models, model_paths)}, "data": str(data), "split": split})
    return {"data": result, "text": text}
