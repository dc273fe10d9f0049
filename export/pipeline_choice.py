"""Which gyro pipeline ``imuedge export --cv`` ships: the best one by cross-validation, from every one there is.

A cross-validation (``imuedge cv``, its ``cv.json``) scores, on recordings each fold never trained on, the
network → filter, its calibration Ĉω alone → filter, rest calibration → filter, the raw gyro → VQF, and the open-loop
rows. Each row that a model directory can carry maps to a form of the export: the checkpoint as trained
(``model``), its calibration alone (``calibration``: the network switched off), or the identity (``identity``: the
rate the runtime's own rest calibration leaves, Ĉω = I) — with the attitude stage the runtime should feed it to
and whether its input is rest-calibrated. Rows no model directory can carry (the classical calibration fitted by
``eval``) are listed beside the choice, never chosen.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imuedge.core.errors import ModelError
from imuedge.core.manifest import DeployGate, ShippedPipeline

CLASSICAL_PIPELINES = ("raw", "rest_calibrated", "mahony", "vqf_6d", "raw+vqf", "rest_calibrated+vqf", "vqf_9d",
                       "rest_calibrated+vqf9d")


@dataclass(frozen=True)
class PipelineForm:
    form: str  # "model" | "calibration" | "identity"
    attitude_filter: str  # the runtime's estimator.attitude.filter ("vqf+bias_estimation": VQF with its own bias estimate)
    rest_calibration: bool | None  # None: the checkpoint's own input convention

    @property
    def needs_magnetometer(self) -> bool:
        return self.attitude_filter.startswith("vqf9d")

    @property
    def sensors(self) -> str:
        return "gyro, accelerometer, magnetometer" if self.needs_magnetometer else "gyro, accelerometer"


# evaluation row (cv.json's names) → what the model directory holds
SHIPPABLE = {
    "model": PipelineForm("model", "integrate", None),
    "model+vqf": PipelineForm("model", "vqf", None),
    "model+mahony": PipelineForm("model", "mahony", None),
    "model_ccal_only+vqf": PipelineForm("calibration", "vqf", None),
    "rest_calibrated": PipelineForm("identity", "integrate", True),
    "rest_calibrated+vqf": PipelineForm("identity", "vqf", True),
    "raw": PipelineForm("identity", "integrate", False),
    "vqf_6d": PipelineForm("identity", "vqf+bias_estimation", False),
    "raw+vqf": PipelineForm("identity", "vqf", False),
    "mahony": PipelineForm("identity", "mahony", False),
    # VQF 9D: the magnetometer observes heading (a vehicle with one; the runtime refuses vqf9d on a source without)
    "model+vqf9d": PipelineForm("model", "vqf9d", None),
    "model_ccal_only+vqf9d": PipelineForm("calibration", "vqf9d", None),
    "rest_calibrated+vqf9d": PipelineForm("identity", "vqf9d", True),
    "vqf_9d": PipelineForm("identity", "vqf9d+bias_estimation", False),
}


def read_cv(path: str | Path) -> dict[str, Any]:
    """A cv.json, checked before anything is ranked or shipped from it: every row of its summary a mapping whose
    mean and std are finite numbers ≥ 0 (the metric is an error in degrees) and whose runs a count ≥ 0."""
    path = Path(path)
    try:
        cv = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{path}: cannot read the cross-validation ({type(exc).__name__}: {exc})") from None
    if not isinstance(cv, dict) or not isinstance(cv.get("summary"), dict) or not isinstance(cv.get("metric"), str):
        raise ModelError(f"{path}: not a cv.json written by `imuedge cv` (no summary/metric)")
    for row, scores in cv["summary"].items():
        problem = _row_problem(scores)
        if problem:
            raise ModelError(f"{path}: summary row {row!r}: {problem}; not a cross-validation to ship from")
    return cv


def _is_metric(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0


def _row_problem(scores: Any) -> str | None:
    if not isinstance(scores, dict):
        return f"a {type(scores).__name__}, expected a mapping of mean, std and runs"
    if not _is_metric(scores.get("mean")):
        return f"mean is {scores.get('mean')!r}, expected a finite number ≥ 0"
    if "std" in scores and scores["std"] is not None and not _is_metric(scores["std"]):
        return f"std is {scores['std']!r}, expected a finite number ≥ 0"
    runs = scores.get("runs")
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 0:
        return f"runs is {runs!r}, expected a count"
    return None


def choose_pipeline(cv: dict[str, Any], cv_path: str, checkpoint_kind: str, form: str | None,
                    allow_worse: bool, magnetometer: bool = True) -> tuple[str, PipelineForm, ShippedPipeline, DeployGate]:
    """(row, its form, the manifest's pipeline record, the gate) — the best shippable row, or the row of ``form``;
    ``magnetometer`` False: the vehicle has none, so only the pipelines without one compete (the gate too)."""
    if cv.get("model_kind") not in (None, checkpoint_kind) and form != "identity":
        # the classical rows do not depend on the model: another model's cross-validation can choose among them
        raise ModelError(f"{cv_path}: a cross-validation of {cv['model_kind']} models, but the checkpoint is "
                         f"{checkpoint_kind} (only --form identity, a classical row, can be chosen from it)")
    metric, summary = cv["metric"], cv["summary"]
    scored = {row: s for row, s in summary.items() if row in SHIPPABLE and s.get("runs")
              and (magnetometer or not SHIPPABLE[row].needs_magnetometer)}
    if not scored:
        raise ModelError(f"{cv_path}: no row of a shippable pipeline ({sorted(SHIPPABLE)}) in its summary"
                         + ("" if magnetometer else " that runs without a magnetometer"))
    classical = {row: s["mean"] for row, s in scored.items() if row in CLASSICAL_PIPELINES}
    if form is None:
        row = min(scored, key=lambda r: scored[r]["mean"])
    else:
        rows = [r for r in scored if SHIPPABLE[r].form == form]
        if not rows:
            raise ModelError(f"{cv_path}: no row of form {form!r} was cross-validated")
        row = min(rows, key=lambda r: scored[r]["mean"])
    best_classical = min(classical, key=classical.get) if classical else None
    value = scored[row]["mean"]
    baseline_value = classical[best_classical] if best_classical else None
    passes = baseline_value is not None and value <= baseline_value
    if not passes and not allow_worse:
        raise ModelError(f"deploy gate: cross-validated {metric} of {row} {value:.4g} is worse than {best_classical} "
                         f"{baseline_value} on the same folds; refusing to export (--allow-worse to export it anyway, recorded)")
    chosen_by = {"metric": metric, "value": value, "std": scored[row].get("std"), "runs": scored[row]["runs"],
                 "cv": str(cv_path), "config": cv.get("config"), "folds": [f["name"] for f in cv.get("folds", [])],
                 "seeds": cv.get("seeds"), "sensors": SHIPPABLE[row].sensors, "magnetometer_candidates": magnetometer,
                 "candidates": {r: {"mean": s["mean"], "std": s.get("std"), "shippable": r in SHIPPABLE,
                                    **({"sensors": SHIPPABLE[r].sensors} if r in SHIPPABLE else {})}
                                for r, s in sorted(summary.items(), key=lambda kv: kv[1].get("mean", float("inf")))}}
    pipeline = ShippedPipeline(row, SHIPPABLE[row].attitude_filter, chosen_by)
    gate = DeployGate(f"cv_{metric}", value, best_classical or "none", baseline_value, passes, exported_anyway=not passes)
    return row, SHIPPABLE[row], pipeline, gate
