"""Which gyro pipeline ``imuedge export --cv`` ships: by cross-validation, through the one margin gate
(``train/evaluation/pipeline_gate.py``, the gate ``eval`` and ``cv`` print too).

A cross-validation (``imuedge cv``, its ``cv.json``) scores, on recordings each fold never trained on, the
network → filter, its calibration Ĉω alone → filter, the diagonal of Ĉω alone → filter, rest calibration → filter,
the raw gyro → VQF, and the open-loop rows. Each row that a model directory can carry maps to a form of the export:
the checkpoint as trained (``model``), its calibration alone (``calibration``: the network switched off), its
per-axis scale alone (``diagonal``), or the identity (``identity``: the rate the runtime's own rest calibration
leaves, Ĉω = I) — with the attitude stage the runtime should feed it to and whether its input is rest-calibrated.
A learned row ships only where it beats the best classical row by a margin; rows no model directory can carry (the
classical calibration fitted by ``eval``) are listed beside the choice, never chosen.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from imuedge.core.errors import ModelError
from imuedge.core.manifest import DeployGate, ShippedPipeline
from imuedge.train.evaluation.pipeline_gate import (
    CLASSICAL_PIPELINES,
    SHIPPABLE,
    PipelineForm,
    candidate_rows,
    learned_verdicts,
    units_from_runs,
)

__all__ = ["CLASSICAL_PIPELINES", "SHIPPABLE", "PipelineForm", "choose_pipeline", "read_cv"]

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
    """(row, its form, the manifest's pipeline record, the gate). Without ``form``: the best learned row that passes
    the margin gate (``pipeline_gate``) against the best classical row, else that classical row — the simpler
    pipeline ships, and the gate's words say why. With ``form``: the best row of that form, refused where it is
    learned and fails the gate (unless ``allow_worse``, recorded). ``magnetometer`` False: the vehicle has none, so
    only the pipelines without one compete (the baseline too)."""
    if cv.get("model_kind") not in (None, checkpoint_kind) and form != "identity":
        # the classical rows do not depend on the model: another model's cross-validation can choose among them
        raise ModelError(f"{cv_path}: a cross-validation of {cv['model_kind']} models, but the checkpoint is "
                         f"{checkpoint_kind} (only --form identity, a classical row, can be chosen from it)")
    metric, summary = cv["metric"], cv["summary"]
    means = {row: s["mean"] for row, s in summary.items() if s.get("runs")}
    scored = candidate_rows(means, magnetometer)
    if not scored:
        raise ModelError(f"{cv_path}: no row of a shippable pipeline ({sorted(SHIPPABLE)}) in its summary"
                         + ("" if magnetometer else " that runs without a magnetometer"))
    runs = cv.get("runs", [])
    baseline, verdicts = learned_verdicts({r: means[r] for r in scored},
                                          lambda row, base: units_from_runs(runs, row, base, metric), magnetometer, metric)
    by_row = {v.row: v for v in verdicts}
    if form is None:
        passing = [v.row for v in verdicts if v.passes]
        row = passing[0] if passing else (baseline or min(scored, key=means.get))
    else:
        rows = [r for r in scored if SHIPPABLE[r].form == form]
        if not rows:
            raise ModelError(f"{cv_path}: no row of form {form!r} was cross-validated")
        row = min(rows, key=means.get)
    verdict = by_row.get(row)
    if verdict is not None:
        passes, reason = verdict.passes, verdict.reason
        if not passes and not allow_worse:
            raise ModelError(f"deploy gate: {reason}; refusing to export {row} (without --form the gate ships "
                             f"{baseline}; --allow-worse exports {row} anyway, recorded)")
    else:  # a classical row: the baseline itself
        passes = True
        if verdicts:
            reason = f"{row} ships: no learned pipeline met the margin — {verdicts[0].reason}"
        elif cv.get("classical_only"):
            reason = (f"{row} ships: the best of the pipelines that need no training, cross-validated on their own "
                      "(`imuedge cv --classical-only`: no learned pipeline was in that cross-validation)")
        else:
            reason = f"{row} ships: the best classical pipeline (no learned pipeline was cross-validated)"
    chosen_by = {"metric": metric, "value": means[row], "std": summary[row].get("std"), "runs": summary[row]["runs"],
                 "cv": str(cv_path), "config": cv.get("config"), "config_sha256": cv.get("config_sha256"),
                 "folds": [f["name"] for f in cv.get("folds", [])],
                 "seeds": cv.get("seeds"), "sensors": SHIPPABLE[row].sensors, "magnetometer_candidates": magnetometer,
                 "gate": [v.as_dict() for v in verdicts],
                 "candidates": {r: {"mean": s["mean"], "std": s.get("std"), "shippable": r in SHIPPABLE,
                                    **({"sensors": SHIPPABLE[r].sensors} if r in SHIPPABLE else {})}
                                for r, s in sorted(summary.items(), key=lambda kv: kv[1].get("mean", float("inf")))}}
    pipeline = ShippedPipeline(row, SHIPPABLE[row].attitude_filter, chosen_by)
    margin = (verdict or (verdicts[0] if verdicts else None))
    gate = DeployGate(f"cv_{metric}", means[row], baseline or "none", means.get(baseline), passes,
                      exported_anyway=not passes, reason=reason, margin=margin.as_dict() if margin else None)
    return row, SHIPPABLE[row], pipeline, gate
