"""Text tables for ``imuedge eval`` in the seed papers' layouts (mean rows first, then per recording)."""

from __future__ import annotations

from typing import Any

from imuedge.train.evaluation.classical_report import _table

_TABLE4 = [("aoe_deg", "AOE°"), ("roll_deg", "roll°"), ("pitch_deg", "pitch°"), ("yaw_deg", "yaw°"),
           ("total_deg", "total°"), ("heading_deg", "head°"), ("inclination_deg", "incl°")]
_TABLE56 = [("ape_rmse_m", "APE m"), ("ape_max_m", "APEmax m"), ("rpe_rmse_m", "RPE20s m"), ("rpe_rot_rmse_deg", "RPErot°")]
_DPI = [("mse", "MSE"), ("rmse", "RMSE"), ("mae", "MAE"), ("r2", "R²")]


def _mean_rows(means: dict[str, dict], n: int) -> list[tuple[str, str, dict]]:
    return [(f"MEAN of {n}", method, values) for method, values in means.items()]


def _per_recording(results: list[dict], group: str) -> list[tuple[str, str, dict]]:
    return [(r["recording"], m, v) for r in results for m, v in r[group].items()]


def format_gyro_report(result: dict[str, Any]) -> str:
    n = len(result["recordings"])
    out = _table("UGDN Table 4 — attitude error of each pipeline: open-loop integration, and the rows named +FILTER through that "
                 "attitude filter (RMS over the evaluation mask, deg)",
                 _mean_rows(result["mean"]["attitude"], n) + _per_recording(result["recordings"], "attitude"), _TABLE4)
    if "dvl" in result["mean"]:
        out += [""] + _table(
            "UGDN Tables 5–6 — DVL dead reckoning with each attitude: APE and RPE (Δt 20 s), m",
            _mean_rows(result["mean"]["dvl"], len(result["dvl_recordings"])) + _per_recording(result["dvl_recordings"], "dvl"),
            _TABLE56)
    return "\n".join(out)


def format_dpi_report(result: dict[str, Any]) -> str:
    n = len(result["recordings"])
    segment_s = result["recordings"][0]["segment_s"]
    out = []
    for group, unit in (("position", "m"), ("attitude", "deg, roll/pitch/yaw")):
        means = {m: v[group] for m, v in result["mean"].items()}
        rows = [(f"MEAN of {n}", m, v) for m, v in means.items()]
        columns = ([("ape_rmse_m", "APE m")] if group == "position" else []) + _DPI
        out += _table(f"DPI-LSTM Tables 4–6 — {group} ({unit}), {segment_s:g} s segments from the reference",
                      rows + _per_recording(result["recordings"], group), columns) + [""]
    return "\n".join(out)
